"""A free stride time (``task.stride_time_min`` / ``stride_time_max``): one solve chooses dt,
hence the climbing velocity dy / dt; checked against a stride-time sweep of the same task."""

from __future__ import annotations

import numpy as np
import pytest

from climbopt.errors import SpecError
from climbopt.problem.resolve import load_spec
from climbopt.runs.problem import Problem

NOMINAL = "runs/paper/nominal.toml"
# the paper's reading from one guess, 3 torque pieces a phase: about a second a solve
SMALL = ["accuracy.mesh=paper", "initial_guess.strategy=default", "phases.segments=3",
         "task.jump_height=0.04", "backend.options.print_level=0"]
GRID = [0.12, 0.14, 0.16, 0.18, 0.20]  # s


@pytest.mark.parametrize("sets,field", [
    (["task.stride_time_min=0.1"], "task.stride_time_max"),
    (["task.stride_time_max=0.2"], "task.stride_time_min"),
    (["task.stride_time_min=0.15", "task.stride_time_max=0.2"], "task.stride_time"),
    (["task.stride_time_min=-0.1", "task.stride_time_max=0.2"], "task.stride_time_min"),
    (['task.stride_time_min="fast"', "task.stride_time_max=0.2"], "task.stride_time_min"),
])
def test_bad_bounds_name_their_field(sets, field):
    with pytest.raises(SpecError) as ei:
        load_spec(NOMINAL, SMALL + sets)
    assert ei.value.field == field, ei.value


def _solve(*sets):
    return Problem(load_spec(NOMINAL, SMALL + list(sets))).solve().summary


def test_a_fixed_stride_time_stays_fixed():
    s = _solve("task.stride_time=0.14")
    assert s["status"] == "optimal"
    assert s["stride_time"] == pytest.approx(0.14, abs=1e-9)
    assert s["velocity"] == pytest.approx(0.04 / 0.14, rel=1e-8)


def test_the_free_optimum_is_the_sweeps_minimum():
    """The free stride time lands on the sweep's best point within the sweep's spacing, with a
    CoT no worse than it (on this task the CoT falls as the stride gets slower: the price of
    speed, so the optimum is the slowest stride allowed)."""
    sweep = {dt: _solve(f"task.stride_time={dt}") for dt in GRID}
    ok = {dt: s["cot"] for dt, s in sweep.items() if s["status"] == "optimal"}
    best = min(ok, key=ok.get)
    free = _solve("task.stride_time=0.16", f"task.stride_time_min={GRID[0]}",
                  f"task.stride_time_max={GRID[-1]}")
    assert free["status"] == "optimal"
    assert abs(free["stride_time"] - best) <= GRID[1] - GRID[0] + 1e-9, (free["stride_time"], ok)
    assert free["cot"] <= ok[best] * (1 + 1e-6), (free["cot"], ok)
    assert GRID[0] - 1e-9 <= free["stride_time"] <= GRID[-1] + 1e-9
    assert np.isclose(free["velocity"], 0.04 / free["stride_time"])
