"""Certified answers ([accuracy] certify = true; climbopt.runs.certify): a segment that misses
its tolerances is refined and the answer re-solved until every segment holds them; checked
against an independent phase-wise re-simulation."""

from __future__ import annotations

import numpy as np
import pytest

from climbopt.problem.resolve import load_spec
from climbopt.runs.certify import certify, check
from climbopt.runs.problem import start_resolution
from climbopt.runs.runner import run
from climbopt.runs.solution import Solution
from climbopt.runs.verify import resimulate

NOMINAL = "runs/paper/nominal.toml"
# the defaults (certified, every shape out of the wall, bounds at piece starts) from one guess
SMALL = ["phases.segments=3", "task.jump_height=0.04", "task.stride_time=0.14",
         "backend.options.print_level=0", "initial_guess.strategy=default"]
# loose enough for one refinement of the small fixture, tight enough that its coarse answer
# misses them (joint rates 82 rad/s off at one interval per torque piece, 38 at two)
LOOSE = ["accuracy.certify=true", "accuracy.joint_rate=50", "accuracy.body=1e-4",
         "accuracy.power=0.2", "accuracy.force=1.0", "accuracy.wall=1e-3",
         "accuracy.max_levels=2"]


@pytest.fixture(scope="module")
def certified():
    spec = load_spec(NOMINAL, SMALL + LOOSE)
    return spec, *certify(spec)


def test_a_miss_is_refined_away(certified):
    spec, problem, sol = certified
    s = sol.summary
    assert s["status"] == "optimal" and s["certified"] is True
    levels = s["refinement"]
    assert len(levels) == 2 and levels[0]["missed"] > 0 and levels[1]["missed"] == 0
    assert levels[0]["joint_rate"] > spec.accuracy.joint_rate >= levels[1]["joint_rate"]
    assert levels[1]["refined_segments"] == levels[0]["missed"] > 0
    assert s["resolution"]["torque_pieces"] == [3, 3, 3]  # the problem did not change
    assert all(r["intervals"] == 2 for r in s["resolution"]["refined"].values())
    assert s["accuracy"]["missed"] == []


def test_the_certificate_agrees_with_an_independent_resimulation(certified):
    spec, problem, sol = certified
    acc = spec.accuracy
    # the checks again, from scratch, on the returned answer
    assert all(not c.misses(acc) for c in check(problem, sol, acc))
    # and a phase-wise re-simulation (from each phase's first node, not each segment's)
    ver = resimulate(problem.model, sol, problem.ocp.phases, samples_per_segment=40)
    assert ver["resim_error_m"] < 10 * acc.body
    assert ver["peak_power_resim"] <= (1 + acc.power) * spec.limits.power_max * 1.05
    assert np.isfinite(ver["resim_error_rate"])


@pytest.mark.slow
def test_the_small_fixture_is_certified_at_the_default_tolerances():
    """With the bounds at each piece's start and end (the defaults), refinement meets the
    default tolerances (body 0.1 mm, joint rates 1 rad/s, power 1 %, force 0.1 mN, wall 0.1
    mm), each level in no more than about level 0's iterations; an independent phase-wise
    re-simulation agrees."""
    spec = load_spec(NOMINAL, SMALL)
    problem, sol = certify(spec)
    s, acc = sol.summary, spec.accuracy
    assert s["status"] == "optimal" and s["certified"] is True, s["accuracy"]
    levels = s["refinement"]
    assert len(levels) >= 2 and levels[0]["missed"] > 0 and levels[-1]["missed"] == 0
    assert all(lv["iterations"] <= 2 * levels[0]["iterations"] for lv in levels)
    ver = resimulate(problem.model, sol, problem.ocp.phases, samples_per_segment=40,
                     ocp=problem.ocp)
    assert ver["power_load_resim"] <= (1 + acc.power) * spec.limits.power_max
    assert ver["force_excess_resim"] <= acc.force
    assert ver["resim_error_rate"] < 10 * acc.joint_rate


def test_levels_stop_at_the_limit_and_say_so():
    spec = load_spec(NOMINAL, SMALL + ["accuracy.certify=true", "accuracy.max_levels=0"])
    _, sol = certify(spec)
    s = sol.summary
    assert s["status"] == "optimal" and s["certified"] is False  # still a result
    assert len(s["refinement"]) == 1 and s["accuracy"]["missed"]
    assert {m["segment"].split("/")[0] for m in s["accuracy"]["missed"]} <= {"push", "flight",
                                                                           "landing"}


def test_piece_starts_hold_the_forces_where_the_torque_changes():
    """The tail's push goes negative right after a torque change, between the interior points
    where the bound is imposed; ``limits.piece_starts`` imposes it there too."""
    figures = {}
    for on in ("false", "true"):
        spec = load_spec(NOMINAL, SMALL + ["accuracy.certify=true", "accuracy.max_levels=0",
                                           f"limits.piece_starts={on}",
                                           "limits.piece_ends=false"])
        problem, sol = certify(spec)
        assert sol.summary["status"] == "optimal"
        figures[on] = sol.summary["accuracy"]["force"]
        starts = [ch for ch in problem.checked if ch.constraint.tag.endswith("start/force/tail_x")]
        assert bool(starts) == (on == "true")
        assert all(ch.violation.max() < 1e-6 for ch in starts)
    assert figures["true"] < figures["false"] / 10, figures


def test_piece_ends_hold_the_power_where_the_push_peaks():
    """Under a constant torque a joint speeds up, so the push's power |tau_i qd_i| peaks at
    each piece's end, past the last interior point; ``limits.piece_ends`` imposes the bound
    there too, and the re-simulated power then holds it along the motion."""
    figures = {}
    for on in ("false", "true"):
        spec = load_spec(NOMINAL, SMALL + ["accuracy.certify=true", "accuracy.max_levels=0",
                                           f"limits.piece_ends={on}"])
        problem, sol = certify(spec)
        assert sol.summary["status"] == "optimal"
        acc = sol.summary["accuracy"]
        figures[on] = acc["power"]
        if on == "false":  # every push piece over its bound is over at its very end
            over = [g for g in acc["segments"]
                    if g["segment"].startswith("push/") and g["power"] > spec.accuracy.power]
            assert over and all(g["power_where"] == 1.0 for g in over), over
        ends = [ch for ch in problem.checked if "/end/power" in ch.constraint.tag]
        assert bool(ends) == (on == "true")
        assert all(ch.violation.max() < 1e-6 for ch in ends)
    assert figures["false"] > spec.accuracy.power > figures["true"], figures


def test_a_certified_answer_keeps_its_guesses():
    """With ``initial_guess.strategy = "best"`` level 0 is the best of the named guesses; the
    certified answer (the last level's) still says which guesses were tried and which kept."""
    sets = [s for s in SMALL if not s.startswith("initial_guess")] + LOOSE
    _, sol = certify(load_spec(NOMINAL, sets))
    s = sol.summary
    assert len(s["refinement"]) == 2
    assert {r["guess"] for r in s["guesses"]} == {"default", "hold", "linear"}
    assert s["guess"] in {"default", "hold", "linear"} and s["multistart_seconds"] > 0


def test_an_infeasible_verdict_is_rechecked_finer():
    """An infeasible first level is solved once more with every segment at two intervals, a
    level of its own (IPOPT's verdict is local and a coarse mesh can make a task look
    infeasible); ``accuracy.recheck = false`` stops at the first verdict."""
    far = ["task.jump_height=0.12"]  # above the ballistic limit at dt = 0.14 s
    _, sol = certify(load_spec(NOMINAL, SMALL + far))
    levels = sol.summary["refinement"]
    assert [lv["status"] for lv in levels] == ["infeasible", "infeasible"]
    assert levels[1]["recheck"] is True and levels[1]["refined_segments"] == 9
    assert sol.summary["resolution"]["refined"] and sol.summary["certified"] is False
    _, once = certify(load_spec(NOMINAL, SMALL + far + ["accuracy.recheck=false"]))
    assert len(once.summary["refinement"]) == 1


def test_the_refinement_history_is_logged_as_steps(tmp_path, monkeypatch):
    """A certified run's levels are MLflow metric series, one step a level."""
    from climbopt.runs.runner import run
    from climbopt.tracking.store import client

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    spec = load_spec(NOMINAL, SMALL + LOOSE)
    sol, _ = run(spec, out=tmp_path / "run", figures=False)
    levels = sol.summary["refinement"]
    assert sol.summary["certified"] is True and len(levels) == 2
    hist = client(uri).get_metric_history(sol.summary["mlflow_run_id"], "refinement.cot")
    assert [m.step for m in sorted(hist, key=lambda m: m.step)] == [0, 1]
    assert [m.value for m in sorted(hist, key=lambda m: m.step)] == pytest.approx(
        [lv["cot"] for lv in levels])


def test_the_default_guess_is_the_best_of_the_named_ones():
    """``initial_guess.strategy = "best"`` (the default) solves from every named strategy and
    keeps the lowest CoT: no worse than any of them solved on its own."""
    from climbopt.nlp.guess import STRATEGIES
    from climbopt.problem.spec import Spec
    from climbopt.runs.problem import Problem

    sets = [s for s in SMALL if not s.startswith("initial_guess")] + ["accuracy.mesh=paper"]
    spec = load_spec(NOMINAL, sets)
    assert spec.initial_guess.strategy == Spec().initial_guess.strategy == "best"
    best = Problem(spec).solve().summary
    alone = {}
    for name in STRATEGIES:
        s = Problem(load_spec(NOMINAL, sets + [f"initial_guess.strategy={name}"])).solve().summary
        alone[name] = s["cot"] if s["status"] == "optimal" else np.inf
    assert best["status"] == "optimal"
    assert best["cot"] <= min(alone.values()) + 1e-9, (best["cot"], alone)
    rows = {r["guess"]: r for r in best["guesses"]}
    assert set(rows) == set(STRATEGIES) and sum(r["best"] for r in rows.values()) == 1
    assert rows[best["guess"]]["cot"] == pytest.approx(best["cot"])


def test_the_compare_cross_check_warm_starts_the_refined_nlp(certified):
    """``climbopt compare`` warm-starts each backend from the other's certified answer: on the
    NLP that answer was solved on (its refined segments too), not on the spec's coarse one,
    where the vector does not fit and the solve would start cold (another optimum)."""
    from climbopt.studies.compare import _warm

    spec, problem, sol = certified
    assert sol.summary["resolution"]["refined"]  # the answer is on a refined NLP
    s = _warm(spec, sol)
    assert s["status"] == "optimal"
    assert s["n_variables"] == sol.summary["n_variables"]
    assert s["cot"] == pytest.approx(sol.summary["cot"], rel=1e-6)


@pytest.mark.slow
def test_the_main_job_is_certified_out_of_the_wall():
    """The main job as it is (runs/nominal.toml: P_max at the link, every default): certified,
    no declared shape in the wall, the best of the named guesses kept, and an independent
    phase-wise re-simulation holds the bounds along the motion (about 1-2 min)."""
    main = "runs/nominal.toml"
    spec = load_spec(main, ["backend.options.print_level=0"])
    assert spec.limits.power_at == "link" and spec.limits.wall == "shapes"
    problem, sol = certify(spec)
    s, acc = sol.summary, spec.accuracy
    assert s["status"] == "optimal" and s["certified"] is True, s["accuracy"]
    solved = [g for g in s["guesses"] if g["status"] == "optimal"]
    kept = next(g for g in s["guesses"] if g["best"])
    assert kept["cot"] == min(g["cot"] for g in solved)  # at level 0, before refinement
    ver = resimulate(problem.model, sol, problem.ocp.phases, samples_per_segment=40,
                     ocp=problem.ocp)
    assert ver["power_load_resim"] <= (1 + acc.power) * spec.limits.power_max
    assert ver["force_excess_resim"] <= acc.force
    assert ver["resim_error_rate"] < 10 * acc.joint_rate
    assert ver["penetration_m"] <= acc.wall  # no declared shape in the wall along the motion


# accuracy.warm_resolution = "source": a certified run warm-started from another (a sweep's
# chain: initial_guess.from) begins at that run's state resolution, so the neighbour's optimum
# and multipliers carry over whole and the certification starts where the neighbour's ended
# (climbopt.runs.problem.start_resolution). The default begins at the transcription's.

def _run_small(sets, folder):
    sol, _ = run(load_spec(NOMINAL, SMALL + LOOSE + sets), out=folder, track=False,
                 figures=False, sensitivity=False)
    return sol


@pytest.fixture(scope="module")
def source_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("warm") / "source"
    sol = _run_small([], folder)
    assert sol.summary["certified"] is True and sol.summary["resolution"]["refined"]
    return folder, Solution.load(folder)


def test_the_next_point_starts_at_its_neighbours_resolution(source_run, tmp_path):
    folder, src = source_run
    sol = _run_small(["task.jump_height=0.041", f"initial_guess.from={folder}",
                "accuracy.warm_resolution=source"], tmp_path / "next")
    s = sol.summary
    refined = src.summary["resolution"]["refined"]
    assert s["refinement"][0]["refined_segments"] == len(refined)
    assert set(refined) <= set(s["resolution"]["refined"])
    assert s["status"] == "optimal" and s["certified"] is True


def test_by_default_the_next_point_starts_at_the_default_resolution(source_run, tmp_path):
    folder, _ = source_run
    sol = _run_small(["task.jump_height=0.041", f"initial_guess.from={folder}"], tmp_path / "next")
    assert sol.summary["refinement"][0]["refined_segments"] == 0


def test_only_a_certified_run_of_the_same_mesh_starts_there(source_run):
    _, src = source_run
    spec = load_spec(NOMINAL, SMALL + LOOSE + ["accuracy.warm_resolution=source"])
    assert start_resolution(spec, src) == src.summary["resolution"]["refined"]
    assert start_resolution(load_spec(NOMINAL, SMALL + LOOSE), src) is None  # the default
    assert start_resolution(spec, None) is None
    paper = load_spec(NOMINAL, SMALL + ["accuracy.mesh=paper", "accuracy.warm_resolution=source"])
    assert not paper.accuracy.certify and start_resolution(paper, src) is None
    source_ = ["accuracy.warm_resolution=source"]
    other = load_spec(NOMINAL, SMALL + LOOSE + source_ + ["phases.segments=4"])
    assert start_resolution(other, src) is None  # other torque pieces: another mesh
    degree = load_spec(NOMINAL, SMALL + LOOSE + source_ + ["transcription.degree=2"])
    assert start_resolution(degree, src) is None  # another transcription


def test_the_default_keeps_every_earlier_specs_hash():
    spec = load_spec(NOMINAL, SMALL)
    assert "warm_resolution" not in spec.to_dict()["accuracy"]
    other = load_spec(NOMINAL, SMALL + ["accuracy.warm_resolution=source"])
    assert other.to_dict()["accuracy"]["warm_resolution"] == "source"
    assert other.hash() != spec.hash()


def test_an_unknown_start_is_refused_by_name():
    from climbopt.errors import SpecError

    with pytest.raises(SpecError, match="warm_resolution"):
        load_spec(NOMINAL, SMALL + ["accuracy.warm_resolution=neighbour"])
