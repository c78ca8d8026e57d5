"""``climbopt animate RUN``: the climb as a stick-figure animation (matplotlib.animation).

Frames follow the re-simulated motion (:func:`climbopt.runs.verify.resimulate`) at ``--fps``
frames per second of climbing slowed down ``--slow`` times (default 20: a 0.14 s stride plays
in about 3 s), with the wall, the body path so far, the phase and the time. ``.gif`` is written
with pillow (matplotlib's dependency); ``.mp4`` needs ffmpeg on PATH: without it the command
says so and exits 2 before drawing anything.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from climbopt.errors import SpecError


def frames(sol, model, phases, n_frames: int):
    """(t, q, phase name) of ``n_frames`` instants, from the re-simulated motion where it
    succeeded, else interpolated between the nodes."""
    from climbopt.runs.export import table

    names, _, cols = table(sol, model, phases, dense=8)
    t = cols["t"]
    coords = [str(c) for c in sol.arrays["coordinates"]]
    q = np.column_stack([cols[f"q.{c}"] for c in coords])
    ph = cols["phase"]
    if len(t) < 2 or not np.all(np.isfinite(q)) or t[-1] < sol.arrays["t"][-1] * 0.999:
        t, q = sol.arrays["t"], sol.arrays["q"]
        pn = [str(p) for p in sol.arrays["phase_names"]]
        ph = np.array([pn[int(i)] for i in sol.arrays["phase"]])
    ts = np.linspace(t[0], t[-1], n_frames)
    idx = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, len(t) - 1)
    qs = np.column_stack([np.interp(ts, t, q[:, i]) for i in range(q.shape[1])])
    return ts, qs, ph[idx]


def animate(folder: Path, out: Path, fps: int = 25, slow: float = 20.0, dpi: int = 100) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation
    from matplotlib.patches import Ellipse

    from climbopt.runs.export import load_run

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise SpecError("--out", f"must end in .gif or .mp4; got {out.name!r}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise SpecError("--out", "an .mp4 needs ffmpeg on PATH (apt-get install ffmpeg); "
                        "write a .gif instead (pillow), e.g. --out climb.gif")
    sol, model, phases = load_run(folder)
    duration = float(sol.arrays["t"][-1] - sol.arrays["t"][0])
    n = max(int(round(duration * slow * fps)), 2)
    ts, qs, phs = frames(sol, model, phases, n)
    decl = model.sym.decl
    allp = [model.points(q) for q in qs]
    xs = np.array([[p[0] for p in d.values()] for d in allp]) * 1e3
    ys = np.array([[p[1] for p in d.values()] for d in allp]) * 1e3
    fig, ax = plt.subplots(figsize=(4, 6))
    pad = 8.0
    ax.set_xlim(min(xs.min(), 0) - pad, xs.max() + pad)
    ax.set_ylim(ys.min() - pad, ys.max() + pad)
    ax.set_aspect("equal")
    ax.axvspan(ax.get_xlim()[0], 0.0, color="burlywood", alpha=0.6)
    ax.axvline(0.0, color="saddlebrown", lw=3)
    ax.text(0.03, 0.02, "wall", transform=ax.transAxes, color="saddlebrown", fontsize=8)
    ax.set_xlabel("x, away from the wall (mm)")
    ax.set_ylabel("y, up the wall (mm)")
    links = [ax.plot([], [], "-", color="k", lw=2.2, solid_capstyle="round")[0]
             for _ in decl.links]
    path_line, = ax.plot([], [], "--", color="tab:blue", lw=1)
    ells = []
    for name, ea, eb in model.ellipses():
        e = Ellipse((0, 0), 2 * ea * 1e3, 2 * eb * 1e3, fill=True, fc="tab:orange",
                    ec="k", alpha=0.8)
        ax.add_patch(e)
        ells.append((name, e))
    label = ax.text(0.97, 0.97, "", transform=ax.transAxes, va="top", ha="right", fontsize=9,
                    family="monospace")
    cot = sol.summary.get("cot")
    ax.set_title(f"{model.name}: {sol.summary.get('status', '')}"
                 + (f", CoT {cot:.2f}" if isinstance(cot, (int, float)) else ""), fontsize=10)
    fig.tight_layout()

    def draw(k):
        pts = allp[k]
        for line, (a, b) in zip(links, decl.links):
            line.set_data([pts[a][0] * 1e3, pts[b][0] * 1e3], [pts[a][1] * 1e3, pts[b][1] * 1e3])
        for name, e in ells:
            e.set_center((qs[k][0] * 1e3, qs[k][1] * 1e3))
            e.set_angle(np.degrees(qs[k][2]) if name == decl.base.name else 0.0)
        path_line.set_data(qs[: k + 1, 0] * 1e3, qs[: k + 1, 1] * 1e3)
        label.set_text(f"t = {(ts[k] - ts[0]) * 1e3:6.1f} ms\n{phs[k]}")
        return [*links, path_line, label, *(e for _, e in ells)]

    anim = animation.FuncAnimation(fig, draw, frames=len(ts), blit=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = animation.PillowWriter(fps=fps) if suffix == ".gif" else \
        animation.FFMpegWriter(fps=fps)
    anim.save(str(out), writer=writer, dpi=dpi)
    plt.close(fig)
    return out


def add_parser(sub) -> None:
    a = sub.add_parser("animate", help="a stick-figure animation of a run's climb (GIF, MP4)")
    a.add_argument("run", type=Path, help="run folder (as `climbopt run` printed it)")
    a.add_argument("--out", type=Path, default=None,
                   help="climb.gif (pillow) or climb.mp4 (needs ffmpeg); default RUN/climb.gif")
    a.add_argument("--fps", type=int, default=25, help="frames per second (default 25)")
    a.add_argument("--slow", type=float, default=20.0,
                   help="slow-motion factor (default 20: 1 ms of climbing is 20 ms of video)")


def main_animate(args) -> int:
    if args.fps < 1 or args.slow <= 0:
        raise SpecError("--fps/--slow", "must be positive")
    out = args.out or (args.run / "climb.gif")
    path = animate(args.run, out, fps=args.fps, slow=args.slow)
    print(f"saved         {path}")
    return 0
