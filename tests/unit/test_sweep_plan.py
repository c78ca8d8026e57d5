"""Sweep planning (climbopt.studies.sweep_plan): ranges, product/zip, chains, and validation
before anything runs. The sweep command itself: tests/cli/test_sweep.py."""

from __future__ import annotations

import math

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


def _values(p, key="task.jump_height"):
    return [q.values[key] for q in p.points]


def test_range_grid_includes_stop_despite_rounding_and_merges_extra():
    assert _values(_plan({"task.jump_height": {"start": 0.1, "stop": 0.3, "step": 0.1}})) == [
        0.1, 0.2, 0.3]  # 0.1 + 2 * 0.1 is 0.30000000000000004 before rounding
    assert _values(_plan({"task.jump_height": {"start": 0.04, "stop": 0.065, "step": 0.01}})) \
        == [0.04, 0.05, 0.06]  # stop off the grid: not included
    p = _plan({"task.jump_height": {"start": 0.04, "stop": 0.06, "step": 0.01,
                                    "extra": [0.09, 0.01, 0.04, 0.09]}})
    assert _values(p) == [0.01, 0.04, 0.05, 0.06, 0.09]  # sorted, duplicates dropped


@pytest.mark.parametrize("rng,field", [
    ({"start": 0.04, "stop": 0.06, "stepp": 0.01}, "sweep.task.jump_height.stepp"),
    ({"start": 0.04, "stop": 0.06, "step": 0.01, "extra": 0.05}, "sweep.task.jump_height.extra"),
    ({"start": "a", "stop": 0.06, "step": 0.01}, "sweep.task.jump_height"),
    ({"start": 0.0, "stop": 1.0, "step": 1e-5}, "sweep.task.jump_height"),  # 100001 values
    ({"start": 0.04, "stop": 0.06, "step": 0.0}, "sweep.task.jump_height"),
    ({"start": 0.04, "stop": math.inf, "step": 0.01}, "sweep.task.jump_height"),
    ({"start": 0.04, "stop": 0.06, "step": 0.01, "extra": ["a"]}, "sweep.task.jump_height.extra"),
    ({"start": 0.04, "stop": 0.06, "step": 0.01, "extra": [math.nan]},
     "sweep.task.jump_height.extra"),
    ({"start": 0.04, "stop": 0.06, "step": 0.01, "extra": [True]},
     "sweep.task.jump_height.extra"),
])
def test_bad_ranges_name_their_field(rng, field):
    with pytest.raises(SpecError) as ei:
        _plan({"task.jump_height": rng})
    assert ei.value.field == field


@pytest.mark.parametrize("key,value", [("chains", 0), ("chains", True), ("chains", "2"),
                                       ("continuation", "yes"), ("metric", 3),
                                       ("metric", "speed"), ("metric", "status")])
def test_bad_reserved_keys(key, value):
    with pytest.raises(SpecError) as ei:
        _plan({"task.jump_height": [0.04, 0.05], key: value})
    assert ei.value.field == f"sweep.{key}"


def test_without_continuation_every_point_is_cold_and_its_own_chain():
    p = _plan({"task.jump_height": [0.03, 0.04, 0.05], "continuation": False})
    assert not p.continuation
    assert [(q.chain, q.warm_from) for q in p.points] == [(0, None), (1, None), (2, None)]


def test_product_sweeps_chain_along_the_first_axis_per_combination_of_the_others():
    p = _plan({"task.jump_height": [0.05, 0.03, 0.04], "limits.power_max": [0.5, 1.0]},
              workers=4)  # several workers: still one chain per power_max value
    assert [(q.values["task.jump_height"], q.values["limits.power_max"]) for q in p.points] \
        == [(h, w) for h in (0.05, 0.03, 0.04) for w in (0.5, 1.0)]  # first axis outermost
    by = {q.index: q for q in p.points}
    chains = {}
    for q in p.points:
        chains.setdefault(q.chain, []).append(q)
    assert len(chains) == 2
    for members in chains.values():
        assert len({q.values["limits.power_max"] for q in members}) == 1
        assert sum(q.warm_from is None for q in members) == 1
        for q in members:
            if q.warm_from is not None:
                src = by[q.warm_from]
                assert src.chain == q.chain
                assert abs(src.values["task.jump_height"]
                           - q.values["task.jump_height"]) == pytest.approx(0.01)


def test_explicit_chain_count_and_seeds():
    heights = [0.03, 0.04, 0.05, 0.06, 0.07, 0.08]
    p = _plan({"task.jump_height": heights, "chains": 3}, workers=1)
    assert len({q.chain for q in p.points}) == 3
    seeds = sorted(q.values["task.jump_height"] for q in p.points if q.warm_from is None)
    assert len(seeds) == 3 and seeds[0] in (0.03, 0.04) and seeds[-1] in (0.07, 0.08)
    more = _plan({"task.jump_height": [0.03, 0.04], "chains": 5})  # never more than points
    assert [q.warm_from for q in more.points] == [None, None]


def test_overrides_and_metric_reach_the_plan():
    p = plan({**BASE, "sweep": {"task.jump_height": [0.04]}},
             ["sweep.task.jump_height=[0.05, 0.06]", "sweep.metric=\"iterations\"",
              "task.stride_time=0.15"])
    assert _values(p) == [0.05, 0.06] and p.metric == "iterations"
    assert {q.spec.task.stride_time for q in p.points} == {0.15}
    assert p.axes == {"task.jump_height": [0.05, 0.06]} and p.mode == "product"


def test_every_metric_is_a_column_of_sweep_csv():
    from climbopt.studies.sweep import COLUMNS
    from climbopt.studies.sweep_plan import METRICS

    assert set(METRICS) <= set(COLUMNS)
    assert _plan({"task.jump_height": [0.04], "metric": "work_fraction.alpha_A"}).metric \
        == "work_fraction.alpha_A"
