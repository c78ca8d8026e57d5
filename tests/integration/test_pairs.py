"""Every registered transcription x backend pair solves, holds its constraints and re-simulates.

Small fixture (4 segments per phase, dy = 0.04 m, dt = 0.14 s) for every pair; the nominal
problem per pair is marked slow. Constraint values are the NLP's own (Problem.checked, SI).
"""

from __future__ import annotations

import numpy as np
import pytest

from climbopt.errors import SpecError
from climbopt.plugin.interfaces import ON_ITERATION
from climbopt.plugin.registry import registry
from climbopt.problem.resolve import validate
from climbopt.problem.spec import apply_overrides, read_toml
from climbopt.runs.problem import Problem
from climbopt.runs.verify import resimulate
from climbopt.studies.compare import pair_data
from climbopt.testing.fixtures import PAPER_NOMINAL_SETS, PAPER_SETS

NOMINAL = "runs/paper/nominal.toml"
SMALL = ["phases.segments=4", "task.jump_height=0.04", "task.stride_time=0.14", *PAPER_SETS]
TOL = 1e-6
PAIRS = [(t, b) for t in registry().names("transcription") for b in registry().names("backend")]


def _spec(t, b, overrides=()):
    return validate(apply_overrides(pair_data(read_toml(NOMINAL), t, b), list(overrides)))


def _solve(t, b, overrides, progress=None):
    problem = Problem(_spec(t, b, overrides))
    opts = {"print_level": 0}
    if progress is not None:
        opts[ON_ITERATION] = progress.append
    sol = problem.solve(opts)
    return problem, sol


def _check_progress(infos, sol):
    """The progress calls (ON_ITERATION) of a backend that reports progress: one per IPOPT
    iteration (a restoration phase may repeat a number), from 0 to the returned count, ending
    at the returned optimum, feasible there, in order."""
    s = sol.summary
    its = [i["iteration"] for i in infos]
    assert its[0] == 0 and its[-1] == s["iterations"] and len(its) >= s["iterations"] + 1
    assert all(0 <= b - a <= 1 for a, b in zip(its, its[1:])), its
    assert abs(infos[-1]["objective"] - s["objective"]) <= 1e-9 * max(1.0, abs(s["objective"]))
    assert infos[-1]["infeasibility"] < TOL and infos[0]["infeasibility"] > 1e-3
    assert all(a["elapsed"] <= b["elapsed"] for a, b in zip(infos, infos[1:]))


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


@pytest.fixture(scope="module")
def small_progress():
    return {}


def _fpu_control() -> bytes:
    """The x87 control word and the MXCSR control bits (x86-64 glibc's fenv_t), or b"" on
    other machines."""
    import ctypes
    import ctypes.util
    import platform

    if platform.machine() not in ("x86_64", "AMD64"):
        return b""
    env = ctypes.create_string_buffer(256)
    ctypes.CDLL(ctypes.util.find_library("m")).fegetenv(env)
    mxcsr = int.from_bytes(env.raw[28:32], "little") & ~0x3F  # without the exception flags
    return env.raw[:2] + mxcsr.to_bytes(4, "little")


@pytest.mark.parametrize("t,b", PAIRS, ids=[f"{t}-{b}" for t, b in PAIRS])
def test_pair_small(t, b, small_solutions, small_progress):
    reports = registry().get("backend", b).reports_progress
    infos: list[dict] = []
    fpu = _fpu_control()
    problem, sol = _solve(t, b, SMALL, infos if reports else None)
    # a solve leaves the process's floating-point state alone (PyNumero's ASL sets the x87
    # FPU to 53 bits: later casadi solves in the process then took other iterates)
    assert _fpu_control() == fpu, (fpu.hex(), _fpu_control().hex())
    _check(problem, sol, 1e-3)
    small_solutions[(t, b)] = sol.summary["cot"]
    if reports:
        _check_progress(infos, sol)
        small_progress[(t, b)] = infos


def test_same_transcription_same_optimum_on_every_backend(small_solutions):
    """Cold solves from the same guess (reported; the warm check is in test_compare)."""
    for t in registry().names("transcription"):
        cots = [c for (tt, _), c in small_solutions.items() if tt == t]
        if len(cots) > 1:
            assert max(cots) - min(cots) < 1e-4 * max(cots), (t, cots)


def test_progress_means_the_same_on_every_backend(small_progress):
    """The same NLP from the same start: every backend's progress line starts with the same
    objective and the same unscaled constraint violation (not IPOPT's scaled figure)."""
    for t in registry().names("transcription"):
        firsts = [infos[0] for (tt, _), infos in small_progress.items() if tt == t]
        for a in firsts[1:]:
            for k in ("objective", "infeasibility"):
                assert abs(a[k] - firsts[0][k]) <= 1e-9 * max(1.0, abs(firsts[0][k])), (t, k)
    assert {b for _, b in small_progress} >= {"casadi", "pyomo"}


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
