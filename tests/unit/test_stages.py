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

NOMINAL = "runs/nominal.toml"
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
        assert len(walls) == (1 if s.seg > 0 and ph.free_wall_points else 0)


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
    assert {v.role for v in st.variables} >= {"q", "qd", "h", "tau", "s"}
    assert [v.role for v in st.variables if v.stage is None].count("h") == len(st.phases)
