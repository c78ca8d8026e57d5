"""Every registered transcription x backend pair solves, holds its constraints and re-simulates.

Small fixture (4 segments per phase, dy = 0.04 m, dt = 0.14 s) for every pair; the nominal
problem per pair is marked slow. Constraint values are the NLP's own (Problem.checked, SI).
"""

from __future__ import annotations

import numpy as np
import pytest

from climbopt.errors import SpecError
from climbopt.plugin.registry import registry
from climbopt.problem.resolve import validate
from climbopt.problem.spec import apply_overrides, read_toml
from climbopt.runs.problem import Problem
from climbopt.runs.verify import resimulate
from climbopt.studies.compare import pair_data
from climbopt.testing.fixtures import PAPER_NOMINAL_SETS, PAPER_SETS

NOMINAL = "runs/nominal.toml"
SMALL = ["phases.segments=4", "task.jump_height=0.04", "task.stride_time=0.14", *PAPER_SETS]
TOL = 1e-6
PAIRS = [(t, b) for t in registry().names("transcription") for b in registry().names("backend")]


def _spec(t, b, overrides=()):
    return validate(apply_overrides(pair_data(read_toml(NOMINAL), t, b), list(overrides)))


def _solve(t, b, overrides):
    problem = Problem(_spec(t, b, overrides))
    sol = problem.solve({"print_level": 0})
    return problem, sol


def _check(problem, sol, resim_m):
    s = sol.summary
    assert s["status"] == "optimal", (s["return_status"], s["message"])
    worst = max(float(np.max(ch.violation)) if ch.violation.size else 0.0
                for ch in problem.checked)
    assert worst < TOL, worst
    ver = resimulate(problem.model, sol, problem.ocp.phases)
    assert ver["resim_error_m"] < resim_m, ver["resim_error_m"]
    assert 0 < s["cot"] < 100


@pytest.fixture(scope="module")
def small_solutions():
    return {}


@pytest.mark.parametrize("t,b", PAIRS, ids=[f"{t}-{b}" for t, b in PAIRS])
def test_pair_small(t, b, small_solutions):
    problem, sol = _solve(t, b, SMALL)
    _check(problem, sol, 1e-3)
    small_solutions[(t, b)] = sol.summary["cot"]


def test_same_transcription_same_optimum_on_every_backend(small_solutions):
    """Cold solves from the same guess (reported; the warm check is in test_compare)."""
    for t in registry().names("transcription"):
        cots = [c for (tt, _), c in small_solutions.items() if tt == t]
        if len(cots) > 1:
            assert max(cots) - min(cots) < 1e-4 * max(cots), (t, cots)


@pytest.mark.slow
@pytest.mark.parametrize("t,b", PAIRS, ids=[f"{t}-{b}" for t, b in PAIRS])
def test_pair_nominal(t, b):
    problem, sol = _solve(t, b, PAPER_NOMINAL_SETS)
    _check(problem, sol, 1e-3)


def test_multiple_shooting_options_small():
    """The Gauss-Legendre option (order 2, 4 substeps) on casadi."""
    problem, sol = _solve("multiple_shooting", "casadi",
                          SMALL + ["transcription.order=2", "transcription.substeps=4"])
    _check(problem, sol, 1e-3)


def test_unsupported_pair_fails_validation():
    with pytest.raises(SpecError) as e:
        _spec("multiple_shooting", "pyomo", ["transcription.integrator=casadi"])
    assert "supported pairs: multiple_shooting x casadi" in str(e.value)
    assert e.value.field == "backend.name"


def test_unsupported_pair_exit_code_2(tmp_path):
    from climbopt.cli import main

    spec = tmp_path / "ms.toml"
    spec.write_text('[transcription]\nname = "multiple_shooting"\nintegrator = "casadi"\n'
                    '[backend]\nname = "pyomo"\n')
    assert main(["run", str(spec), "--out", str(tmp_path / "out"), "--no-track"]) == 2
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_explicit_rk_option_small():
    """Explicit RK4 with lifted stage accelerations (8 substeps, about 1.5 ms) solves and holds
    its constraints; at this step it is not accurate (docs/backends.md), so only a loose
    re-simulation bound is asserted."""
    problem, sol = _solve("multiple_shooting", "casadi",
                          SMALL + ['transcription.integrator="erk"', "transcription.order=4",
                                   "transcription.substeps=8"])
    _check(problem, sol, 1e-2)
