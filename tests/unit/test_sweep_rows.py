"""sweep.csv and its readers when a point is not optimal: its solution figures (CoT, objective,
work shares, peak torque, ...) are empty, never the last iterate's number (a failed solve's
last iterate has zero torques: CoT 0); the sweep plot, the report's sweep table and ``--resume``
read the empty value. The points' results are given (``point_fn``) and run in this process, so
no NLP is solved here; the real sweep: tests/cli/test_sweep.py."""

from __future__ import annotations

import csv
import json
from concurrent.futures import Future
from pathlib import Path

from climbopt.studies.report import sweep_table
from climbopt.studies.sweep import run_sweep
from climbopt.studies.sweep_plan import plan

BASE = {"experiment": {"name": "rows"}, "task": {"stride_time": 0.14},
        "phases": {"segments": 4}, "sweep": {"task.jump_height": [0.03, 0.04, 0.12]}}
#: a summary as the run path writes it, per status (figures of the solver's last iterate)
SUMMARY = {"cot": 0.0, "objective": 0.0, "iterations": 12, "solve_seconds": 0.5,
           "build_seconds": 0.2, "max_violation": 0.3, "resim_error_m": 0.02,
           "flight_fraction": 0.33, "liftoff_dx": 0.0, "peak_torque": 0.0,
           "peak_power_resim": 0.0, "work_fraction": {"alpha_A": 0.0, "alpha_C": 0.0},
           "complete": True}
STATUS = {0.03: "optimal", 0.04: "failed", 0.12: "infeasible"}


class Inline:
    """An executor that runs each point at once, in this process."""

    def submit(self, fn, *args):
        f: Future = Future()
        f.set_result(fn(*args))
        return f

    def shutdown(self, cancel: bool = False) -> None:
        pass


def point(spec, folder: str, warm_folder):
    status = STATUS[spec.task.jump_height]
    s = {**SUMMARY, "status": status, "success": status == "optimal"}
    s["certified"] = status == "optimal"
    if status == "optimal":
        s.update(cot=1.5, objective=1.5, peak_torque=0.07,
                 work_fraction={"alpha_A": 0.9, "alpha_C": 0.1})
    Path(folder).mkdir(parents=True, exist_ok=True)
    (Path(folder) / "summary.json").write_text(json.dumps(s))
    return s


def not_again(spec, folder, warm_folder):
    raise AssertionError("a finished point was solved again")


def _csv(folder: Path) -> list[dict[str, str]]:
    with open(folder / "sweep.csv") as fh:
        return list(csv.DictReader(fh))


def test_non_optimal_points_have_no_figures(tmp_path):
    rows, out = run_sweep(plan(BASE, workers=1), tmp_path / "s", track=False,
                          executor=Inline(), point_fn=point)
    ok, failed, infeasible = _csv(out)
    assert ok["cot"] == "1.5" and ok["work_fraction.alpha_A"] == "0.9"
    assert (ok["certified"], failed["certified"]) == ("True", "False")  # whether it holds
    for r in (failed, infeasible):
        for k in ("cot", "objective", "peak_torque", "flight_fraction", "liftoff_dx",
                  "resim_error_m", "peak_power_resim", "work_fraction.alpha_A"):
            assert r[k] == "", (r["status"], k, r[k])
        assert r["iterations"] == "12" and r["max_violation"] == "0.3"  # of the solve, kept
    assert [r["cot"] for r in rows] == [1.5, None, None]
    assert (out / "sweep.png").stat().st_size > 0  # the plot reads the empty value
    # --resume: the finished points (optimal, infeasible) from their folders, the same row
    rows2, _ = run_sweep(plan(BASE, workers=1), out, track=False, executor=Inline(),
                         resume=True, point_fn=lambda s, f, w: (
                             point(s, f, w) if STATUS[s.task.jump_height] == "failed"
                             else not_again(s, f, w)))
    assert [r["resumed"] for r in rows2] == [True, False, True]
    assert [r["cot"] for r in rows2] == [1.5, None, None]
    assert _csv(out)[2]["cot"] == ""


def test_report_sweep_table_reads_empty_values():
    rows = [{"task.jump_height": 0.03, "status": "optimal", "cot": 1.5, "iterations": 12,
             "solve_seconds": 0.5, "resim_error_m": 1e-5},
            {"task.jump_height": 0.12, "status": "infeasible", "cot": None, "iterations": 40,
             "solve_seconds": 0.9, "resim_error_m": None},
            {"task.jump_height": 0.2, "status": "killed", "cot": None, "iterations": None,
             "solve_seconds": None, "resim_error_m": None}]
    lines = sweep_table("task.jump_height", rows)
    assert lines[-3] == "| 0.03 | optimal | 1.5 | 12 | 0.5 | 1e-05 |"
    assert lines[-2] == "| 0.12 | infeasible |  | 40 | 0.9 |  |"
    assert lines[-1] == "| 0.2 | killed |  |  |  |  |"


def test_a_point_out_of_time_is_re_run_only_under_a_larger_budget():
    """Resume reuses a finished point by its spec hash, which leaves out the solver's time
    budget; a point that ran out of its budget (``max_iterations``) is solved again when the
    budget has grown, and only then."""
    from climbopt.problem.resolve import validate
    from climbopt.studies.sweep import needs_more_time

    def spec(**opts):
        return validate({"backend": {"options": {"max_iter": 2000, **opts}}})

    def saved(status, **opts):
        return {"status": status, "spec": spec(**opts).to_dict()}

    out = saved("max_iterations", max_wall_time=600.0)
    assert needs_more_time(out, spec(max_wall_time=1200.0))
    assert needs_more_time(out, spec())  # no budget at all is the largest
    assert not needs_more_time(out, spec(max_wall_time=600.0))
    assert not needs_more_time(out, spec(max_wall_time=300.0))
    for status in ("optimal", "infeasible"):  # a result within the budget stands
        assert not needs_more_time(saved(status, max_wall_time=600.0), spec())
    assert not needs_more_time(saved("max_iterations"), spec(max_wall_time=600.0))
