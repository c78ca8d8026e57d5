"""The start pose solved from declared targets (climbopt.mechanics.pose) against the analytic
two-link construction of earlier versions, the derived coordinates and the core builders."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

import climbopt
from climbopt.mechanics.builders import chain, elliptic_body, on_wall, placed, rod, two_link_ik
from climbopt.mechanics.declare import Contact, Declaration, Param, Pose
from climbopt.mechanics.derive import SymbolicModel
from climbopt.mechanics.pose import solve_pose
from climbopt.plugin.interfaces import Morphology

BODY_X, FOOT_Y = 0.015, -0.005
DOCUMENTED = np.array([0.015, 0.0, 0.0, -0.58999, -1.31812, -0.38440])


def _analytic_leg(params, hip=(0.0, 0.0)):
    """alpha_A, alpha_B of the tail plugin's former analytic default pose."""
    tA, tB, _ = two_link_ik((BODY_X + hip[0], hip[1]), (0.0, FOOT_Y), params["l_leg"],
                            params["l_leg"])
    return tA, tB - tA


def _analytic_tail(params, hip=(0.0, 0.0), tail_x=0.0):
    aA, aB = _analytic_leg(params, hip)
    cx, lt = BODY_X + tail_x, params["l_tail"]
    return np.array([BODY_X, 0.0, 0.0, aA, aB, math.atan2(-cx, math.sqrt(lt**2 - cx**2))])


def _analytic_ankle(params):
    aA, aB = _analytic_leg(params)
    return np.array([BODY_X, 0.0, 0.0, aA, aB, -(aA + aB)])


CASES = [
    ("tail", {}, lambda m, p: _analytic_tail(m.params)),
    ("tail", {"l_leg": 0.012, "l_tail": 0.05}, lambda m, p: _analytic_tail(m.params)),
    ("tail", {"l_leg": 0.009, "l_tail": 0.02}, lambda m, p: _analytic_tail(m.params)),
    ("ankle", {}, lambda m, p: _analytic_ankle(m.params)),
    ("ankle", {"l_leg": 0.013}, lambda m, p: _analytic_ankle(m.params)),
    ("displaced-joints", {}, lambda m, p: _analytic_tail(m.params)),
    ("displaced-joints", {"hip_x": -0.003, "hip_y": -0.003, "tail_joint_y": -0.005},
     lambda m, p: _analytic_tail(m.params, (p["hip_x"], p["hip_y"]))),
    ("displaced-joints", {"hip_x": 0.002, "hip_y": 0.004, "tail_joint_x": 0.003},
     lambda m, p: _analytic_tail(m.params, (p["hip_x"], p["hip_y"]), p["tail_joint_x"])),
]


@pytest.mark.parametrize("name,params,analytic", CASES,
                         ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_solved_pose_equals_the_analytic_construction(name, params, analytic):
    if name not in climbopt.plugins()["morphology"]:
        pytest.skip(f"{name} is not registered")
    m = climbopt.morphology(name, **params)
    q = m.default_pose()
    np.testing.assert_allclose(q, analytic(m, params), rtol=0, atol=1e-12)


def test_tail_pose_is_the_documented_one():
    q = climbopt.morphology("tail").default_pose()
    np.testing.assert_allclose(q, DOCUMENTED, rtol=0, atol=6e-6)  # the 5 printed digits
    np.testing.assert_allclose(q, _analytic_tail(climbopt.morphology("tail").params), atol=1e-12)


def test_unreachable_targets_are_a_clear_error():
    with pytest.raises(ValueError, match=r"'tail' cannot reach the targets.*'foot'"):
        climbopt.morphology("tail", l_leg=0.004).default_pose()
    with pytest.raises(ValueError, match=r"cannot reach the targets.*misses.*'tail_tip'"):
        climbopt.morphology("tail", l_tail=0.01).default_pose()


# -- a morphology written with the builders only ------------------------------------------------
class _Arm(Morphology):
    """A body with a two-segment arm whose tip touches the wall; the branch from a sign hint."""

    name = "test-arm"
    params = {"m": Param(0.01, "kg"), "l": Param(0.01, "m"), "g": Param(9.81, "m/s^2")}
    sign = -1

    def declare(self, p):
        base, pts = elliptic_body("base", p["m"], p["l"], p["l"], {"c": (0.0, 0.0)})
        arm = chain("base", (0.0, 0.0), ("a1", "a2"), p["l"], p["m"] / 2, 1e-4, root="c",
                    ends=("elbow", "tip"))
        return Declaration(base, arm.joints, {**pts, **arm.points},
                           (Contact("tip_x", "x", "tip"),), {"tip": ("tip_x",)}, ("tip",),
                           arm.links,
                           pose=Pose(placed("c", 0.012, 0.0, "base") + on_wall("tip", -0.004),
                                     sign={"a2": self.sign}))


class _ArmUp(_Arm):
    sign = 1


def _pose(cls, **params):
    m = cls()
    vals = {k: v.value for k, v in cls.params.items()} | params
    return SymbolicModel(m), solve_pose(m, vals)


def test_sign_hint_chooses_the_branch_and_coordinates_are_derived():
    sm, q = _pose(_Arm)
    assert sm.coordinates == ("x", "y", "phi", "a1", "a2")
    pts = ca.Function("pts", [sm.q, sm.p], [sm.points])(q, [0.01, 0.01, 9.81]).full()
    tip, elbow = pts[:, sm.point_names.index("tip")], pts[:, sm.point_names.index("elbow")]
    np.testing.assert_allclose(tip, [0.0, -0.004], atol=1e-14)
    np.testing.assert_allclose(q[:3], [0.012, 0.0, 0.0], atol=1e-14)
    assert q[4] < 0
    ta, tb, knee = two_link_ik((0.012, 0.0), (0.0, -0.004), 0.01, 0.01)
    np.testing.assert_allclose(q[3:], [ta, tb - ta], atol=1e-12)
    np.testing.assert_allclose(elbow, knee, atol=1e-14)
    _, q_up = _pose(_ArmUp)
    assert q_up[4] > 0 and abs(q_up[4] + q[4]) < 1e-12  # the mirror image about the hip-tip line


def test_declared_coordinates_are_checked():
    class Wrong(_Arm):
        name = "test-wrong"
        coordinates = ("x", "y", "phi", "a2", "a1")

    with pytest.raises(ValueError, match=r"'test-wrong'.*do not match.*'a1', 'a2'"):
        SymbolicModel(Wrong())

    class Right(_Arm):
        name = "test-right"
        coordinates = ("x", "y", "phi", "a1", "a2")

    assert SymbolicModel(Right()).coordinates == Right.coordinates
    for name in ("tail", "ankle"):  # the built-ins no longer repeat the joint order
        assert climbopt.plugin.registry.registry().get("morphology", name).coordinates is None


def test_no_declared_pose_names_the_plugin():
    class NoPose(_Arm):
        name = "test-nopose"

        def declare(self, p):
            from dataclasses import replace

            return replace(super().declare(p), pose=None)

    with pytest.raises(NotImplementedError, match="'test-nopose'.*declares no start pose"):
        solve_pose(NoPose(), {k: v.value for k, v in NoPose.params.items()})


def test_builders_are_symbolic_in_the_parameters():
    m, length = ca.SX.sym("m"), ca.SX.sym("l")
    r = rod("r", m, length)
    f = ca.Function("f", [m, length], [r.inertia, r.com[1]])
    inertia, com_y = (float(v) for v in f(0.3, 0.2))
    assert inertia == pytest.approx(0.3 * 0.2**2 / 12, rel=1e-15)
    assert com_y == pytest.approx(-0.1, rel=1e-15)
    ch = chain("base", (0.0, 0.0), ("j1", "j2", "j3"), [length, 2 * length, 3 * length], m,
               ends=("e1", "e2", "e3"))
    assert [j.name for j in ch.joints] == ["j1", "j2", "j3"]
    assert [j.parent for j in ch.joints] == ["base", "j1_link", "j2_link"]
    g = ca.Function("g", [length], [ch.joints[2].at[1], ch.points["e3"].at[1]])
    assert [float(v) for v in g(0.1)] == pytest.approx([-0.2, -0.3])
    assert ch.links == (("e1", "e2"), ("e2", "e3")) and ch.tip == "e3"
    with pytest.raises(ValueError, match="lengths must be one value or 3"):
        chain("base", (0.0, 0.0), ("j1", "j2", "j3"), [length, length], m)
