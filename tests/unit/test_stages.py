"""The stage structure (climbopt.nlp.stages) and the multiphase assembly that records it
(climbopt.nlp.assembly): what every consumer reads instead of tags. Built on the small problem
(3 segments per phase) with the casadi backend, without solving."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from climbopt.nlp.stages import BOUNDARY_KINDS, TRANSITION_KINDS, StageStructure
from climbopt.problem.resolve import validate
from climbopt.problem.spec import apply_overrides, read_toml
from climbopt.runs.problem import Problem

NOMINAL = "runs/paper/nominal.toml"
SMALL = ["phases.segments=3", "task.jump_height=0.04", "task.stride_time=0.14"]


@pytest.fixture(scope="module", params=["collocation", "multiple_shooting"])
def built(request):
    data = apply_overrides(read_toml(NOMINAL), SMALL)
    data["transcription"] = {"name": request.param}
    pr = Problem(validate(data))
    return pr, pr.structure, pr.backend.nlp()


def test_recording_offsets_and_rows():
    st = StageStructure(ocp=None)
    a = st.add_variable("a", "ha", 3, "q", 0, 0.0, None)
    b = st.add_variable("b", "hb", 2, "tau", 0, 0.5, None)
    assert (a.index, b.index, st.n_variables) == (range(0, 3), range(3, 5), 5)
    c = st.add_constraint("c", "dynamics", "push", "e", 0.0, 0.0, ["m", "m"], True, None)
    d = st.add_constraint("d", "torque", "push", "e", -1.0, 1.0, ["N m"], False, None)
    e = st.add_constraint("e", "wall", "push", "e", 0.0, np.inf, ["m"], True, None)
    assert (c.rows, d.rows, e.rows, st.n_constraints) == (range(0, 2), None, range(2, 3), 3)
    assert st.imposed() == [c, e] and st.of_kind("torque") == [d]
    np.testing.assert_array_equal(d.lb, [-1.0])
    with pytest.raises(ValueError, match="unknown constraint kind 'bogus'"):
        st.add_constraint("f", "bogus", "push", "e", 0, 0, ["m"], True, None)


def test_blocks_tile_the_nlp(built):
    _, st, nlp = built
    assert st.n_variables == nlp.x.numel() and st.n_constraints == nlp.g.numel()
    xs = np.concatenate([np.array(v.index) for v in st.variables])
    np.testing.assert_array_equal(np.sort(xs), np.arange(st.n_variables))
    assert xs.size == st.n_variables
    rows = np.concatenate([np.array(c.rows) for c in st.imposed()])
    np.testing.assert_array_equal(rows, np.arange(st.n_constraints))  # in declaration order


def test_recorded_expressions_are_the_rows_of_g(built):
    _, st, nlp = built
    rng = np.random.default_rng(3)
    x = rng.normal(size=nlp.x.numel())
    g = np.asarray(ca.Function("g", [nlp.x, nlp.p], [nlp.g])(x, nlp.pval)).ravel()
    exprs = ca.vertcat(*[ca.vec(ca.SX(c.expr)) for c in st.imposed()])
    mine = np.asarray(ca.Function("e", [nlp.x, nlp.p], [exprs])(x, nlp.pval)).ravel()
    np.testing.assert_allclose(mine, g, rtol=1e-13, atol=1e-13)


def test_stages_chain_node_to_node(built):
    pr, st, _ = built
    phases = pr.ocp.phases
    kinds = [(s.kind, s.phase, s.seg) for s in st.stages]
    M = phases[0].segments
    assert kinds == ([("segment", 0, k) for k in range(M)] + [("segment", 1, k) for k in range(M)]
                     + [("impact", 2, None)] + [("segment", 2, k) for k in range(M)])
    for ph in st.phases:
        assert len(ph.nodes) == ph.ocp.segments + 1 and len(ph.tau) == ph.ocp.segments
        assert [st.stages[i].seg for i in ph.stages] == list(range(ph.ocp.segments))
    for a, b in zip(st.stages, st.stages[1:]):
        assert b.start.q is a.end.q  # one configuration at each boundary
        if b.kind == "impact" or a.kind == "impact":
            continue
        assert b.start.qd is a.end.qd
    imp = next(s for s in st.stages if s.kind == "impact")
    assert imp.end.qd is not imp.start.qd  # qd+ after the plastic impact
    assert {c.kind for c in imp.constraints} == {"impact", "touchdown"}


def test_closing_rows_and_ownership(built):
    _, st, _ = built
    for s in st.segments():
        contacts = st.ocp.phases[s.phase].contacts
        assert s.continuity == ("projected" if contacts else "explicit")
        assert [c.kind for c in s.closing] == ["continuity"] * (1 if contacts else 2)
        assert all(c.stage == s.index for c in s.constraints)
        assert s.tau is not None and s.quad and all(q.stage == s.index for q in s.quad)
    liftoff = st.of_kind("liftoff")
    assert len(liftoff) == 1 and liftoff[0].stage == st.phases[0].stages[-1]
    assert {c.kind for c in st.constraints if c.stage is None} == set(BOUNDARY_KINDS)
    assert set(TRANSITION_KINDS) <= {c.kind for c in st.constraints}
    # a node's wall clearance belongs to the segment it starts
    for s in st.segments():
        ph = st.ocp.phases[s.phase]
        walls = [c for c in s.constraints if c.tag == f"{ph.name}/{s.seg}/wall"]
        assert len(walls) == (1 if s.seg > 0 and ph.clearance else 0)


def test_quadrature_weights_fill_each_step(built):
    _, st, nlp = built
    for s in st.segments():
        w = ca.Function("w", [nlp.x], [sum(q.w for q in s.quad) - s.h])(nlp.x0)
        assert abs(float(w)) < 1e-12


def test_objective_shares_add_up(built):
    pr, st, nlp = built
    assert st.objective_of is not None
    x = np.random.default_rng(5).normal(size=nlp.x.numel())
    whole = float(ca.Function("f", [nlp.x, nlp.p], [nlp.f])(x, nlp.pval))
    parts = sum(float(ca.Function("s", [nlp.x, nlp.p], [ca.SX(st.objective_of([i]))])(
        x, nlp.pval)) for i, s in enumerate(st.stages) if s.quad)
    assert parts == pytest.approx(whole, rel=1e-12)


def test_roles_place_every_guessed_variable_in_time(built):
    _, st, _ = built
    for v in st.variables:
        assert 0.0 <= v.frac <= 1.0 and 0 <= v.phase < len(st.phases)
    assert {v.role for v in st.variables} >= {"q", "qd", "h", "tau", "s+", "s-"}
    assert [v.role for v in st.variables if v.stage is None].count("h") == len(st.phases)


def _small(**sections):
    data = apply_overrides(read_toml(NOMINAL), SMALL)
    for sec, table in sections.items():
        data.setdefault(sec, {}).update(table)
    return validate(data)


def test_state_intervals_inside_a_torque_piece():
    """``transcription.intervals`` splits each constant-torque piece into collocation
    intervals (the state resolution) without changing the torque pieces (the problem)."""
    one = Problem(_small())
    three = Problem(_small(transcription={"intervals": 3}))
    s1, s3 = one.structure, three.structure
    assert [len(p.tau) for p in s1.phases] == [len(p.tau) for p in s3.phases] == [3, 3, 3]
    d = one.transcription.options.degree
    for a, b in zip(s1.segments(), s3.segments()):
        assert len(b.quad) == 3 * len(a.quad) == 3 * d
        assert b.resolution["intervals"] == 3 and a.resolution["intervals"] == 1
    nlp = three.backend.nlp()
    for s in s3.segments():  # the interval weights still add up to the piece's step
        w = ca.Function("w", [nlp.x], [sum(q.w for q in s.quad) - s.h])(nlp.x0)
        assert abs(float(w)) < 1e-12
    assert three.resolution() == {"torque_pieces": [3, 3, 3],
                                  "state": {"intervals": 3, "degree": d, "points": "legendre"},
                                  "refined": {}}


def test_refining_one_segment():
    pr = Problem(_small(), refine={(1, 2): {"intervals": 2}})
    res = pr.resolution()
    assert res["refined"] == {"flight/2": {"intervals": 2, "degree": 3, "points": "legendre"}}
    st = pr.structure
    sizes = {(s.phase, s.seg): len(s.quad) for s in st.segments()}
    assert sizes[(1, 2)] == 2 * sizes[(1, 1)] and sizes[(0, 2)] == sizes[(1, 1)]


def test_ellipse_clearance_is_the_leftmost_point():
    """x of the body ellipse's leftmost point, against a dense sample of its boundary."""
    m = Problem(_small()).model
    fn = m.sym.clearance(("ellipse:body",))
    (body, a, b), = m.ellipses()
    rng = np.random.default_rng(1)
    s = np.linspace(0, 2 * np.pi, 20001)
    for _ in range(5):
        q = m.default_pose() + rng.normal(scale=0.5, size=m.n)
        th = q[2]
        xs = q[0] + a * np.cos(s) * np.cos(th) - b * np.sin(s) * np.sin(th)
        assert float(fn(q, m._p)) == pytest.approx(xs.min(), abs=1e-9)


def test_wall_shapes_switch():
    """limits.wall = "shapes" (the default) keeps every linked point and the body ellipse out
    of the wall in the phases where they are free; the paper's reading keeps the contact
    points only."""
    paper = Problem(_small(limits={"wall": "contact_points"})).ocp.phases
    shapes = Problem(_small()).ocp.phases  # the default
    assert [p.clearance for p in paper] == [p.free_wall_points for p in paper]
    push, flight, _ = shapes
    assert "ellipse:body" in push.clearance and "knee" in push.clearance
    assert "foot" not in push.clearance and "tail_tip" not in push.clearance  # held
    assert {"foot", "tail_tip", "knee", "ellipse:body"} <= set(flight.clearance)


def test_penetration_names_the_deepest_shape():
    from climbopt.runs.verify import penetration

    m = Problem(_small()).model
    q = np.tile(m.default_pose(), (3, 1))
    assert penetration(m, q) == {"penetration_m": 0.0, "penetration_shape": ""}
    q[1, 3:] = 0.0  # legs and tail hanging straight down from the body centre, 15 mm out:
    q[1, 2] = np.pi / 2  # pitched by 90 degrees, the ellipse (b = 15 mm across) touches x = 0
    q[1, 0] = 0.012  # ... and 3 mm into the wall
    out = penetration(m, q)
    assert out["penetration_shape"] == "ellipse:body"
    assert out["penetration_m"] == pytest.approx(m.params["b"] - 0.012, abs=1e-12)


def test_interpolated_point_between_resolutions(built):
    """The same NLP back from itself; a finer state resolution gets every node, torque, step
    and slack of the coarse point where their places coincide."""
    from climbopt.nlp.guess import interpolate_point

    pr, st, nlp = built
    x = np.random.default_rng(2).normal(size=st.n_variables)
    np.testing.assert_allclose(interpolate_point(st, x, st), x, rtol=0, atol=1e-15)
    if pr.transcription.name != "collocation":
        return
    fine = Problem(pr.spec, refine={(k // 3, k % 3): {"intervals": 2} for k in range(9)})
    y = interpolate_point(st, x, fine.structure)
    coarse = {(v.role, v.phase, v.frac): x[v.offset:v.offset + v.size] for v in st.variables}
    same = [v for v in fine.structure.variables if (v.role, v.phase, v.frac) in coarse]
    assert {v.role for v in same} >= {"q", "qd", "tau", "h", "mu", "nu"}
    for v in same:
        want = coarse[(v.role, v.phase, v.frac)]
        np.testing.assert_allclose(y[v.offset:v.offset + v.size], want, rtol=0, atol=1e-15)
