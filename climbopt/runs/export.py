"""``climbopt export RUN``: a run's trajectory as a table for another tool (CSV, JSON, Parquet).

One row per node (``solution.npz``): time, phase, the coordinates q and rates qd, the torque
applied from that node on (the segment's constant tau; the last node repeats the last
segment's), the contact forces lam (empty where a contact is not held) and the morphology's
named points (x, y of each). Every column has its SI unit: in the CSV header as ``name (unit)``,
in JSON beside each column, in Parquet as field metadata. ``--dense N`` exports instead the
re-simulated motion (:func:`climbopt.runs.verify.resimulate`, CVODES) sampled N times per
segment, each phase integrated from the NLP's state at its first node with the optimal torques;
its rows have no contact forces (``lam`` is left empty) and a column ``source`` says
``resimulated``.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from climbopt.errors import SpecError
from climbopt.runs.solution import Solution

FORMATS = ("csv", "json", "parquet")
RATE = {"m": "m/s", "rad": "rad/s"}


def load_run(folder) -> tuple[Solution, Any, Any]:
    """(solution, model, phases) of a run folder; SpecError when it is not one."""
    folder = Path(folder)
    if not (folder / "solution.npz").is_file():
        raise SpecError("RUN", f"{str(folder)!r} holds no solution.npz (a run folder, as "
                        f"`climbopt run` printed it after 'saved')")
    try:
        sol = Solution.load(folder)
    except ValueError as exc:
        raise SpecError("RUN", str(exc)) from None
    if "q" not in sol.arrays or len(sol.arrays["q"]) == 0:
        raise SpecError("RUN", f"{str(folder)!r} has no trajectory (the run failed before a "
                        f"solve: {sol.summary.get('message', 'no message')})")
    from climbopt.problem.ocp import build_ocp
    from climbopt.problem.resolve import resolve
    from climbopt.problem.spec import parse

    spec = parse(sol.summary.get("spec", {}))
    r = resolve(spec)
    phases = build_ocp(spec, r.model, r.phase_defs).phases
    from climbopt.runs.extract import solution_model

    return sol, solution_model(r.model, sol.summary), phases


def table(sol: Solution, model, phases, dense: int | None = None
          ) -> tuple[list[str], list[str], dict[str, np.ndarray]]:
    """(column names, units, columns) of the trajectory; ``dense``: re-simulated samples."""
    a = sol.arrays
    coords = [str(c) for c in a["coordinates"]]
    units = model.coordinate_units()
    act = [str(c) for c in a["actuated"]]
    names = [str(p) for p in a["phase_names"]]
    t_seg, tau = a["t_seg"], a["tau"]
    if dense is None:
        t, q, qd, ph = a["t"], a["q"], a["qd"], a["phase"]
        lam = a["lam"]
        source = "nlp"
    else:
        from climbopt.runs.verify import resimulate

        if dense < 2:
            raise SpecError("--dense", f"needs at least 2 samples per segment; got {dense}")
        t, x = resimulate(model, sol, phases, samples_per_segment=dense)["trajectory"]
        n = model.n
        q, qd = x[:, :n], x[:, n:]
        seg_ph = [int(a["seg_phase"][k]) for k in range(len(t_seg))
                  if _duration(a, k) > 0]
        ph = np.repeat(seg_ph, dense)[:len(t)]
        lam = np.full((len(t), len(a["lam_names"])), np.nan)
        source = "resimulated"
    k = np.clip(np.searchsorted(t_seg, t, side="right") - 1, 0, len(tau) - 1)
    if dense is not None:  # a sample belongs to the segment it was integrated in
        k = np.repeat([j for j in range(len(t_seg)) if _duration(a, j) > 0], dense)[:len(t)]
    cols: dict[str, np.ndarray] = {"t": np.asarray(t, float)}
    col_units = ["s"]
    cols["phase"] = np.array([names[int(i)] for i in ph])
    col_units.append("")
    cols["source"] = np.array([source] * len(t))
    col_units.append("")
    for i, c in enumerate(coords):
        cols[f"q.{c}"] = q[:, i]
        col_units.append(units[i])
    for i, c in enumerate(coords):
        cols[f"qd.{c}"] = qd[:, i]
        col_units.append(RATE.get(units[i], f"{units[i]}/s"))
    for i, c in enumerate(act):
        cols[f"tau.{c}"] = tau[k, i]
        col_units.append("N m")
    for i, c in enumerate(str(x) for x in a["lam_names"]):
        cols[f"lam.{c}"] = lam[:, i]
        col_units.append("N")
    pts = [model.points(qi) for qi in q]
    for p in model.sym.point_names:
        cols[f"{p}.x"] = np.array([d[p][0] for d in pts])
        cols[f"{p}.y"] = np.array([d[p][1] for d in pts])
        col_units += ["m", "m"]
    return list(cols), col_units, cols


def _duration(a, k: int) -> float:
    """The duration of segment k from the nodes of its phase (what the re-simulation skips
    when zero)."""
    ph = int(a["seg_phase"][k])
    nodes = np.where(a["phase"] == ph)[0]
    j = k - int(np.where(a["seg_phase"] == ph)[0][0])
    return float(a["t"][nodes[j + 1]] - a["t"][nodes[j]])


def _cell(v) -> Any:
    if isinstance(v, (np.floating, float)):
        return "" if not math.isfinite(float(v)) else repr(float(v))
    return str(v)


def write(path: Path, fmt: str, names, units, cols, meta: dict[str, Any]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = len(cols["t"])
    if fmt == "csv":
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow([f"{c} ({u})" if u else c for c, u in zip(names, units)])
            for i in range(n):
                w.writerow([_cell(cols[c][i]) for c in names])
    elif fmt == "json":
        def val(v):
            if isinstance(v, (np.floating, float)):
                return float(v) if math.isfinite(float(v)) else None
            return str(v)

        doc = {**meta, "columns": [{"name": c, "unit": u} for c, u in zip(names, units)],
               "data": {c: [val(v) for v in cols[c]] for c in names}}
        path.write_text(json.dumps(doc, indent=1))
    elif fmt == "parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise SpecError("--format", "parquet needs pyarrow: pip install 'climbopt[export]' "
                            "(or pip install pyarrow)") from None
        fields, arrays = [], []
        for c, u in zip(names, units):
            arr = pa.array(cols[c].tolist())
            fields.append(pa.field(c, arr.type, metadata={"unit": u}))
            arrays.append(arr)
        tbl = pa.Table.from_arrays(arrays, schema=pa.schema(
            fields, metadata={k: json.dumps(v) for k, v in meta.items()}))
        pq.write_table(tbl, path)
    else:
        raise SpecError("--format", f"must be one of {', '.join(FORMATS)}; got {fmt!r}")
    return path


def add_parser(sub) -> None:
    e = sub.add_parser("export", help="write a run's trajectory as CSV, JSON or Parquet, "
                       "with units")
    e.add_argument("run", type=Path, help="run folder (as `climbopt run` printed it)")
    e.add_argument("--format", choices=FORMATS, default=None,
                   help="file format (default: from --out's suffix, else csv)")
    e.add_argument("--dense", type=int, default=None, metavar="N",
                   help="export the re-simulated motion, N samples per segment")
    e.add_argument("--out", type=Path, default=None,
                   help="file to write (default RUN/trajectory[-dense].<format>)")


def main_export(args) -> int:
    fmt = args.format
    if fmt is None:
        suffix = args.out.suffix.lstrip(".") if args.out is not None else ""
        fmt = suffix if suffix in FORMATS else "csv"
    sol, model, phases = load_run(args.run)
    names, units, cols = table(sol, model, phases, args.dense)
    out = args.out or (args.run / f"trajectory{'-dense' if args.dense else ''}.{fmt}")
    meta = {"run": str(args.run), "status": sol.summary.get("status"),
            "cot": sol.summary.get("cot"), "morphology": model.name,
            "source": "resimulated" if args.dense else "nlp",
            "samples_per_segment": args.dense}
    write(out, fmt, names, units, cols, meta)
    print(f"saved         {out}  ({len(cols['t'])} rows, {len(names)} columns"
          f"{', re-simulated' if args.dense else ''})")
    if sol.summary.get("status") != "optimal":
        print(f"climbopt: note: the run is {sol.summary.get('status')}, not a solution",
              file=sys.stderr)
    return 0
