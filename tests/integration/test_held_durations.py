"""``phases.durations``: phases held at a given duration, the others free in what is left."""

from __future__ import annotations

import numpy as np
import pytest

from climbopt.errors import SpecError
from climbopt.problem.resolve import load_spec
from climbopt.runs.problem import Problem

SPEC = "runs/paper/nominal.toml"
SMALL = ["phases.segments=3", "task.jump_height=0.04", "task.stride_time=0.14",
         "accuracy.mesh=paper", "initial_guess.strategy=default"]


def _steps(pb: Problem) -> dict[str, tuple[float, float, float]]:
    """Each phase's step h (SI s): (lower bound, upper bound, initial value)."""
    flat, f = pb.backend.nlp(), pb.ocp.f("s")
    return {v.name.split("/")[0]: (flat.lbx[v.offset] * f, flat.ubx[v.offset] * f,
                                   flat.x0[v.offset] * f)
            for v in pb.structure.variables if v.role == "h"}


@pytest.mark.parametrize("value, field, words", [
    ("{pus=0.007}", "phases.durations.pus", "has no phase 'pus'; its phases: push, flight"),
    ("{push=0.0}", "phases.durations.push", "must be a duration > 0 s"),
    ("{push=-0.01}", "phases.durations.push", "must be a duration > 0 s"),
    ("{push=0.07,flight=0.07}", "phases.durations", "leaving no time for the others"),
    ("{push=0.01,flight=0.06,landing=0.06}", "phases.durations", "must add up to the stride"),
    ('"fast"', "phases.durations", ""),
])
def test_bad_durations_name_the_field(value, field, words):
    with pytest.raises(SpecError) as err:
        load_spec(SPEC, SMALL + [f"phases.durations={value}"])
    assert err.value.field == field
    assert words in str(err.value)


def test_a_held_phase_is_fixed_and_the_others_share_the_rest():
    pb = Problem(load_spec(SPEC, SMALL + ["phases.durations={push=0.006}"]))
    h = _steps(pb)
    assert h["push"] == pytest.approx((0.002, 0.002, 0.002), rel=1e-12)
    for name in ("flight", "landing"):  # free, starting where the stride leaves them
        lo, hi, h0 = h[name]
        assert lo < h0 < hi
        assert h0 == pytest.approx((0.14 - 0.006) / 6, rel=1e-12)
    free = _steps(Problem(load_spec(SPEC, SMALL)))
    assert all(lo < h0 < hi for lo, hi, h0 in free.values())
    assert [v[2] for v in free.values()] == pytest.approx([0.14 / 9] * 3)


def test_every_phase_held_adds_up_to_the_stride():
    pb = Problem(load_spec(SPEC, SMALL + ["phases.durations={push=0.02,flight=0.06,landing=0.06}"]))
    assert {k: v[0] for k, v in _steps(pb).items()} == pytest.approx(
        {"push": 0.02 / 3, "flight": 0.02, "landing": 0.02})


def test_holding_changes_the_hash_and_nothing_else_does():
    base = load_spec(SPEC, SMALL)
    assert "durations" not in base.to_dict()["phases"]  # every earlier spec keeps its hash
    held = load_spec(SPEC, SMALL + ["phases.durations={push=0.006}"])
    assert held.to_dict()["phases"]["durations"] == {"push": 0.006}
    assert held.hash() != base.hash()


def test_the_solve_keeps_the_held_duration():
    sol = Problem(load_spec(SPEC, SMALL + ["phases.durations={push=0.007}"])).solve()
    assert sol.status == "optimal"
    d = [p["duration"] for p in sol.summary["phases"]]
    assert d[0] == pytest.approx(0.007, rel=1e-9)
    assert sum(d) == pytest.approx(0.14, rel=1e-9)
    assert np.isfinite(sol.cot)
