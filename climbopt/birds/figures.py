"""Figures of the bird analysis, in the style of climbopt.plots (Agg, dpi 120):

- ``gait_figure``: the paper's Fig. 3, normalised positions and pitch against relative time,
  each jump grey (Norberg's treecreeper red, if among the tracks), the average blue with a
  +-1 standard deviation band, and the time without foot contact per jump;
- ``jump_figure``: Fig. 4, jump height against jump time with error bars (+-1 frame in time,
  the length range in height) and the ballistic limit y = g t^2 / 2 (eq. 1-2);
- ``forces_figure``: the net force on the body (Sec. II-A-3) and the surface force in units of
  body weight, and the net torque, against relative time;
- ``overlay_figure``: Fig. 6 style, the bird average over an optimised trajectory, both
  normalised by jump height and stride time.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from climbopt.birds.dataset import G  # noqa: E402
from climbopt.birds.forces import NetForces  # noqa: E402
from climbopt.birds.kinematics import Gait, Jump, ballistic_limit  # noqa: E402

X_OFFSET = 0.2  # Fig. 3 starts every x at 0.2 "for illustration purposes"


def _is_norberg(j: Jump) -> bool:
    return j.track.species == "Treecreeper Norberg"


def _style(j: Jump) -> dict:
    return ({"color": "tab:red", "lw": 1.4, "marker": ".", "ms": 4} if _is_norberg(j)
            else {"color": "0.6", "lw": 0.9})


def _band(ax, u, gait: Gait, key: str, offset: float = 0.0, label: str = "average") -> None:
    m, s = gait.mean[key] + offset, gait.std[key]
    ax.fill_between(u, m - s, m + s, color="tab:blue", alpha=0.18, lw=0)
    ax.plot(u, m, color="tab:blue", lw=2, label=label)


def gait_figure(jumps: list[Jump], gait: Gait, path: Path) -> Path:
    fig = plt.figure(figsize=(11, 6.5))
    gs = fig.add_gridspec(4, 2, width_ratios=[1, 1.6])
    ax_a = fig.add_subplot(gs[:, 0])
    axs = [fig.add_subplot(gs[i, 1]) for i in range(4)]
    for j in jumps:
        d = j.normalised()
        st = _style(j)
        ax_a.plot(d["x_n"] + X_OFFSET, d["y_n"], **st)
        for ax, k in zip(axs[:3], ("x_n", "y_n", "phi_deg")):
            ax.plot(d["t_rel"], d[k] + (X_OFFSET if k == "x_n" else 0.0), **st)
    u = gait.t_rel
    ax_a.plot(gait.mean["x_n"] + X_OFFSET, gait.mean["y_n"], color="tab:blue", lw=2,
              label=f"average of {gait.n_jumps}")
    ax_a.axvline(0.0, color="saddlebrown", lw=3, label="trunk (illustrative)")
    ax_a.set_xlabel(f"x / dy (+{X_OFFSET}, illustrative)")
    ax_a.set_ylabel("y / dy")
    ax_a.set_title("(a) body path")
    ax_a.set_aspect("equal", adjustable="datalim")
    ax_a.legend(fontsize=7, loc="lower right")
    _band(axs[0], u, gait, "x_n", X_OFFSET)
    _band(axs[1], u, gait, "y_n")
    _band(axs[2], u, gait, "phi_deg")
    for ax, lab in zip(axs[:3], (f"x / dy (+{X_OFFSET})", "y / dy", "pitch change (deg)")):
        ax.set_ylabel(lab, fontsize=8)
    axs[2].axhline(0.0, color="k", lw=0.5)
    for i, j in enumerate(jumps):
        a, b = j.fraction("foot", "off"), j.fraction("foot", "on")
        if np.isfinite(a):
            axs[3].plot([a, b if np.isfinite(b) else 1.0], [i, i], lw=3,
                        color=_style(j)["color"])
    if np.isfinite(gait.flight_start):
        axs[3].plot([gait.flight_start, gait.flight_end], [-1, -1], lw=5, color="tab:blue",
                    label=f"mean {gait.flight_start:.0%}-{gait.flight_end:.0%}")
        axs[3].legend(fontsize=7, loc="upper left")
    axs[3].set_ylim(-2, len(jumps))
    axs[3].set_yticks([])
    axs[3].set_ylabel("no foot\ncontact", fontsize=8)
    axs[3].set_xlabel("t / dt")
    for ax in axs:
        ax.set_xlim(0, 1)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Bird gait, {gait.n_jumps} jump(s), normalised by jump height "
                 "(grey: jumps; blue: mean +- sd)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def jump_figure(jumps: list[Jump], path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    species = sorted({j.track.species for j in jumps})
    colours = {s: plt.get_cmap("tab10")(i % 10) for i, s in enumerate(species)}
    seen = set()
    for j in jumps:
        s = j.track.species
        ax.errorbar(j.dt, j.dy, xerr=j.dt_err,
                    yerr=[[j.dy - j.dy_min], [j.dy_max - j.dy]], fmt="o", ms=5, capsize=3,
                    color=colours[s], label=None if s in seen else s)
        seen.add(s)
    tmax = 1.2 * max(j.dt + j.dt_err for j in jumps)
    t = np.linspace(0, tmax, 200)
    ax.plot(t, ballistic_limit(t), "k--", label=r"ballistic limit $g\,t^2/2$")
    ax.set_xlim(0, tmax)
    ax.set_ylim(0, 1.15 * max(max(j.dy_max for j in jumps), float(ballistic_limit(tmax)) / 2))
    ax.set_xlabel("jump time dt (s)")
    ax.set_ylabel("jump height dy (m)")
    ax.set_title("Jump height against jump time (error bars: 1 frame, length range)",
                 fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def forces_figure(jumps: list[Jump], forces: list[NetForces], path: Path) -> Path:
    """Net and surface force (in body weights) and net torque against relative time. Within half
    a Savitzky-Golay window of either end the accelerations come from the filter's edge fit
    (flat, not measured): those frames are drawn thin and dotted."""
    fig, axs = plt.subplots(3, 1, figsize=(7.5, 8), sharex=True)
    for j, f in zip(jumps, forces):
        mg = f.body.mass * G
        u = j.t_rel
        h = max(int(getattr(j, "sg_window", 1)) // 2, 0)
        mid = slice(h, len(u) - h) if len(u) > 2 * h + 1 else slice(0, len(u))
        series = ((0, f.f_net[:, 1] / mg, "-"), (1, f.f_surface[:, 1] / mg, "-"),
                  (1, f.f_surface[:, 0] / mg, "--"), (2, f.torque_net * 1e3, "-"))
        color = None
        for k, y, ls in series:
            line, = axs[k].plot(u[mid], y[mid], ls=ls, color=color,
                                label=j.name if (k, ls) == (0, "-") else None)
            color = line.get_color()
            for edge in (slice(0, h + 1), slice(len(u) - h - 1, len(u))):
                if h:
                    axs[k].plot(u[edge], y[edge], ":", color=color, lw=0.8, alpha=0.7)
        fl = np.flatnonzero(f.contact == 0)
        if len(fl):  # from the first frame without contact to the first with contact again
            for ax in axs:
                ax.axvspan(u[fl[0]], u[min(fl[-1] + 1, len(u) - 1)], color="0.85", alpha=0.3,
                           lw=0)
    axs[0].axhline(-1.0, color="k", lw=0.6, ls=":")
    axs[0].set_ylabel("net vertical force\n(body weights)")
    axs[1].set_ylabel("surface force (body weights)\nvertical solid, horizontal dashed")
    axs[2].set_ylabel("net torque (mN m)")
    axs[2].set_xlabel("relative time t / dt (shaded: no contact; dotted: filter edge)")
    handles, labels = axs[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=9,
               frameon=False)
    for ax in axs:
        ax.grid(alpha=0.3)
    axs[0].set_title("Inverse dynamics of the body ellipsoid (Savitzky-Golay accelerations)",
                     fontsize=10)
    rows = (len(labels) + 3) // 4
    fig.tight_layout(rect=(0, 0.03 * rows + 0.02, 1, 1))
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def normalised_solution(arrays: dict, summary: dict) -> dict[str, np.ndarray | float]:
    """An optimised run's body path normalised like the birds: (x - x0, y - y0) / dy and
    t / stride time, phi - phi0 in degrees; dy and the stride time from the spec's task (or
    the path itself)."""
    t = np.asarray(arrays["t"], dtype=float)
    q = np.asarray(arrays["q"], dtype=float)
    task = (summary.get("spec") or {}).get("task") or {}
    dy = float(task.get("jump_height") or (q[-1, 1] - q[0, 1]))
    dt = float(task.get("stride_time") or (t[-1] - t[0]))
    out: dict[str, np.ndarray | float] = {
        "t_rel": (t - t[0]) / dt, "x_n": (q[:, 0] - q[0, 0]) / dy, "y_n": (q[:, 1] - q[0, 1]) / dy,
        "phi_deg": np.degrees(q[:, 2] - q[0, 2]), "dy": dy, "dt": dt}
    start = 0.0
    for ph in summary.get("phases") or []:
        dur = float(ph.get("duration") or 0.0)
        if not ph.get("contacts"):
            out["flight"] = np.array([start, start + dur]) / dt
        start += dur
    return out


def overlay_figure(gait: Gait, arrays: dict, summary: dict, path: Path, label: str) -> Path:
    s = normalised_solution(arrays, summary)
    fig = plt.figure(figsize=(10, 6))
    gs = fig.add_gridspec(3, 2, width_ratios=[1, 1.6])
    ax_a = fig.add_subplot(gs[:, 0])
    axs = [fig.add_subplot(gs[i, 1]) for i in range(3)]
    ax_a.plot(gait.mean["x_n"], gait.mean["y_n"], color="tab:purple", lw=2,
              label=f"birds, mean of {gait.n_jumps}")
    ax_a.plot(s["x_n"], s["y_n"], color="navy", lw=1.5, marker=".", ms=3, label=label)
    ax_a.set_xlabel("(x - x0) / dy")
    ax_a.set_ylabel("(y - y0) / dy")
    ax_a.set_aspect("equal", adjustable="datalim")
    ax_a.legend(fontsize=7)
    ax_a.set_title(f"model dy {s['dy'] * 1e3:.0f} mm, dt {s['dt'] * 1e3:.1f} ms", fontsize=9)
    for ax, k, lab in zip(axs, ("x_n", "y_n", "phi_deg"),
                          ("(x - x0) / dy", "(y - y0) / dy", "phi - phi0 (deg)")):
        m, sd = gait.mean[k], gait.std[k]
        ax.fill_between(gait.t_rel, m - sd, m + sd, color="tab:purple", alpha=0.18, lw=0)
        ax.plot(gait.t_rel, m, color="tab:purple", lw=2)
        ax.plot(s["t_rel"], s[k], color="navy", lw=1.5)
        if "flight" in s:
            ax.axvspan(*s["flight"], color="0.9", lw=0)
        ax.set_ylabel(lab, fontsize=8)
        ax.set_xlim(0, 1)
        ax.grid(alpha=0.3)
    axs[-1].set_xlabel("t / dt (shaded: model flight)")
    fig.suptitle("Optimised trajectory against the bird average (as Fig. 6)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
