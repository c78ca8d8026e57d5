"""Figures of a run, like the paper's Fig. 5: the stride as stick figures with the body path,
and energies and work per actuator against time with the flight phase shaded."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from climbopt.mechanics.model import Model  # noqa: E402
from climbopt.runs.solution import Solution  # noqa: E402


def _flight_spans(sol: Solution, phases):
    t, ph = sol.arrays["t"], sol.arrays["phase"]
    for i, p in enumerate(phases):
        if not p.contacts:
            idx = np.where(ph == i)[0]
            yield t[idx[0]], t[idx[-1]]


def _key_poses(sol: Solution, phases=None) -> list[tuple[str, int]]:
    """(label, node) of start, lift-off, apex, touch-down and end (those that exist)."""
    q, ph = sol.arrays["q"], sol.arrays["phase"]
    names = [str(n) for n in sol.arrays.get("phase_names", [])]
    if phases is not None:
        flight = [i for i, p in enumerate(phases) if not p.contacts]
    else:
        flight = [i for i, n in enumerate(names) if "flight" in n]
    out = [("start", 0)]
    if flight:
        idx = np.where(ph == flight[0])[0]
        if len(idx):
            out.append(("lift-off", int(idx[0])))
            out.append(("apex", int(idx[np.argmax(q[idx, 1])])))
            out.append(("touch-down", int(idx[-1])))
    out.append(("end", len(q) - 1))
    keep: dict[int, str] = {}
    for label, i in out:  # one pose for two events at the same node: "apex = touch-down"
        keep[i] = f"{keep[i]} =\n{label}" if i in keep else label
    return [(label, i) for i, label in keep.items()]


def _spread(ys: list[float], gap: float) -> list[float]:
    """Label heights at least ``gap`` apart, as close to ``ys`` as a simple pass allows."""
    order = np.argsort(ys)
    out = list(ys)
    last = -np.inf
    for i in order:
        out[i] = max(ys[i], last + gap)
        last = out[i]
    return out


def _design_value(name: str, value: float, model: Model) -> str:
    """A design variable's chosen value for a title: lengths in mm, masses in g, else SI."""
    unit = model.morph.params[name].unit
    scale, shown = {"m": (1e3, "mm"), "kg": (1e3, "g")}.get(unit, (1.0, unit))
    return f"{value * scale:.4g} {shown}"


def stick_figure(model: Model, sol: Solution, path: Path, every: int = 3,
                 phases=None) -> Path:
    """The stride: faint stick figures every ``every`` nodes, five labelled poses (start,
    lift-off, apex, touch-down, end) with the body ellipse, and the body centre's path coloured
    by time (colour bar), solid in stance and dashed in flight."""
    from matplotlib.collections import LineCollection

    decl = model.sym.decl
    q, t, ph = sol.arrays["q"], sol.arrays["t"] * 1e3, sol.arrays["phase"]
    fig, ax = plt.subplots(figsize=(5.2, 8))
    cmap = plt.get_cmap("viridis")
    norm = plt.Normalize(t[0], t[-1])
    ellipses = model.ellipses()

    def draw(i, color, lw, alpha, body=True):
        pts = model.points(q[i])
        for a, b in decl.links:
            ax.plot([pts[a][0] * 1e3, pts[b][0] * 1e3], [pts[a][1] * 1e3, pts[b][1] * 1e3],
                    color=color, lw=lw, alpha=alpha, solid_capstyle="round")
        if body:
            for name, ea, eb in ellipses:
                ang = q[i][2] if name == decl.base.name else 0.0
                ax.add_patch(Ellipse((q[i][0] * 1e3, q[i][1] * 1e3), 2 * ea * 1e3,
                                     2 * eb * 1e3, angle=np.degrees(ang), fill=False,
                                     color=color, lw=lw * 0.8, alpha=alpha))

    for i in range(0, len(q), every):
        draw(i, "0.6", 0.6, 0.35, body=False)
    keys = _key_poses(sol, phases)
    for _, i in keys:
        draw(i, cmap(norm(t[i])), 2.0, 1.0)
    flight = np.array([("flight" in str(sol.arrays["phase_names"][k]))
                       if "phase_names" in sol.arrays else False for k in ph])
    if phases is not None:
        flight = np.array([not phases[k].contacts for k in ph])
    xy = q[:, :2] * 1e3
    segs = np.stack([xy[:-1], xy[1:]], axis=1)
    styles = ["--" if flight[k] and flight[k + 1] else "-" for k in range(len(segs))]
    lc = LineCollection(segs, cmap=cmap, norm=norm, linewidths=2.2, linestyles=styles)
    lc.set_array(0.5 * (t[:-1] + t[1:]))
    ax.add_collection(lc)
    ax.axvline(0.0, color="saddlebrown", lw=4)
    ax.autoscale_view()
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    xl = x1 + 0.06 * (x1 - x0)
    ys = _spread([xy[i, 1] for _, i in keys], gap=0.075 * (y1 - y0))
    for (label, i), yl in zip(keys, ys):
        ax.annotate(f"{label}\n{t[i]:.0f} ms", xy=(xy[i, 0], xy[i, 1]), xytext=(xl, yl),
                    fontsize=8, va="center", ha="left",
                    arrowprops=dict(arrowstyle="-", color="0.4", lw=0.6))
    ax.set_xlim(x0 - 0.05 * (x1 - x0), x1 + 0.45 * (x1 - x0))
    ax.text(-0.03 * (x1 - x0), y1 - 0.01 * (y1 - y0), "wall", color="saddlebrown",
            fontsize=8, va="top", ha="right", rotation=90)
    ax.plot([], [], "k-", lw=2, label="body centre, stance")
    ax.plot([], [], "k--", lw=2, label="body centre, flight")
    ax.plot([], [], "-", color="0.6", lw=0.8, label=f"pose every {every} nodes")
    cb = fig.colorbar(lc, ax=ax, orientation="horizontal", shrink=0.8, pad=0.07, aspect=30)
    cb.set_label("time (ms)")
    ax.set_xlabel("x, away from the wall (mm)")
    ax.set_ylabel("y, up the wall (mm)")
    ax.set_aspect("equal")
    ax.legend(loc="lower right", fontsize=8)
    cot = sol.summary.get("cot", np.nan)
    chosen = "".join(f", {k} = {_design_value(k, v, model)}"  # [design]: what was chosen
                     for k, v in (sol.summary.get("design") or {}).items())
    ax.set_title(f"{model.name}: one stride ({sol.summary.get('status', '')}, "
                 f"CoT {cot:.2f}{chosen})" if isinstance(cot, (int, float)) else model.name,
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def energy_work(model: Model, sol: Solution, phases, path: Path) -> Path:
    """Kinetic energy, potential energy gained and the cumulative positive-and-negative
    actuator work |tau qd| per joint (trapezoid on the nodes) against time, flight shaded."""
    from climbopt.labels import joint_label

    t, q, qd = sol.arrays["t"], sol.arrays["q"], sol.arrays["qd"]
    tau, t_seg = sol.arrays["tau"], sol.arrays["t_seg"]
    act = list(model.sym.act_index)
    T = np.array([model.kinetic_energy(a, b) for a, b in zip(q, qd)])
    V = np.array([model.potential_energy(a) for a in q])
    V -= V[0]
    # cumulative |tau qd| work per actuator by the trapezoid rule on the nodes
    k = np.clip(np.searchsorted(t_seg, t, side="right") - 1, 0, len(tau) - 1)
    pw = np.abs(tau[k] * qd[:, act])
    dt = np.diff(t)
    W = np.vstack([np.zeros(len(act)),
                   np.cumsum(0.5 * (pw[1:] + pw[:-1]) * dt[:, None], axis=0)])
    fig, ax = plt.subplots(figsize=(7, 4))
    for n, (a, b) in enumerate(_flight_spans(sol, phases)):
        ax.axvspan(a * 1e3, b * 1e3, color="0.9", label="flight" if n == 0 else None)
    ax.plot(t * 1e3, T * 1e3, color="tab:blue", label="kinetic energy")
    ax.plot(t * 1e3, V * 1e3, color="tab:green", label="potential energy gained")
    styles = ["--", "-.", ":", (0, (5, 1, 1, 1, 1, 1))]
    for i, name in enumerate(model.actuated):
        ax.plot(t * 1e3, W[:, i] * 1e3, ls=styles[i % len(styles)], color=f"C{i + 3}",
                label=f"work, {joint_label(name, model.joint_labels)}")
    ax.plot(t * 1e3, W.sum(axis=1) * 1e3, "k-", lw=1.5, label="work, all joints")
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("energy (mJ)")
    ax.legend(fontsize=8, ncol=2, loc="upper left")
    ax.set_title("energies and cumulative actuator work |tau qd|", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
_LINES = ("-", "--", "-.", ":")


def trajectory_overlay(solutions: dict[str, Solution], path: Path,
                       title: str | None = None) -> Path:
    """Body paths of several solutions (compare, the report), each with its own line style and
    marker so that coincident paths stay visible; an empty dict gives a figure that says so."""
    fig, ax = plt.subplots(figsize=(5, 6.5))
    n = max(len(solutions), 1)
    for j, (label, sol) in enumerate(solutions.items()):
        q = sol.arrays["q"]
        ax.plot(q[:, 0] * 1e3, q[:, 1] * 1e3, ls=_LINES[j % len(_LINES)],
                marker=_MARKERS[j % len(_MARKERS)], ms=7 - 4 * j / n, mfc="none",
                lw=2.4 - 1.6 * j / n, markevery=(j, max(len(q) // 12, 1)), label=label)
    if not solutions:
        ax.text(0.5, 0.5, "no solution to draw", transform=ax.transAxes, ha="center")
    ax.axvline(0.0, color="saddlebrown", lw=4)
    ax.set_xlabel("x, away from the wall (mm)")
    ax.set_ylabel("y, up the wall (mm)")
    ax.set_aspect("equal", adjustable="datalim")
    if solutions:
        ax.legend(fontsize=8, loc="best")
    ax.set_title(title or "body paths", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def _param_unit(spec, key: str) -> str | None:
    if not key.startswith("morphology.params."):
        return None
    from climbopt.plugin.registry import registry

    cls = registry().get("morphology", spec.morphology.name)
    p = getattr(cls, "params", {}).get(key.rsplit(".", 1)[-1])
    return getattr(p, "unit", None)


def sweep_plot(plan, rows, path: Path) -> Path:
    """The swept metric against the first axis (words and units on both axes; a log axis
    where the values span decades), one line per combination of the other axes; points that
    did not end optimal have no value: they are drawn as red crosses in a strip below the
    curves, with their status in the legend. For a sweep of task.jump_height the ballistic
    limit g dt^2 / 2 (eq. 1-2) is drawn."""
    from climbopt.labels import axis_label, metric_label, spans_decades

    axes = list(plan.axes)
    first, metric = axes[0], plan.metric
    spec0 = plan.points[0].spec
    xlabel, fx = axis_label(first, _param_unit(spec0, first))
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    groups: dict[str, list] = {}
    for r in rows:
        label = ", ".join(f"{axis_label(k)[0]} = {_scaled(r[k], axis_label(k)[1])}"
                          for k in axes[1:]) or metric_label(metric)
        groups.setdefault(label, []).append(r)
    numeric = all(isinstance(r[first], (int, float)) for r in rows)

    def xv(r):
        return r[first] * fx if numeric else str(r[first])

    for j, (label, rs) in enumerate(groups.items()):
        ok = [r for r in rs if r["status"] == "optimal"
              and isinstance(r.get(metric), (int, float))]
        ax.plot([xv(r) for r in ok], [r[metric] for r in ok], ls=_LINES[j % len(_LINES)],
                marker=_MARKERS[j % len(_MARKERS)], ms=5, label=label)
    bad = [r for r in rows if r["status"] != "optimal"]
    if numeric and spans_decades([r[first] for r in rows]):
        ax.set_xscale("log")
    vals = [r[metric] for r in rows if r["status"] == "optimal"
            and isinstance(r.get(metric), (int, float))]
    log_y = spans_decades(vals)
    if log_y:
        ax.set_yscale("log")
    if bad:  # their own strip under the axes: a status, no value
        strip = ax.inset_axes([0.0, -0.16, 1.0, 0.09], sharex=ax)
        strip.plot([xv(r) for r in bad], [0.0] * len(bad), "x", color="tab:red", ms=8, mew=2)
        strip.set_yticks([])
        strip.set_ylim(-1, 1)
        strip.set_ylabel("no\nsolution", rotation=0, ha="right", va="center", fontsize=8)
        strip.tick_params(labelbottom=True)
        ax.tick_params(labelbottom=False)
        ax.plot([], [], "x", color="tab:red", ms=8, mew=2,
                label="no solution (" + ", ".join(sorted({r["status"] for r in bad})) + ")")
        label_axis = strip
    else:
        label_axis = ax
    if first == "task.jump_height" and "task.stride_time" not in axes:
        dt = spec0.task.stride_time
        from climbopt.problem.resolve import resolve

        g = resolve(spec0).model.params.get("g", 9.81)
        ax.axvline(g * dt**2 / 2 * fx, color="k", ls="--", lw=1,
                   label=f"ballistic limit g dt\u00b2/2 = {g * dt**2 / 2 * 1e3:.1f} mm")
    label_axis.set_xlabel(xlabel)
    ax.set_ylabel(metric_label(metric))
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def _scaled(v, f: float):
    return f"{v * f:g}" if isinstance(v, (int, float)) else str(v)


def sensitivity(summary: dict, path: Path) -> Path:
    """The optimum's elasticities p / J dJ*/dp (climbopt.runs.sensitivity), largest first: the
    percentage change of the objective per percent change of each parameter and limit."""
    el = {k: v for k, v in (summary.get("elasticity") or {}).items() if np.isfinite(v)}
    keys = sorted(el, key=lambda k: abs(el[k]))
    fig, ax = plt.subplots(figsize=(6.0, 0.25 * len(keys) + 1.2))
    vals = [el[k] for k in keys]
    ax.barh(range(len(keys)), vals, color=["tab:red" if v > 0 else "tab:blue" for v in vals])
    ax.set_yticks(range(len(keys)), keys, fontsize=8)
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlabel("elasticity (p / J) dJ/dp: % change of the objective per % of p")
    J = summary.get("objective", np.nan)
    ax.set_title(f"sensitivity of the optimum (objective {J:.4g})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def scaling_figure(rows: list[dict], birds: list[dict], law, path: Path) -> Path:
    """``climbopt scale``: (a) the optimal mean velocity dy / dt of each scaled climber against
    its body mass, beside the ballistic limit sqrt(g dy / 2) at its jump height and the birds'
    measured velocities; (b) its CoT. Hollow: the stride time ended on its bound (the optimum
    lies beyond the range searched); a cross on the axis: no solution."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    mass = np.array([r["mass_kg"] for r in rows], float)
    order = np.argsort(mass)
    bal = np.array([np.nan if r["ballistic_velocity"] is None else r["ballistic_velocity"]
                    for r in rows], float)
    ax.plot(mass[order] * 1e3, bal[order], "k--", lw=1, label="ballistic limit sqrt(g dy / 2)")
    for i, r in enumerate(rows):
        m = r["mass_kg"] * 1e3
        lo, hi, dy = r.get("stride_time_min"), r.get("stride_time_max"), r["jump_height"]
        if lo and hi and dy:  # the velocities the stride-time bounds allow
            ax.plot([m, m], [dy / hi, dy / lo], color="0.75", lw=3, solid_capstyle="butt",
                    zorder=0)
        if r["velocity"] is None:
            ax.plot(m, 0.0, "x", color="tab:red", ms=8, clip_on=False)
            bx.plot(m, 0.0, "x", color="tab:red", ms=8, clip_on=False)
            continue
        face = "none" if r["stride_time_at_bound"] else "tab:blue"
        ax.plot(m, r["velocity"], "o", mec="tab:blue", mfc=face, ms=7)
        bx.plot(m, r["cot"], "o", mec="tab:blue", mfc=face, ms=7)
        ax.annotate(r["species"], (m, r["velocity"]), fontsize=7,
                    xytext=(5, 6 if i % 2 else -10), textcoords="offset points")
    for b in birds:
        ax.plot(b["mass_kg"] * 1e3, b["velocity"], "s" if not b["synthetic"] else "D",
                color="tab:green" if not b["synthetic"] else "tab:gray", ms=5)
    ax.plot([], [], "o", mec="tab:blue", mfc="tab:blue", label="model, optimal stride time")
    ax.plot([], [], "o", mec="tab:blue", mfc="none", label="model, stride time at its bound")
    ax.plot([], [], "x", color="tab:red", label="model, no solution")
    ax.plot([], [], color="0.75", lw=3, label="velocities the stride-time bounds allow")
    if any(not b["synthetic"] for b in birds):
        ax.plot([], [], "s", color="tab:green", ms=5, label="birds, measured")
    if any(b["synthetic"] for b in birds):
        ax.plot([], [], "D", color="tab:gray", ms=5, label="synthetic tracks (not birds)")
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    for a in (ax, bx):
        a.set_xscale("log")
        a.xaxis.set_major_formatter(ScalarFormatter())
        a.xaxis.set_minor_formatter(NullFormatter())
        a.set_xlabel("body mass (g)")
        a.grid(alpha=0.3, which="both")
    ax.set_ylabel("mean climbing velocity dy / dt (m/s)")
    ax.set_ylim(bottom=0.0)
    ax.legend(fontsize=7, loc="upper left")
    bx.set_ylabel("CoT (1)")
    cots = [r["cot"] for r in rows if r["cot"] is not None]
    bx.set_ylim(0.0, 1.15 * max(cots) if cots else 1.0)
    ax.set_title(f"(a) velocity, law {law.name!r}", fontsize=10)
    bx.set_title("(b) cost of transport at the optimum", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path
