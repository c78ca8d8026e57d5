"""``climbopt scale``: the climber scaled to the body masses of other species (a scaling law,
:mod:`climbopt.studies.scaling`), each size solved for its optimal stride time, hence velocity,
and CoT, beside the birds' measured jump velocities and the ballistic limit.

A scaling file (``runs/scaling/species.toml``)::

    version = 1
    spec = "../nominal.toml"           # the reference climber and task (relative to this file)
    law = "muscle_stress"              # climbopt.studies.scaling.LAWS
    experiment = "scaling"
    set = ['limits.wall="contact_points"']   # overrides on the reference, before scaling
    stride_time_range = [0.5, 2.0]     # the free stride time's bounds: factors of the scaled dt
    [species]                          # name = total body mass, kg
    "Brown creeper" = 0.0075

Every size is one point of one sweep (:func:`climbopt.studies.sweep.run_sweep`: parallel,
resumable, one MLflow parent), solved cold: a neighbour's optimum at another size is no start.
"""

from __future__ import annotations

import csv
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from climbopt.errors import SpecError
from climbopt.studies import scaling
from climbopt.studies.claims import check_header, read_file

KEYS = ("version", "spec", "law", "experiment", "set", "stride_time_range", "species",
        "measured")
COLUMNS = ("species", "mass_kg", "scale", "status", "certified", "cot", "stride_time",
           "stride_time_at_bound", "stride_time_min", "stride_time_max", "velocity",
           "jump_height", "ballistic_velocity", "ballistic_ratio", "torque_max", "power_max",
           "folder")


@dataclass(frozen=True)
class ScalingStudy:
    path: str
    spec: str
    law: scaling.ScalingLaw
    experiment: str
    set: tuple[str, ...]
    stride_time_range: tuple[float, float]
    species: dict[str, float]
    #: jumps measured on birds, plotted beside the model: name -> mass (kg), jump height (m),
    #: jump time (s) and where the numbers come from
    measured: tuple[dict[str, Any], ...] = ()


def load(path, law: str | None = None) -> ScalingStudy:
    """Read and check a scaling file; ``law`` overrides its law. Every error names the key."""
    p = Path(path)
    if not p.is_file():
        raise SpecError("study", f"no scaling file at {str(p)!r}")
    d = read_file(p, "study")
    check_header(d, tuple(KEYS), "scaling files")
    spec = p.parent / str(d.get("spec", ""))
    if "spec" not in d or not spec.is_file():
        raise SpecError("spec", f"must name the reference spec file; {str(spec)!r} is none")
    sets = d.get("set", [])
    if not isinstance(sets, list) or not all(isinstance(s, str) for s in sets):
        raise SpecError("set", "must be a list of SECTION.KEY=VALUE strings")
    rng = d.get("stride_time_range", [0.5, 2.0])
    if (not isinstance(rng, list) or len(rng) != 2 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in rng)
            or not 0 < rng[0] <= 1 <= rng[1] or not math.isfinite(rng[1])):
        raise SpecError("stride_time_range", f"must be [lo, hi] with 0 < lo <= 1 <= hi "
                        f"(factors of the scaled stride time); got {rng!r}")
    species = d.get("species")
    if not isinstance(species, dict) or not species:
        raise SpecError("species", "must be a table of name = total body mass (kg)")
    for k, m in species.items():
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not (
                math.isfinite(m) and m > 0):
            raise SpecError(f"species.{k}", f"must be a body mass in kg, > 0; got {m!r}")
    return ScalingStudy(str(p), str(spec), scaling.law(law or d.get("law", "dynamic")),
                        str(d.get("experiment", "scaling")), tuple(sets),
                        (float(rng[0]), float(rng[1])),
                        {str(k): float(v) for k, v in species.items()},
                        _measured(d.get("measured", {})))


def _measured(table: Any) -> tuple[dict[str, Any], ...]:
    """[measured]: name = { mass, jump_height, jump_time, source } or, where the source
    gives the velocity only, { mass, velocity, source } (kg, m, s, m/s)."""
    if not isinstance(table, dict):
        raise SpecError("measured", "must be a table of name = { mass, jump_height, "
                        "jump_time, source } or { mass, velocity, source }")
    out = []
    for name, m in table.items():
        where = f"measured.{name}"
        keys = set(m) - {"source"} if isinstance(m, dict) else None
        if keys not in ({"mass", "jump_height", "jump_time"}, {"mass", "velocity"}):
            raise SpecError(where, "must be { mass = kg, jump_height = m, jump_time = s, "
                            "source = \"...\" } or { mass = kg, velocity = m/s, source = "
                            f"\"...\" }}; got {m!r}")
        for k in sorted(keys):
            v = m[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and v > 0):
                raise SpecError(f"{where}.{k}", f"must be a number > 0; got {v!r}")
        v = m["velocity"] if "velocity" in m else m["jump_height"] / m["jump_time"]
        out.append({"species": str(name), "mass_kg": float(m["mass"]), "velocity": float(v),
                    "synthetic": False, "source": str(m.get("source", ""))})
    return tuple(out)


def plan(study: ScalingStudy, overrides=()):
    """One validated point a species (a SpecError names the species and the field)."""
    from climbopt.problem.resolve import load_spec, resolve
    from climbopt.studies.sweep_plan import SweepPlan, SweepPoint

    common = [*study.set, *overrides, f"experiment.name={study.experiment}"]
    base = load_spec(study.spec, common)
    model = resolve(base).model
    lo, hi = study.stride_time_range
    points = []
    for i, (name, mass) in enumerate(sorted(study.species.items(), key=lambda kv: kv[1])):
        s = scaling.factor(mass, model.total_mass)
        dt = base.task.stride_time * s ** study.law.time
        items = [*scaling.overrides(base, model, study.law, s), f"task.stride_time={dt!r}",
                 f"task.stride_time_min={lo * dt!r}", f"task.stride_time_max={hi * dt!r}"]
        try:
            spec = load_spec(study.spec, [*common, *items])
        except SpecError as exc:
            raise SpecError(f"species.{name}: {exc.field}", exc.message) from None
        points.append(SweepPoint(i, {"species": name, "mass_kg": mass, "scale": s}, spec, i))
    return SweepPlan({"species": [p.values["species"] for p in points]}, "scaling", False,
                     "cot", points), model.total_mass


def rows_of(sweep_rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """scaling.csv's rows, from each point's summary.json (its figures empty without an
    optimum)."""
    import json

    out = []
    for r in sweep_rows:
        f = Path(r["folder"]) / "summary.json"
        s = json.loads(f.read_text()) if f.is_file() else {}
        ok = s.get("status") == "optimal"
        spec = s.get("spec") or {}
        dy = (spec.get("task") or {}).get("jump_height")  # m
        row = {k: r.get(k) for k in ("species", "mass_kg", "scale", "status", "folder")}
        task = spec.get("task") or {}
        row.update(certified=s.get("certified"), jump_height=dy,
                   stride_time_min=task.get("stride_time_min"),
                   stride_time_max=task.get("stride_time_max"),
                   torque_max=(spec.get("limits") or {}).get("torque_max"),
                   power_max=(spec.get("limits") or {}).get("power_max"),
                   ballistic_velocity=None if dy is None else scaling.ballistic_velocity(dy))
        for k in ("cot", "stride_time", "velocity"):
            row[k] = s.get(k) if ok else None
        row["stride_time_at_bound"] = scaling.at_bound(s) if ok else ""
        row["ballistic_ratio"] = (None if not ok or dy is None else
                                  dy / (0.5 * 9.81 * s["stride_time"] ** 2))
        out.append(row)
    return out


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    from climbopt.runs.files import atomic

    with atomic(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows([{k: "" if r.get(k) is None else r[k] for k in COLUMNS} for r in rows])


def birds(path: Path | None) -> list[dict[str, Any]]:
    """The bird pipeline's ``jumps.csv`` rows (mass, mean velocity, species, synthetic)."""
    if path is None:
        return []
    if not Path(path).is_file():
        raise SpecError("--birds", f"no file at {str(path)!r}: give the jumps.csv that "
                        "`climbopt birds ... --out DIR` writes")
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    need = {"species", "mass_kg", "mean_velocity_m_s"}
    if rows and not need <= set(rows[0]):
        raise SpecError("--birds", f"{str(path)!r} lacks the columns {sorted(need)}")
    return [{"species": r["species"], "mass_kg": float(r["mass_kg"]),
             "velocity": float(r["mean_velocity_m_s"]),
             "synthetic": r.get("synthetic", "") in ("1", "True", "true")} for r in rows]


def run(study: ScalingStudy, out: Path, jobs: int | None = None, track: bool = True,
        resume: bool = False, overrides=(), birds_csv: Path | None = None) -> tuple[int, Path]:
    """Solve every size, write scaling.csv and scaling.png; returns (exit code, csv path)."""
    from climbopt.plots import scaling_figure
    from climbopt.studies.sweep import check_sweep_out, exit_code, run_sweep

    pl, m_ref = plan(study, overrides)
    measured = [*study.measured, *birds(birds_csv)]  # bad input before anything runs
    out = check_sweep_out(out, resume)
    print(f"scale: {len(pl.points)} sizes, law {study.law.name!r}, reference mass "
          f"{m_ref * 1e3:.4g} g", file=sys.stderr, flush=True)
    sweep_rows, _ = run_sweep(pl, out, jobs=jobs, track=track, resume=resume, plot=False)
    rows = rows_of(sweep_rows)
    write_csv(out / "scaling.csv", rows)
    scaling_figure(rows, measured, study.law, out / "scaling.png")
    return exit_code(sweep_rows), out / "scaling.csv"


def add_parser(sub) -> None:
    p = sub.add_parser("scale", help="scale the climber to other species' body masses and "
                       "solve each for its optimal velocity and CoT")
    p.add_argument("study", nargs="?", type=Path, default=Path("runs/scaling/species.toml"),
                   help="scaling file (default runs/scaling/species.toml)")
    p.add_argument("--out", type=Path, required=True, help="study folder")
    p.add_argument("--law", default=None, choices=sorted(scaling.LAWS),
                   help="scaling law (default: the file's)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE", help="override the reference spec")
    p.add_argument("--birds", type=Path, default=None, metavar="JUMPS.csv",
                   help="measured jumps to plot beside the model (climbopt birds' jumps.csv)")
    p.add_argument("--jobs", type=int, default=None, help="parallel workers (default: all)")
    p.add_argument("--resume", action="store_true", help="finish the study in --out")
    p.add_argument("--no-track", action="store_true", help="do not log to MLflow")


def main_scale(args) -> int:
    if args.jobs is not None and args.jobs < 1:
        raise SpecError("--jobs", f"must be >= 1; got {args.jobs}")
    study = load(args.study, args.law)
    code, path = run(study, args.out, args.jobs, track=not args.no_track, resume=args.resume,
                     overrides=args.overrides, birds_csv=args.birds)
    print(f"saved         {path} and {path.with_name('scaling.png')}")
    return code
