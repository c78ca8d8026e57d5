"""The bounds at each torque piece's first and last point (``limits.piece_starts``,
``piece_ends``), read from the stage structure without a solve: present where the
transcription has no interior point there, absent where it has one (a second copy of an
active row makes the constraints linearly dependent)."""

from __future__ import annotations

import pytest

from climbopt.problem.resolve import load_spec
from climbopt.runs.problem import Problem

SMALL = ["phases.segments=3", "task.jump_height=0.04", "task.stride_time=0.14"]


def _tags(sets, kind):
    pb = Problem(load_spec("runs/paper/nominal.toml", SMALL + sets))
    return [c.tag for c in pb.structure.constraints if c.kind == kind]


def _shooting(tmp_path, *opts):
    text = open("runs/paper/nominal.toml").read().replace(
        'name = "collocation"\ndegree = 3\npoints = "legendre"',
        'name = "multiple_shooting"\n' + "\n".join(opts))
    f = tmp_path / "ms.toml"
    f.write_text(text)
    return str(f)


def test_collocation_bounds_both_ends_of_every_piece():
    power = _tags([], "power")
    assert sum("/start/power" in t for t in power) == 9 * 3  # 9 pieces x 3 actuators
    assert sum("/end/power" in t for t in power) == 9 * 3
    forces = _tags([], "force")
    # stance pieces: push 3 and landing 3; the last push piece's end is lift-off's
    assert sum("/end/force" in t for t in forces) == 5
    assert sum("/start/force" in t for t in forces) == 6


@pytest.mark.parametrize("opts,start,end", [
    (['integrator = "irk"', "order = 3"], True, False),  # Radau IIA: its last stage is c = 1
    (['integrator = "erk"', "order = 4", "substeps = 2"], False, False),  # c = 0 and c = 1
])
def test_a_transcription_point_at_a_piece_end_holds_it(tmp_path, opts, start, end):
    pb = Problem(load_spec(_shooting(tmp_path, *opts), SMALL))
    tags = [c.tag for c in pb.structure.constraints if c.kind == "power"]
    assert any("/start/power" in t for t in tags) == start
    assert any("/end/power" in t for t in tags) == end


@pytest.mark.parametrize("sets,opts", [
    (['transcription.points="radau"'], None),  # Radau collocation: its last point is c = 1
    ([], ['integrator = "irk"', "order = 3"]),  # shooting on Radau IIA substeps
])
@pytest.mark.parametrize("liftoff", ["zero", "free"])
def test_no_force_rows_at_a_point_on_the_liftoff_node(tmp_path, sets, opts, liftoff):
    """A transcription point that sits on the lift-off node (the last push piece's end) has the
    lift-off's forces: they are zero there (``liftoff = "zero"``, against the tail's
    force_min > 0 a contradiction) or bounded by the lift-off rows (``"free"``, a second copy).
    Its own force rows are left out; every other point of the piece keeps them."""
    path = _shooting(tmp_path, *opts) if opts else "runs/paper/nominal.toml"
    pb = Problem(load_spec(path, SMALL + sets + [f'phases.liftoff="{liftoff}"']))
    last = [c.tag for c in pb.structure.constraints
            if c.kind == "force" and c.tag.startswith("push/2/")]
    piece = next(st for st in pb.structure.stages if st.phase == 0 and st.seg == 2)
    assert last, "the last push piece keeps force rows at its other points"
    points = sorted({t.split("/")[2] for t in last if t.split("/")[2].isdigit()})
    assert points, last
    n_points = len(piece.quad)
    assert str(n_points - 1) not in points  # the point on the node (the piece's last)
    assert str(n_points - 2) in points


@pytest.mark.parametrize("sets,opts", [
    (['transcription.points="radau"'], None),
    ([], ['integrator = "irk"', "order = 3"]),
])
@pytest.mark.parametrize("wall", ["shapes", "contact_points"])
def test_no_second_wall_row_at_a_point_on_a_node(tmp_path, sets, opts, wall):
    """A transcription point on a node inside a phase leaves the wall to the node's own rows;
    on the flight's last node (the touchdown) it keeps out of the wall only what the landing
    still keeps out: the touchdown rows hold the landing's contact points on the wall, and a
    second row on the same x made the constraints linearly dependent (multipliers 1e4 - 6e4 on
    the nominal climb at 8 substeps)."""
    path = _shooting(tmp_path, *opts) if opts else "runs/paper/nominal.toml"
    pb = Problem(load_spec(path, SMALL + sets + [f'limits.wall="{wall}"']))
    st, phases = pb.structure, pb.ocp.phases
    rows = {c.tag: c for c in st.constraints if c.kind == "wall"}
    for stage in st.segments():
        ph = phases[stage.phase]
        last = len(stage.quad) - 1  # the point on the segment's end node
        point = rows.get(f"{ph.name}/{stage.seg}/{last}/wall")
        inner = rows.get(f"{ph.name}/{stage.seg}/{last - 1}/wall")
        assert (inner is not None) == bool(ph.clearance)
        if stage.seg + 1 < ph.segments:
            assert point is None, f"{ph.name}/{stage.seg}: the node's own rows hold it"
            assert (f"{ph.name}/{stage.seg + 1}/wall" in rows) == bool(ph.clearance)
    flight, landing = phases[1], phases[2]
    flight_last = next(s for s in st.segments() if s.phase == 1 and s.seg == flight.segments - 1)
    end = rows.get(f"flight/{flight.segments - 1}/{len(flight_last.quad) - 1}/wall")
    kept = [w for w in flight.clearance if w in landing.clearance]
    assert len(kept) < len(flight.clearance)  # the foot and the tail tip touch down
    assert (end.size if end is not None else 0) == len(kept)
