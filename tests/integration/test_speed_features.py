"""Speed features: the symbolic model's disk cache, the in-process derivative cache, multi-start
(best kept, all logged). No timing assertions."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from climbopt.mechanics import cache
from climbopt.mechanics import derive as mechanics
from climbopt.plugin.registry import registry

NOMINAL = str(Path(__file__).resolve().parents[2] / "runs" / "paper" / "nominal.toml")
CODE = ("from climbopt.mechanics import derive as m; from climbopt.plugin.registry import registry;"
        "sm = m.symbolic_model(registry().get('morphology', 'tail')());"
        "print(m.DERIVATIONS, sm.from_disk_cache)")


def _fresh(monkeypatch, folder):
    monkeypatch.setenv("CLIMBOPT_CACHE_DIR", str(folder))
    monkeypatch.setattr(mechanics, "_CACHE", {})


def test_disk_cache_second_process_does_not_derive(tmp_path):
    env = {**os.environ, "CLIMBOPT_CACHE_DIR": str(tmp_path)}
    first = subprocess.run([sys.executable, "-c", CODE], env=env, capture_output=True,
                           text=True, check=True).stdout.split()
    second = subprocess.run([sys.executable, "-c", CODE], env=env, capture_output=True,
                            text=True, check=True).stdout.split()
    assert first == ["1", "False"]
    assert second == ["0", "True"]
    assert len(list(tmp_path.glob("model-tail-*.casadi"))) == 1


def test_loaded_model_gives_identical_numbers(tmp_path, monkeypatch):
    morph = registry().get("morphology", "tail")()
    _fresh(monkeypatch, tmp_path)
    n0 = mechanics.DERIVATIONS
    derived = mechanics.symbolic_model(morph)
    assert mechanics.DERIVATIONS == n0 + 1 and not derived.from_disk_cache
    monkeypatch.setattr(mechanics, "_CACHE", {})
    loaded = mechanics.symbolic_model(morph)
    assert mechanics.DERIVATIONS == n0 + 1 and loaded.from_disk_cache
    assert mechanics.declaration_hash(morph) == derived.declaration_key[:16]
    for attr in ("name", "param_names", "coordinates", "actuated", "act_index", "point_names",
                 "contact_names", "groups", "wall_points", "n"):
        assert getattr(loaded, attr) == getattr(derived, attr)
    rng = np.random.default_rng(0)
    q, qd = rng.normal(size=derived.n), rng.normal(size=derived.n)
    p = np.abs(rng.normal(size=len(derived.param_names))) + 0.1
    fa, fb = derived.functions, loaded.functions
    assert set(fa) == set(fb)
    for name, args in (("M", (q, p)), ("f_cg", (q, qd, p)), ("J", (q, p)),
                       ("Jdqd", (q, qd, p)), ("T", (q, qd, p)), ("V", (q, p)),
                       ("mass", (p,)), ("points", (q, p)), ("c", (q, p))):
        np.testing.assert_allclose(fb[name](*args).full(), fa[name](*args).full(),
                                   rtol=1e-14, atol=1e-14, err_msg=name)


def test_cache_off_and_corrupt_file(tmp_path, monkeypatch):
    morph = registry().get("morphology", "tail")()
    _fresh(monkeypatch, "off")
    assert cache.cache_dir() is None
    assert not mechanics.symbolic_model(morph).from_disk_cache
    _fresh(monkeypatch, tmp_path)
    sm = mechanics.symbolic_model(morph)
    f = cache.cache_file(sm)
    f.write_text("not a casadi function")
    monkeypatch.setattr(mechanics, "_CACHE", {})
    assert not mechanics.symbolic_model(morph).from_disk_cache  # derived again, rewritten
    monkeypatch.setattr(mechanics, "_CACHE", {})
    assert mechanics.symbolic_model(morph).from_disk_cache


def test_derivative_cache_same_result():
    from climbopt_plugins.backends import casadi_backend

    from climbopt.problem.resolve import load_spec
    from climbopt.runs.problem import Problem

    spec = load_spec(NOMINAL, ["phases.segments=3", "task.jump_height=0.04",
                               "task.stride_time=0.14", "backend.derivatives=expanded"])
    casadi_backend.clear_derivative_cache()
    a = Problem(spec).backend.solve({"print_level": 0})
    b = Problem(spec).backend.solve({"print_level": 0})
    assert not a.stats["derivatives_cached"] and b.stats["derivatives_cached"]
    assert a.iterations == b.iterations
    np.testing.assert_array_equal(a.x, b.x)
    for k in ("t_wall_nlp_hess_l", "t_proc_nlp_jac_g", "nlpsol_seconds"):
        assert k in a.stats


def test_multistart_picks_best_and_logs_all(tmp_path, monkeypatch):
    from climbopt.problem.resolve import load_spec
    from climbopt.studies import multistart as ms

    spec = load_spec(NOMINAL, ["phases.segments=3", "task.jump_height=0.04",
                                           "task.stride_time=0.14"])
    fake = {"default": 2.0, "hold": 1.5, "linear": 1.5}

    def solve_guess(spec_, strategy, folder):
        s = {"status": "optimal", "cot": fake[strategy], "iterations": 10}
        return s if strategy != "linear" else {**s, "status": "infeasible", "cot": 0.1}

    monkeypatch.setattr(ms, "solve_guess", solve_guess)

    class Serial:
        workers = 1

        def submit(self, fn, *args):
            from concurrent.futures import Future

            f = Future()
            f.set_result(fn(*args))
            return f

        def shutdown(self, cancel=False):
            pass

    rows, best = ms.multistart(spec, ["default", "hold", "linear"], tmp_path, executor=Serial())
    assert best == 1 and rows[1]["guess"] == "hold"  # lowest optimal CoT (not the infeasible)
    with open(tmp_path / "multistart.csv") as fh:
        logged = list(csv.DictReader(fh))
    assert [r["guess"] for r in logged] == ["default", "hold", "linear"]
    assert [r["best"] for r in logged] == ["False", "True", "False"]
    assert [r["cot"] for r in logged] == ["2.0", "1.5", ""]  # the infeasible guess: no CoT
    assert logged[2]["iterations"] == "10"
    assert (tmp_path / "multistart.json").exists()


def test_multistart_real_solves(tmp_path):
    from climbopt.problem.resolve import load_spec
    from climbopt.studies.multistart import multistart
    from climbopt.testing.fixtures import PAPER_SETS

    spec = load_spec(NOMINAL, ["phases.segments=3", "task.jump_height=0.04",
                               "task.stride_time=0.14", *PAPER_SETS])
    rows, best = multistart(spec, ["default", "hold"], tmp_path, jobs=2)
    assert len(rows) == 2 and best is not None
    assert all((tmp_path / f"guess-{g}" / "summary.json").exists() for g in ("default", "hold"))
    optimal = [r["cot"] for r in rows if r["status"] == "optimal"]
    assert rows[best]["cot"] == min(optimal)


def test_multistart_guesses_solve_the_first_level_and_the_run_starts_warm_there(tmp_path):
    """Each guess is solved on the NLP the certified run starts on (not certified itself), so
    the run's first level starts from the best guess's optimum with its multipliers: a few
    iterations, not a second cold solve (it took 209 of the best guess's 223 on the nominal
    climb when every guess was certified and the run restarted from an interpolation)."""
    from climbopt.problem.resolve import load_spec
    from climbopt.studies.multistart import run_multistart

    spec = load_spec(NOMINAL, ["phases.segments=3", "task.jump_height=0.04",
                               "task.stride_time=0.14"])
    sol, folder = run_multistart(spec, "default,hold", out=tmp_path / "run", track=False,
                                 figures=False, sensitivity=False)
    guesses = {r["guess"]: r for r in sol.summary["multistart"]}
    for g in guesses:
        s = json.loads((folder / "multistart" / f"guess-{g}" / "summary.json").read_text())
        assert s["spec"]["accuracy"]["certify"] is False and not s.get("refinement")
    best = next(r for r in guesses.values() if r["best"])
    first = sol.summary["refinement"][0]
    assert first["status"] == "optimal"
    assert first["cot"] == pytest.approx(best["cot"], rel=1e-6)
    assert first["iterations"] <= max(10, best["iterations"] // 4)


def test_linear_guess_is_deterministic():
    from climbopt.nlp.guess import STRATEGIES
    from climbopt.problem.resolve import load_spec
    from climbopt.runs.problem import Problem

    assert "linear" in STRATEGIES
    spec = load_spec(NOMINAL, ["phases.segments=3",
                                           "initial_guess.strategy=linear"])
    x0a = Problem(spec).backend.nlp().x0
    x0b = Problem(spec).backend.nlp().x0
    np.testing.assert_array_equal(x0a, x0b)


