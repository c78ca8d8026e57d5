"""Re-simulation (climbopt.runs.verify, CVODES through CasADi) against an independent integration of
the model's own forward dynamics (eq. 10 via Model.forward_dynamics, scipy's DOP853), and its
failure path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from climbopt.problem.resolve import load_spec
from climbopt.runs import verify
from climbopt.runs.problem import Problem
from climbopt.testing.fixtures import PAPER_SETS

NOMINAL = str(Path(__file__).resolve().parents[2] / "runs" / "paper" / "nominal.toml")
SMALL = ["phases.segments=3", "task.jump_height=0.04", "task.stride_time=0.14", *PAPER_SETS]


@pytest.fixture(scope="module")
def solved():
    pr = Problem(load_spec(NOMINAL, SMALL))
    return pr, pr.solve({"print_level": 0})


@pytest.mark.parametrize("phase", [0, 1])  # push (foot pinned, tail sliding) and flight
def test_segment_matches_independent_integration(solved, phase):
    pr, sol = solved
    m, a = pr.model, sol.arrays
    cons = tuple(pr.ocp.phases[phase].contacts)
    node = int(np.where(a["phase"] == phase)[0][0])
    seg = int(np.where(a["seg_phase"] == phase)[0][0])
    t0, t1 = a["t"][node], a["t"][node + 1]
    x0 = np.concatenate([a["q"][node], a["qd"][node]])
    tau = a["tau"][seg]
    F = verify._integrator(m, cons, 20, 1e-10, 1e-12)
    ys = F(x0=x0, u=tau, p=np.concatenate([m._p, [t1 - t0]]))["xf"].full()

    def rhs(_t, x):
        qdd, _ = m.forward_dynamics(x[:m.n], x[m.n:], tau, cons)
        return np.concatenate([x[m.n:], qdd])

    ref = solve_ivp(rhs, (t0, t1), x0, method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=np.linspace(t0, t1, 20)[1:])
    assert ref.success
    np.testing.assert_allclose(ys, ref.y, rtol=1e-6, atol=1e-8)


def test_failed_integration_is_reported_not_raised(solved):
    pr, sol = solved
    bad = type(sol)({**sol.arrays, "q": np.full_like(sol.arrays["q"], np.nan)}, sol.summary)
    ver = verify.resimulate(pr.model, bad, pr.ocp.phases)
    assert not all(p["success"] for p in ver["resim_by_phase"])
    assert ver["resim_error_m"] == float("inf")
