"""The package's own tests: zero offsets are the tail morphology; offsets move the joints."""

import numpy as np
import pytest

import climbopt


def _states(n, k=5):
    rng = np.random.default_rng(7)
    tail = climbopt.morphology("tail")
    for _ in range(k):
        yield (tail.default_pose() + rng.normal(0, 0.1, n), rng.normal(0, 2.0, n),
               rng.normal(0, 0.02, 3))


def test_zero_offsets_are_the_tail_morphology():
    d, t = climbopt.morphology("displaced-joints"), climbopt.morphology("tail")
    assert d.coordinates == t.coordinates and d.contacts == t.contacts
    assert d.contact_groups == t.contact_groups and d.wall_points == t.wall_points
    np.testing.assert_array_equal(d.default_pose(), t.default_pose())
    for q, qd, tau in _states(t.n):
        np.testing.assert_allclose(d.mass_matrix(q), t.mass_matrix(q), rtol=1e-14, atol=0)
        np.testing.assert_allclose(d.f_cg(q, qd), t.f_cg(q, qd), rtol=1e-12, atol=1e-16)
        np.testing.assert_allclose(d.forward_dynamics(q, qd, tau, d.contacts)[0],
                                   t.forward_dynamics(q, qd, tau, t.contacts)[0], rtol=1e-8)


def test_offsets_move_the_joints_and_keep_the_pose_on_the_wall():
    p = {"hip_x": -0.003, "hip_y": -0.003, "tail_joint_x": 0.002, "tail_joint_y": -0.01}
    d = climbopt.morphology("displaced-joints", **p)
    q = d.default_pose()
    body = q[:2]
    np.testing.assert_allclose(d.point("hip", q), body + [p["hip_x"], p["hip_y"]], atol=1e-15)
    np.testing.assert_allclose(d.point("tail_joint", q),
                               body + [p["tail_joint_x"], p["tail_joint_y"]], atol=1e-15)
    np.testing.assert_allclose(d.point("foot", q), [0.0, -0.005], atol=1e-12)
    assert d.point("tail_tip", q)[0] == pytest.approx(0.0, abs=1e-12)
    thigh = np.linalg.norm(d.point("knee", q) - d.point("hip", q))
    assert thigh == pytest.approx(d.params["l_leg"])


def test_unreachable_wall_is_a_clear_error():
    with pytest.raises(ValueError, match="cannot reach the targets"):
        climbopt.morphology("displaced-joints", tail_joint_x=0.05).default_pose()
