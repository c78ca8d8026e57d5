"""Sweep planning (climbopt.studies.sweep_plan): ranges, product/zip, chains, and validation
before anything runs. The sweep command itself: tests/cli/test_sweep.py."""

from __future__ import annotations

import pytest

from climbopt.errors import SpecError
from climbopt.studies.sweep_plan import plan

BASE = {"experiment": {"name": "sweep3"}, "task": {"stride_time": 0.14},
        "phases": {"segments": 4}}


def _plan(sweep, workers=2):
    return plan({**BASE, "sweep": sweep}, workers=workers)


def test_range_with_extra_values():
    p = _plan({"task.jump_height": {"start": 0.04, "stop": 0.06, "step": 0.01,
                                    "extra": [0.055, 0.05]}})
    assert [q.values["task.jump_height"] for q in p.points] == [0.04, 0.05, 0.055, 0.06]


def test_product_and_zip():
    prod = _plan({"task.jump_height": [0.04, 0.05], "limits.power_max": [0.5, 1.0, 2.0]})
    assert len(prod.points) == 6
    assert {(q.spec.task.jump_height, q.spec.limits.power_max) for q in prod.points} == {
        (a, b) for a in (0.04, 0.05) for b in (0.5, 1.0, 2.0)}
    z = _plan({"task.jump_height": [0.04, 0.05], "limits.power_max": [0.5, 1.0],
               "mode": "zip"})
    assert [(q.spec.task.jump_height, q.spec.limits.power_max) for q in z.points] == [
        (0.04, 0.5), (0.05, 1.0)]


def test_nested_table_form():
    p = _plan({"morphology": {"params": {"r": [0.5e-4, 1e-4]}}})
    assert [q.spec.morphology.params["r"] for q in p.points] == [0.5e-4, 1e-4]


def test_chains_are_ordered_along_the_axis():
    p = _plan({"task.jump_height": [0.07, 0.03, 0.05, 0.04, 0.06, 0.08]}, workers=2)
    by = {q.index: q for q in p.points}
    for q in p.points:  # each warm start comes from a neighbour on the axis, in the same chain
        if q.warm_from is not None:
            src = by[q.warm_from]
            assert src.chain == q.chain
            assert abs(src.values["task.jump_height"] - q.values["task.jump_height"]) < 0.0101
    assert len({q.chain for q in p.points}) == 2
    assert sum(q.warm_from is None for q in p.points) == 2
    one = _plan({"task.jump_height": [0.03, 0.04, 0.05]}, workers=1)
    assert [q.warm_from for q in one.points] == [1, None, 1]  # one chain, outward from the middle
    again = _plan({"task.jump_height": [0.07, 0.03, 0.05, 0.04, 0.06, 0.08]}, workers=2)
    assert [(q.chain, q.warm_from) for q in again.points] == [(q.chain, q.warm_from)
                                                               for q in p.points]


@pytest.mark.parametrize("sweep,field", [
    ({}, "sweep"),
    ({"task.jump_heigth": [0.04]}, "task.jump_heigth"),
    ({"task.jump_height": [0.04, -0.01]}, "task.jump_height"),
    ({"task.jump_height": []}, "sweep.task.jump_height"),
    ({"task.jump_height": {"start": 0.05, "stop": 0.04, "step": 0.01}}, "sweep.task.jump_height"),
    ({"task.jump_height": {"start": 0.04, "stop": 0.05}}, "sweep.task.jump_height"),
    ({"task.jump_height": [0.04], "mode": "grid"}, "sweep.mode"),
    ({"task.jump_height": [0.04, 0.05], "limits.power_max": [1.0], "mode": "zip"},
     "sweep.mode"),
    ({"nosuch.key": [1]}, "sweep.nosuch.key"),
])
def test_bad_sweeps_fail_before_running(sweep, field):
    with pytest.raises(SpecError) as ei:
        _plan(sweep)
    assert field in ei.value.field
