"""Shapes the held contacts fix in x are not kept out of the wall by a row of their own
(climbopt.problem.ocp.clearance): such a row depends linearly on the contact rows and is always
active, and IPOPT's multipliers ran away on it (the ankle model's toe: dual infeasibility
1e15-1e20 at dy = 40 mm, hundreds of iterations; without the row: optimal in 55)."""

from __future__ import annotations

from climbopt.problem.resolve import load_spec
from climbopt.runs.problem import Problem

SETS = ["task.jump_height=0.04", "task.stride_time=0.14", "phases.segments=3"]


def _phases(spec_file):
    pb = Problem(load_spec(spec_file, SETS))
    return {ph.name: ph for ph in pb.ocp.phases}


def test_a_shape_on_a_held_segment_gets_no_wall_row():
    ph = _phases("runs/no_tail.toml")  # the ankle model: foot x, y and angle held in stance
    for name in ("push", "landing"):
        assert "foot_angle" in ph[name].contacts
        assert "toe" not in ph[name].clearance
        assert {"hip", "knee", "ellipse:body"} <= set(ph[name].clearance)
    assert "toe" in ph["flight"].clearance  # free in flight: kept out


def test_shapes_that_move_keep_their_rows():
    ph = _phases("runs/paper/nominal.toml")  # the tail model: the foot is a pin, the tail slides
    for name in ("push", "landing"):
        assert set(ph[name].clearance) == {"hip", "knee", "tail_joint", "ellipse:body"}
