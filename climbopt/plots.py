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


def stick_figure(model: Model, sol: Solution, path: Path, every: int = 3) -> Path:
    decl = model.sym.decl
    q = sol.arrays["q"]
    fig, ax = plt.subplots(figsize=(4.5, 7))
    ax.axvline(0.0, color="saddlebrown", lw=3, label="wall")
    cmap = plt.get_cmap("viridis")
    idx = list(range(0, len(q), every)) + [len(q) - 1]
    ellipses = model.ellipses()
    for c, i in enumerate(idx):
        pts = model.points(q[i])
        col = cmap(c / max(len(idx) - 1, 1))
        for a, b in decl.links:
            ax.plot([pts[a][0] * 1e3, pts[b][0] * 1e3], [pts[a][1] * 1e3, pts[b][1] * 1e3],
                    color=col, lw=1.2, alpha=0.8)
        for body, ea, eb in ellipses:
            ang = q[i][2] if body == decl.base.name else 0.0
            ax.add_patch(Ellipse((q[i][0] * 1e3, q[i][1] * 1e3), 2 * ea * 1e3, 2 * eb * 1e3,
                                 angle=np.degrees(ang), fill=False, color=col, lw=0.8))
    ax.plot(q[:, 0] * 1e3, q[:, 1] * 1e3, "k.-", ms=2, lw=1, label="body centre")
    ax.set_xlabel("x (mm, from the wall)")
    ax.set_ylabel("y (mm)")
    ax.set_aspect("equal")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"{model.name}: stride (CoT {sol.summary.get('cot', np.nan):.2f})")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def energy_work(model: Model, sol: Solution, phases, path: Path) -> Path:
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
    for a, b in _flight_spans(sol, phases):
        ax.axvspan(a * 1e3, b * 1e3, color="0.9", label="flight")
    ax.plot(t * 1e3, T * 1e3, label="kinetic")
    ax.plot(t * 1e3, V * 1e3, label="potential gained")
    for i, name in enumerate(model.actuated):
        ax.plot(t * 1e3, W[:, i] * 1e3, "--", label=f"work {name}")
    ax.plot(t * 1e3, W.sum(axis=1) * 1e3, "k-", lw=1.5, label="work, total")
    ax.set_xlabel("t (ms)")
    ax.set_ylabel("energy (mJ)")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("energies and work per actuator (nodes; |tau qd| trapezoid)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def trajectory_overlay(solutions: dict[str, Solution], path: Path) -> Path:
    """Body paths of several solutions (compare, sweeps)."""
    fig, ax = plt.subplots(figsize=(4.5, 6))
    for label, sol in solutions.items():
        q = sol.arrays["q"]
        ax.plot(q[:, 0] * 1e3, q[:, 1] * 1e3, ".-", ms=2, label=label)
    ax.axvline(0.0, color="saddlebrown", lw=3)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def sweep_plot(plan, rows, path: Path) -> Path:
    """The swept metric against the first axis, one line per combination of the other axes;
    points that did not end optimal are marked (x) on the axis with their status. For a sweep
    of task.jump_height the ballistic limit g dt^2 / 2 (eq. 1-2) is drawn."""
    axes = list(plan.axes)
    first, metric = axes[0], plan.metric
    fig, ax = plt.subplots(figsize=(6, 4))
    groups: dict[str, list] = {}
    for r in rows:
        label = ", ".join(f"{k}={r[k]}" for k in axes[1:]) or metric
        groups.setdefault(label, []).append(r)
    numeric = all(isinstance(r[first], (int, float)) for r in rows)
    for label, rs in groups.items():
        ok = [r for r in rs if r["status"] == "optimal" and isinstance(r.get(metric), float)]
        xs = [r[first] if numeric else str(r[first]) for r in ok]
        ax.plot(xs, [r[metric] for r in ok], "o-", ms=4, label=label)
    bad = [r for r in rows if r["status"] != "optimal"]
    if bad:
        ax.plot([r[first] if numeric else str(r[first]) for r in bad], [0.0] * len(bad), "rx",
                ms=8, label="not optimal (" + ", ".join(sorted({r["status"] for r in bad}))
                + ")")
    if first == "task.jump_height" and "task.stride_time" not in axes:
        spec = plan.points[0].spec
        dt = spec.task.stride_time
        from climbopt.problem.resolve import resolve

        g = resolve(spec).model.params["g"]
        ax.axvline(g * dt**2 / 2, color="k", ls="--", lw=1,
                   label=f"ballistic limit g dt^2/2 = {g * dt**2 / 2 * 1e3:.1f} mm")
    ax.set_xlabel(first)
    ax.set_ylabel(metric)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
