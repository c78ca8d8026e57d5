"""The parametrised fixtures of the conformance suite: one parameter per registered plugin.

The parameters are the registry's names when this module is first imported, so set
``CLIMBOPT_PLUGINS`` (the entry points to load) before that, e.g. at the top of conftest.py.
Each test id carries the plugin's name (``-k NAME`` selects one plugin).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import climbopt

#: The small problem the transcription and backend contracts solve (fast, comfortably feasible).
SMALL_TASK = {"jump_height": 0.04, "stride_time": 0.14}
SMALL_SEGMENTS = 4
#: The small task every morphology solves (climbopt.testing.solve): 3 segments per phase, at
#: SMALL_TASK's jump height or, when that is not optimal, the lower ones here (m).
MORPHOLOGY_SEGMENTS = 3
MORPHOLOGY_JUMP_HEIGHTS = (0.04, 0.02)
#: The reference plugins solve it in about 40 iterations; a failing plugin fails fast.
SMALL_MAX_ITER = 300
#: --set overrides for the paper's nominal reading solved once (``accuracy.mesh = "paper"`` at
#: ten torque pieces from the ``default`` guess): the tests of everything but certification and
#: the best-of-guesses default use it, one fast solve each
PAPER_SETS = ("accuracy.mesh=paper", "initial_guess.strategy=default")
PAPER_NOMINAL_SETS = (*PAPER_SETS, "phases.segments=10")
#: the same as spec tables, and as TOML to append to a spec file
PAPER_TABLES = {"accuracy": {"mesh": "paper"}, "initial_guess": {"strategy": "default"}}
PAPER_TOML = '[accuracy]\nmesh = "paper"\n[initial_guess]\nstrategy = "default"\n'


def cli_sets(sets) -> list[str]:
    """``--set`` arguments for the command line from ``section.key=value`` strings."""
    return [a for s in sets for a in ("--set", s)]
#: The reference plugins a contract combines the plugin under test with (when registered).
REFERENCE = {"morphology": "tail", "phases": "stance-flight-stance", "objective": "cot",
             "transcription": "collocation", "backend": "casadi"}


def names(kind: str) -> list[str]:
    """Registered plugin names of ``kind``."""
    return climbopt.plugins().get(kind, [])


def _params(kind: str):
    found = names(kind)
    if found:
        return found
    return [pytest.param(None, marks=pytest.mark.skip(reason=f"no {kind} plugin registered"))]


def reference(kind: str, compatible=None) -> str:
    """The reference plugin of ``kind`` (or the first registered one accepted by
    ``compatible``); skips the test when none is registered."""
    cands = names(kind)
    ok = [n for n in cands if compatible is None or compatible(n)]
    if REFERENCE[kind] in ok:
        return REFERENCE[kind]
    if not ok:
        pytest.skip(f"needs a registered {kind} plugin (CLIMBOPT_PLUGINS)")
    return ok[0]


@pytest.fixture(scope="module", params=_params("morphology"))
def morphology_name(request) -> str:
    return request.param


@pytest.fixture(scope="module")
def morphology_model(morphology_name):
    """The morphology at its default parameters (climbopt.mechanics.model.Model, SI)."""
    return climbopt.morphology(morphology_name)


@pytest.fixture(scope="module", params=_params("phases"))
def phase_sequence_name(request) -> str:
    return request.param


@pytest.fixture(scope="module", params=_params("objective"))
def objective_name(request) -> str:
    return request.param


@pytest.fixture(scope="module", params=_params("transcription"))
def transcription_name(request) -> str:
    return request.param


@pytest.fixture(scope="module", params=_params("backend"))
def backend_name(request) -> str:
    return request.param


def small_spec(segments: int = SMALL_SEGMENTS, jump_height: float | None = None,
               **names_by_kind: str):
    """The small problem's spec with the given plugins (the reference ones elsewhere), mesh
    (segments per phase) and jump height (m; None: SMALL_TASK's)."""
    from climbopt.problem.resolve import validate

    chosen = {k: names_by_kind.get(k) or reference(k) for k in REFERENCE}
    task = dict(SMALL_TASK)
    if jump_height is not None:
        task["jump_height"] = jump_height
    data = {
        "experiment": {"name": "conformance"},
        "morphology": {"name": chosen["morphology"]},
        "task": task,
        "phases": {"name": chosen["phases"], "segments": segments},
        "objective": {"name": chosen["objective"]},
        "transcription": {"name": chosen["transcription"]},
        "backend": {"name": chosen["backend"]},
        # a plugin's contract is checked at the paper's mesh from one named guess (one fast
        # solve); certification and the best-of-guesses default have tests of their own
        "accuracy": {"mesh": "paper"},
        "initial_guess": {"strategy": "default"},
    }
    return validate(data)


def solved(transcription: str, backend: str, phases: str | None = None,
           morphology: str | None = None, segments: int = SMALL_SEGMENTS,
           jump_height: float | None = None):
    """(problem, solution, re-simulation) of the small problem, solved once per combination
    (None: the reference plugin)."""
    return _solved(transcription, backend, phases or reference("phases"),
                   morphology or reference("morphology"), segments, jump_height)


@functools.cache
def _solved(transcription: str, backend: str, phases: str, morphology: str, segments: int,
            jump_height: float | None):
    from climbopt.runs.problem import Problem
    from climbopt.runs.verify import resimulate

    problem = Problem(small_spec(segments, jump_height, transcription=transcription,
                                 backend=backend, phases=phases, morphology=morphology))
    sol = problem.solve({"print_level": 0, "max_iter": SMALL_MAX_ITER})
    ver = {}
    if sol.status == "optimal":  # rtol 1e-7 is ample against the 1 mm tolerance, and 5x faster
        ver = resimulate(problem.model, sol, problem.ocp.phases, samples_per_segment=5,
                         rtol=1e-7, atol=1e-10)
    return problem, sol, ver


def rng_for(name: str, salt: int) -> np.random.Generator:
    """A deterministic generator per plugin name and test."""
    return np.random.default_rng([salt, sum(map(ord, name))])
