"""The tail model against an independent engine: MuJoCo, from an MJCF written here by hand.

MuJoCo computes M(q) (``mj_fullM``) and the bias forces ``qfrc_bias`` = -f_cg(q, qd) (Coriolis,
centrifugal and gravity; damping is passive in MuJoCo and absent from the bias) by its own
recursive algorithms. Agreement to 1e-9 relative at random states catches a wrong centre of
mass, inertia or joint location that the energy tests cannot.

The robot lives in the MuJoCo x-y plane with gravity along -y, hinges about +z (CCW), so the
MuJoCo qpos is climbopt's q = [x, y, phi, alpha_A, alpha_B, alpha_C] one to one.
"""

from __future__ import annotations

import numpy as np
import pytest

import climbopt

mujoco = pytest.importorskip("mujoco", reason="pip install mujoco (listed in the test extra)")


def tail_mjcf(p: dict[str, float]) -> str:
    """The tail robot of Table II in MJCF, from the paper's geometry, not from climbopt's code."""
    I_body = p["m_body"] * (p["a"] ** 2 + p["b"] ** 2) / 5
    I_leg = p["m_leg"] * p["l_leg"] ** 2 / 12
    I_tail = p["m_tail"] * p["l_tail"] ** 2 / 12
    ll, lt = p["l_leg"], p["l_tail"]

    def inertial(m, I, y):  # planar: only Izz matters; Ixx = Iyy = Izz keeps MuJoCo's checks happy
        return f'<inertial pos="0 {y!r} 0" mass="{m!r}" diaginertia="{I!r} {I!r} {I!r}"/>'

    return f"""
<mujoco model="tail">
  <option gravity="0 {-p['g']!r} 0" integrator="Euler"/>
  <worldbody>
    <body name="body" pos="0 0 0">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="phi" type="hinge" axis="0 0 1"/>
      {inertial(p['m_body'], I_body, 0.0)}
      <body name="upper_leg" pos="0 0 0">
        <joint name="alpha_A" type="hinge" axis="0 0 1"/>
        {inertial(p['m_leg'], I_leg, -ll / 2)}
        <body name="lower_leg" pos="0 {-ll!r} 0">
          <joint name="alpha_B" type="hinge" axis="0 0 1"/>
          {inertial(p['m_leg'], I_leg, -ll / 2)}
        </body>
      </body>
      <body name="tail" pos="0 0 0">
        <joint name="alpha_C" type="hinge" axis="0 0 1"/>
        {inertial(p['m_tail'], I_tail, -lt / 2)}
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module", params=[{}, {"l_leg": 0.013, "m_tail": 9e-4, "b": 0.02}],
                ids=["table2", "other-params"])
def pair(request):
    m = climbopt.morphology("tail", **request.param)
    mj = mujoco.MjModel.from_xml_string(tail_mjcf(m.params))
    assert [mj.joint(i).name for i in range(mj.njnt)] == list(m.coordinates)
    return m, mj, mujoco.MjData(mj)


def _states(m, k=25):
    rng = np.random.default_rng(20261213)
    for _ in range(k):
        q = m.default_pose() + np.concatenate([rng.normal(0, 3e-3, 2), rng.normal(0, 0.5, 4)])
        qd = np.concatenate([rng.normal(0, 0.5, 2), rng.normal(0, 8.0, 4)])
        yield q, qd


def _full_m(mj, d, out):
    """Dense M: ``mj_fullM(m, d, dst)`` in MuJoCo >= 3.3, ``mj_fullM(m, dst, d.qM)`` before."""
    if hasattr(d, "qM"):
        mujoco.mj_fullM(mj, out, d.qM)
    else:
        mujoco.mj_fullM(mj, d, out)


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def test_mass_matrix_matches_mujoco(pair):
    m, mj, d = pair
    for q, qd in _states(m):
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(mj, d)
        M_mj = np.zeros((mj.nv, mj.nv))
        _full_m(mj, d, M_mj)
        assert _rel(m.mass_matrix(q), M_mj) < 1e-9


def test_bias_forces_match_mujoco(pair):
    m, mj, d = pair
    for q, qd in _states(m):
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(mj, d)
        assert _rel(m.f_cg(q, qd), -d.qfrc_bias) < 1e-9


def test_gravity_alone_matches_mujoco(pair):
    """At rest the bias is pure gravity: checks the centres of mass on their own."""
    m, mj, d = pair
    for q, _ in _states(m, 10):
        d.qpos[:], d.qvel[:] = q, 0.0
        mujoco.mj_forward(mj, d)
        assert _rel(m.f_cg(q, np.zeros(m.n)), -d.qfrc_bias) < 1e-9
