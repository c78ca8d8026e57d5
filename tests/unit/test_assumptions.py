"""The paper's open assumptions as spec fields (docs/paper.md, "Decisions the text leaves
open"): their validation, their defaults (today's NLP, unchanged) and the rows each one puts
into the NLP, read from the stage structure without a solve."""

from __future__ import annotations

import math

import numpy as np
import pytest

import climbopt
from climbopt.errors import SpecError
from climbopt.problem.resolve import validate
from climbopt.problem.spec import apply_overrides
from climbopt.runs.bounds import actuator_power, force_excess, power_load
from climbopt.runs.problem import Problem

# the paper's reading: the bounds at the collocation points only, so the rows counted below are
# one per interior point (limits.piece_starts, on by default, adds one per piece start)
SMALL = ["phases.segments=3", "task.jump_height=0.04", "task.stride_time=0.14",
         "accuracy.mesh=paper"]


def _spec(*overrides):
    return validate(apply_overrides({}, [*SMALL, *overrides]))


def _err(*overrides) -> SpecError:
    with pytest.raises(SpecError) as ei:
        _spec(*overrides)
    return ei.value


def _kinds(problem, kind, part=""):
    return [c for c in problem.structure.constraints if c.kind == kind and part in c.tag]


def test_defaults_are_the_printed_reading():
    s = validate({})
    assert (s.limits.power_at, s.limits.power_bound, s.limits.friction) == ("motor",
                                                                             "two_sided", None)
    assert s.morphology.pose is None and s.morphology.damped is None
    assert s.phases.options.liftoff == "zero" and s.objective.options.work == "absolute"
    t2 = validate({"objective": {"name": "cot_torque2"}}).objective.options
    assert (t2.R, t2.work, t2.loss) == (1e-4, "absolute", "energy")


@pytest.mark.parametrize("overrides,field,words", [
    (['limits.power_at="shaft"'], "limits.power_at", "'motor', 'link'"),
    (['limits.power_bound="negative"'], "limits.power_bound", "'two_sided', 'positive'"),
    (["limits.friction={foot=-0.5}"], "limits.friction.foot", ">= 0"),
    (['limits.friction={foot="high"}'], "limits.friction.foot", "number"),
    (["limits.friction={tail_tip=0.5}"], "limits.friction.tail_tip", "both x and y"),
    (["limits.friction={knee=0.5}"], "limits.friction.knee", "foot"),
    (['morphology.damped=["alpha_D"]'], "morphology.damped[0]", "alpha_A, alpha_B, alpha_C"),
    (['morphology.damped=["alpha_A", "alpha_A"]'], "morphology.damped[1]", "twice"),
    (["morphology.damped=3"], "morphology.damped", "list"),
    (["morphology.pose={body_x=0.03}"], "morphology.pose.body_x", "[0.007, 0.02] m"),
    (["morphology.pose={body_x=0.005}"], "morphology.pose.body_x", "half width"),
    (["morphology.pose={pitch=0.5}"], "morphology.pose.pitch", "15 degrees"),
    (["morphology.pose={foot_below=-0.001}"], "morphology.pose.foot_below", "[0, 0.02]"),
    (["morphology.pose={elbow=1.0}"], "morphology.pose.elbow", "body_x, pitch, foot_below"),
    (['morphology.pose={body_x="far"}'], "morphology.pose.body_x", "number"),
    # within each range, but together out of the legs' reach: the pose solver says so
    (["morphology.pose={body_x=0.019, foot_below=0.015}"], "morphology.pose", "cannot reach"),
    (['phases.liftoff="late"'], "phases.liftoff", "'zero', 'free'"),
    (['objective.work="net"'], "objective.work", "'absolute', 'positive'"),
    (['objective.name="cot_torque2"', 'objective.loss="heat"'], "objective.loss",
     "'energy', 'transport'"),
])
def test_malformed_assumptions_name_their_field(overrides, field, words):
    e = _err(*overrides)
    assert e.field == field and words in e.message, (e.field, e.message)


def test_a_morphology_without_pose_parameters_says_so():
    from climbopt.mechanics.pose import pose_values

    bare = type("Bare", (), {"name": "bare"})()
    with pytest.raises(SpecError, match="has no pose parameter 'body_x'.*give q as a list"):
        pose_values(bare, {"body_x": 0.01})
    assert pose_values(bare) == {}


def test_the_pose_parameters_place_the_start_pose():
    m = climbopt.morphology("tail")
    q = m.default_pose({"body_x": 0.012, "pitch": 0.1, "foot_below": 0.008})
    assert q[0] == pytest.approx(0.012, abs=1e-14) and q[1] == 0.0
    assert q[2] == pytest.approx(0.1, abs=1e-14)
    np.testing.assert_allclose(m.point("foot", q), [0.0, -0.008], atol=1e-13)
    assert abs(m.point("tail_tip", q)[0]) < 1e-13 and q[4] < 0  # knee still bent down
    # the defaults are the documented pose, bit for bit
    np.testing.assert_array_equal(m.default_pose({"body_x": 0.015}), m.default_pose())
    problem = Problem(_spec("morphology.pose={body_x=0.012}"))
    assert problem.ocp.q_start[0] == pytest.approx(0.012, abs=1e-14)
    assert problem.ocp.q_end[1] == pytest.approx(0.04)


def test_the_damped_joints_shape_u():
    """u = B tau - d qd (eq. 4) with d only on the listed joints."""
    qd = np.array([0.1, 0.2, 0.3, 10.0, 20.0, 30.0])
    tau = np.zeros(3)
    base = climbopt.morphology("tail")
    r = base.params["r"]
    p = Problem(_spec('morphology.damped=["alpha_B"]'))
    u = p.model.generalized_forces(qd, tau)
    np.testing.assert_allclose(u, [0, 0, 0, 0, -r * 20.0, 0], atol=1e-15)
    none = Problem(_spec("morphology.damped=[]")).model.generalized_forces(qd, tau)
    np.testing.assert_array_equal(none, np.zeros(6))
    every = Problem(_spec('morphology.damped=["alpha_C", "alpha_A", "alpha_B"]')).model
    np.testing.assert_allclose(every.generalized_forces(qd, tau),
                               base.generalized_forces(qd, tau), atol=1e-15)


def test_power_rows_follow_the_spec():
    """Per actuator at the motor: the slacks' own bounds (checked records); positive only:
    s+ alone; at the link: imposed rows on (tau - r qd) qd; shared: one row per point."""
    two = Problem(_spec())
    pos = Problem(_spec('limits.power_bound="positive"'))
    link = Problem(_spec('limits.power_at="link"', 'limits.power_bound="positive"'))
    shared = Problem(_spec('limits.power_at="link"', 'limits.power_limit="shared"'))
    n_points = len(two.structure.quad)
    for pr in (two, pos):
        checks = _kinds(pr, "power")
        assert len(checks) == n_points and all(c.rows is None for c in checks)
    assert two.structure.n_variables == pos.structure.n_variables
    rows = _kinds(link, "power")
    assert len(rows) == 3 * n_points and all(c.rows is not None for c in rows)
    assert all(c.lb[0] == -np.inf and c.ub[0] > 0 for c in rows)
    sh = _kinds(shared, "power")
    assert len(sh) == n_points and all(c.lb[0] == -np.inf for c in sh)
    # link slacks p+/p- beside eq. 17's s+/s- (which then carry no bound)
    roles = {v.role for v in shared.structure.variables}
    assert {"s+", "s-", "p+", "p-"} <= roles


def test_numeric_power_and_loads():
    m = climbopt.morphology("tail")
    r = m.params["r"]
    qd = np.array([[0, 0, 0, 10.0, -20.0, 5.0]])
    tau = np.array([0.01, 0.01, -0.02])
    motor = actuator_power(m, "motor", qd, tau)
    link = actuator_power(m, "link", qd, tau)
    np.testing.assert_allclose(motor, [[0.1, -0.2, -0.1]])
    np.testing.assert_allclose(link, motor - r * qd[:, 3:] ** 2)

    class L:  # the two fields power_load reads
        def __init__(self, bound, limit):
            self.power_bound, self.power_limit = bound, limit

    assert power_load(L("two_sided", "per_actuator"), motor)[0] == pytest.approx(0.2)
    assert power_load(L("positive", "per_actuator"), motor)[0] == pytest.approx(0.1)
    assert power_load(L("two_sided", "shared"), motor)[0] == pytest.approx(0.4)
    assert power_load(L("positive", "shared"), motor)[0] == pytest.approx(0.1)


def test_friction_cone_rows_and_the_pull_a_clinging_climber_needs():
    """The cone mu lam_x -+ lam_y >= 0 at every stance point; at rest in the start pose the
    foot must pull (lam_foot_x = -lam_tail_x < 0 whatever the torques: the unactuated rows of
    eq. 6 alone fix the contact forces), so that a foot that cannot pull cannot cling."""
    pr = Problem(_spec("limits.friction={foot=0.8}"))
    cones = _kinds(pr, "force", "/friction/")
    stance = sum(1 for qp in pr.structure.quad if pr.ocp.phases[qp.phase].contacts)
    assert len(cones) == 2 * stance and all(c.lb[0] == 0.0 for c in cones)
    free = Problem(_spec("limits.friction={foot=0.8}", 'phases.liftoff="free"'))
    assert len(_kinds(free, "force", "liftoff/friction/")) == 2  # and at a free lift-off
    m = pr.model
    q0 = pr.ocp.q_start
    J = m.contact_jacobian(q0, m.contacts)
    lam = np.linalg.solve(J[:, :3].T, -m.f_cg(q0, np.zeros(m.n))[:3])
    foot_x, tail_x = lam[m.contacts.index("foot_x")], lam[m.contacts.index("tail_x")]
    assert foot_x < -0.01 and foot_x == pytest.approx(-tail_x)
    assert force_excess(pr.ocp, m.contacts, lam[None, :]) == pytest.approx(
        abs(lam[1]) - 0.8 * foot_x)


def test_force_excess_reads_bounds_and_cones():
    pr = Problem(_spec("limits.friction={foot=0.5}", "limits.force_max={foot_y=1.0}"))
    ok = np.array([[0.2, 0.1, 0.01]])  # foot_x, foot_y, tail_x
    assert force_excess(pr.ocp, pr.model.contacts, ok) == 0.0
    assert force_excess(pr.ocp, pr.model.contacts, [[0.2, 0.3, 0.01]]) == pytest.approx(0.2)
    assert force_excess(pr.ocp, pr.model.contacts, [[0.2, 0.1, -0.01]]) == pytest.approx(
        0.01 + 1e-6)


def test_liftoff_and_work_counting_reach_the_nlp():
    zero, free = Problem(_spec()), Problem(_spec('phases.liftoff="free"'))
    assert [ph.liftoff for ph in free.ocp.phases] == ["free", "zero", "zero"]
    assert len(_kinds(free, "force", "push/liftoff/force/")) == 1  # the tail's bound there
    assert not _kinds(zero, "force", "liftoff")
    assert Problem(_spec('objective.work="positive"')).objective.work_counting() == "positive"
    assert zero.objective.work_counting() == "absolute"


def test_pitch_range_is_fifteen_degrees():
    assert _spec(f"morphology.pose={{pitch={math.radians(15)}}}").morphology.pose == {
        "pitch": math.radians(15)}
