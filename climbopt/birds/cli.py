"""``climbopt birds TRACK.csv ... --out DIR``: the bird video analysis (Sec. II-A, III-A).

Every input (tracks, sidecars, the overlay run, the video to stabilise) is validated, and all
results computed, before anything is written; bad input raises SpecError (exit 2, nothing
written). Outputs (docs/birds.md): ``jumps.csv`` (one row per track, docs/birds.md),
``gait_average.csv``, ``tracks/NAME_kinematics.csv`` (SI series with velocities,
accelerations and net forces), ``summary.json``, ``gait.png`` (Fig. 3),
``jump_height_time.png`` (Fig. 4), ``net_forces.png``, ``overlay.png`` (with ``--overlay``,
as Fig. 6), ``stabilised.mp4`` and ``stabilised_transforms.csv`` (with ``--stabilise``).
Files of the same names in DIR are overwritten. One MLflow run in the experiment "birds".
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # the pipeline (scipy.signal, matplotlib) loads only when `birds` runs
    from climbopt.birds.forces import NetForces
    from climbopt.birds.kinematics import Gait, Jump
from climbopt.errors import SpecError

JUMP_COLUMNS = (
    "track", "species", "synthetic", "fps", "n_frames", "n_filled", "length_px",
    "scale_m_per_px", "jump_height_m", "jump_height_min_m", "jump_height_max_m", "jump_time_s",
    "jump_time_err_s", "mean_velocity_m_s", "ballistic_limit_m", "ballistic_ratio",
    "under_ballistic_limit", "flight_start_frac", "flight_end_frac", "tail_off_frac",
    "peak_pitch_deg", "mass_kg", "inertia_kg_m2", "peak_surface_force_bw", "peak_abs_torque_N_m",
    "flight_surface_force_rms_bw", "sg_window_frames")


def add_parser(sub) -> None:
    p = sub.add_parser("birds", help="analyse tracked bird videos: gait, ballistic limit, "
                       "net forces (paper Sec. II-A, III-A; docs/birds.md)")
    p.add_argument("tracks", nargs="*", metavar="TRACK.csv",
                   help="track CSVs, each with NAME.json beside it (docs/birds.md)")
    p.add_argument("--out", type=Path, default=Path("runs/out/birds"), metavar="DIR",
                   help="output folder (default runs/out/birds)")
    p.add_argument("--no-track", action="store_true", help="do not log to MLflow")
    p.add_argument("--overlay", type=Path, default=None, metavar="RUN_DIR",
                   help="overlay the bird average on this optimised run's solution (Fig. 6)")
    p.add_argument("--samples", type=int, default=101,
                   help="samples per stride for resampling and averaging (default 101)")
    p.add_argument("--sg-window", type=float, default=0.03, metavar="SECONDS",
                   help="Savitzky-Golay window in seconds (odd frames, default 0.03)")
    p.add_argument("--sg-order", type=int, default=2,
                   help="Savitzky-Golay polynomial degree (default 2)")
    p.add_argument("--stabilise", type=Path, default=None, metavar="VIDEO",
                   help="also stabilise this video into DIR/stabilised.mp4")
    p.add_argument("--roi", type=int, nargs=4, default=None, metavar=("X", "Y", "W", "H"),
                   help="background region of the first frame for --stabilise (pixels)")


def _f(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return "" if not math.isfinite(float(v)) else f"{float(v):.6g}"
    return v


def jump_row(j: Jump, f: NetForces) -> dict[str, Any]:
    fs = f.summary()
    return {
        "track": j.name, "species": j.track.species, "synthetic": j.track.synthetic,
        "fps": j.track.fps, "n_frames": j.track.n_frames, "n_filled": j.track.n_filled,
        "length_px": j.track.length_px, "scale_m_per_px": j.scale, "jump_height_m": j.dy,
        "jump_height_min_m": j.dy_min, "jump_height_max_m": j.dy_max, "jump_time_s": j.dt,
        "jump_time_err_s": j.dt_err, "mean_velocity_m_s": j.mean_velocity,
        "ballistic_limit_m": j.limit, "ballistic_ratio": j.dy / j.limit,
        "under_ballistic_limit": j.under_limit, "flight_start_frac": j.fraction("foot", "off"),
        "flight_end_frac": j.fraction("foot", "on"), "tail_off_frac": j.fraction("tail", "off"),
        "peak_pitch_deg": j.peak_pitch_deg, "mass_kg": fs["mass_kg"],
        "inertia_kg_m2": fs["inertia_kg_m2"], "peak_surface_force_bw": fs["peak_surface_force_bw"],
        "peak_abs_torque_N_m": fs["peak_abs_torque_N_m"],
        "flight_surface_force_rms_bw": fs["flight_surface_force_rms_bw"],
        "sg_window_frames": j.sg_window}


def _write_csv(path: Path, header, rows) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([_f(v) for v in r])


def _summary(jumps: list[Jump], gait: Gait) -> dict[str, Any]:
    from climbopt.birds.dataset import REPORTED

    fastest = max(jumps, key=lambda j: j.mean_velocity)
    return {
        "n_jumps": len(jumps), "species": sorted({j.track.species for j in jumps}),
        "synthetic_tracks": [j.name for j in jumps if j.track.synthetic],
        "flight_start_fraction_mean": gait.flight_start, "flight_end_fraction_mean":
        gait.flight_end, "tail_off_fraction_mean": gait.tail_off,
        "peak_pitch_deg_mean": gait.peak_pitch_deg,
        "all_under_ballistic_limit": all(j.under_limit for j in jumps),
        "fastest_track": fastest.name, "fastest_species": fastest.track.species,
        "fastest_mean_velocity_m_s": fastest.mean_velocity,
        "paper_reported": REPORTED}


def _validate_args(args) -> None:
    if not args.tracks and args.stabilise is None:
        raise SpecError("TRACKS", "give at least one track (or --stabilise VIDEO)")
    if args.samples < 2:
        raise SpecError("--samples", f"must be >= 2, got {args.samples}")
    if not (args.sg_window > 0 and math.isfinite(args.sg_window)):
        raise SpecError("--sg-window", f"must be > 0 s, got {args.sg_window}")
    if not 1 <= args.sg_order <= 5:
        raise SpecError("--sg-order", f"must be 1..5, got {args.sg_order}")
    if args.roi is not None and args.stabilise is None:
        raise SpecError("--roi", "only with --stabilise")
    if args.out.exists() and not args.out.is_dir():
        raise SpecError("--out", f"{str(args.out)!r} exists and is not a folder")


def _load_overlay(run_dir: Path):
    from climbopt.runs.solution import Solution

    try:
        sol = Solution.load(run_dir)
    except (OSError, ValueError, KeyError) as exc:
        raise SpecError("--overlay", f"cannot read a solution in {str(run_dir)!r}: {exc}") from None
    for k in ("t", "q"):
        if k not in sol.arrays:
            raise SpecError("--overlay", f"{run_dir}/solution.npz has no {k!r}")
    return sol


def main_birds(args) -> int:
    from climbopt.birds.forces import inverse_dynamics
    from climbopt.birds.kinematics import analyse, average_gait
    from climbopt.birds.tracks import load_tracks

    _validate_args(args)
    tracks = load_tracks(args.tracks)
    jumps = [analyse(t, args.sg_window, args.sg_order) for t in tracks]
    forces = [inverse_dynamics(j) for j in jumps]
    gait = average_gait(jumps, args.samples) if jumps else None
    sol = _load_overlay(args.overlay) if args.overlay is not None else None
    if sol is not None and gait is None:
        raise SpecError("--overlay", "needs tracks to average")
    out: Path = args.out
    with tempfile.TemporaryDirectory() as tmp:
        stab = None
        if args.stabilise is not None:  # before any output: it can still fail on bad video
            from climbopt.birds.stabilise import check_video, stabilise_video

            check_video(args.stabilise)
            stab = stabilise_video(args.stabilise, Path(tmp) / "stabilised.mp4",
                                   tuple(args.roi) if args.roi else None)
        out.mkdir(parents=True, exist_ok=True)
        for f in Path(tmp).iterdir():
            shutil.move(str(f), out / f.name)
    summary: dict[str, Any] = {}
    if jumps:
        summary = _write_results(out, jumps, forces, gait, sol, args)
        _print_table(jumps, summary, out)
    if stab is not None:
        summary["stabilise"] = stab
        print(f"stabilised {args.stabilise} -> {out / 'stabilised.mp4'}: "
              f"{int(stab['n_frames'])} frames, max shift {stab['max_shift_px']:.2f} px, "
              f"max rotation {stab['max_angle_deg']:.2f} deg")
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    if not args.no_track:
        _track(out, jumps, summary, args)
    return 0


def _write_results(out: Path, jumps, forces, gait: Gait, sol, args) -> dict[str, Any]:
    from climbopt.birds.figures import forces_figure, gait_figure, jump_figure, overlay_figure

    rows = [jump_row(j, f) for j, f in zip(jumps, forces)]
    _write_csv(out / "jumps.csv", JUMP_COLUMNS, [[r[c] for c in JUMP_COLUMNS] for r in rows])
    keys = ("x_n", "y_n", "phi_deg", "foot_contact", "tail_contact")
    _write_csv(out / "gait_average.csv",
               ["t_rel", *[f"{k}_{s}" for k in keys for s in ("mean", "std")]],
               zip(gait.t_rel, *[getattr(gait, s)[k] for k in keys for s in ("mean", "std")]))
    (out / "tracks").mkdir(exist_ok=True)
    for j, f in zip(jumps, forces):
        ft = f.table()
        cols = {"frame": j.track.frame, "t_s": j.t, "t_rel": j.t_rel, "x_m": j.x, "y_m": j.y,
                "phi_rad": j.phi, "vx_m_s": j.v[:, 0], "vy_m_s": j.v[:, 1],
                "omega_rad_s": j.v[:, 2], "ax_m_s2": j.a[:, 0], "ay_m_s2": j.a[:, 1],
                "alpha_rad_s2": j.a[:, 2], **{k: v for k, v in ft.items() if k != "t_s"},
                "foot_contact": j.track.foot_contact, "tail_contact": j.track.tail_contact}
        _write_csv(out / "tracks" / f"{j.name}_kinematics.csv", list(cols),
                   zip(*cols.values()))
    gait_figure(jumps, gait, out / "gait.png")
    jump_figure(jumps, out / "jump_height_time.png")
    forces_figure(jumps, forces, out / "net_forces.png")
    summary = _summary(jumps, gait)
    if sol is not None:
        overlay_figure(gait, sol.arrays, sol.summary, out / "overlay.png",
                       label=f"optimised ({Path(args.overlay).name})")
        summary["overlay_run"] = str(args.overlay)
    return summary


def _print_table(jumps: list[Jump], summary: dict[str, Any], out: Path) -> None:
    print(f"{'track':<24}{'species':<22}{'dy mm':>8}{'range mm':>15}{'dt s':>8}{'v m/s':>7}"
          f"{'limit mm':>9}{'under':>6}{'flight':>11}")
    for j in jumps:
        a, b = j.fraction("foot", "off"), j.fraction("foot", "on")
        print(f"{j.name[:23]:<24}{j.track.species[:21]:<22}{j.dy * 1e3:8.1f}"
              f"{f'{j.dy_min * 1e3:.1f}-{j.dy_max * 1e3:.1f}':>15}{j.dt:8.3f}"
              f"{j.mean_velocity:7.2f}{j.limit * 1e3:9.1f}{'yes' if j.under_limit else 'NO':>6}"
              f"{f'{a:.0%}-{b:.0%}':>11}")
    print(f"average: flight {summary['flight_start_fraction_mean']:.0%} to "
          f"{summary['flight_end_fraction_mean']:.0%} of the stride, peak pitch "
          f"{summary['peak_pitch_deg_mean']:.1f} deg; all under the ballistic limit: "
          f"{summary['all_under_ballistic_limit']} (paper: 52 % to 81 %, about 15 deg, yes)")
    if summary["synthetic_tracks"]:
        print(f"note: synthetic tracks (not bird data): {', '.join(summary['synthetic_tracks'])}")
    print(f"saved         {out}")


def _track(out: Path, jumps: list[Jump], summary: dict[str, Any], args) -> None:
    from climbopt.tracking.store import log_run

    metrics: dict[str, float] = {}
    for k in ("flight_start_fraction_mean", "flight_end_fraction_mean", "peak_pitch_deg_mean",
              "fastest_mean_velocity_m_s", "n_jumps"):
        v = summary.get(k)
        if isinstance(v, (int, float)) and math.isfinite(v):
            metrics[k] = float(v)
    if jumps:
        metrics["all_under_ballistic_limit"] = float(summary["all_under_ballistic_limit"])
    for j in jumps:
        metrics[f"jump_height_m.{j.name}"] = j.dy
        metrics[f"jump_time_s.{j.name}"] = j.dt
        metrics[f"mean_velocity_m_s.{j.name}"] = j.mean_velocity
    params = {"tracks": ",".join(str(p) for p in args.tracks), "samples": args.samples,
              "sg_window_s": args.sg_window, "sg_order": args.sg_order,
              "overlay": str(args.overlay or ""), "stabilise": str(args.stabilise or ""),
              "out": str(out)}
    tags = {"species": ",".join(summary.get("species", [])),
            "synthetic": str(bool(summary.get("synthetic_tracks")))}
    run_id = log_run("birds", params, metrics, tags, artifacts_dir=out, run_name="birds")
    print(f"mlflow        experiment birds, run {run_id}")
