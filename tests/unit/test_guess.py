"""The named initial guesses (climbopt.nlp.guess: default, hold, linear) at the path level: the
pose at the start and end of the stride, the smooth step's zero end velocities, linear's constant
velocity, hold's phase-wise holds, velocities consistent with the path, equal steps.

Everything goes through ``_guess`` below (apply_guess on a small stage structure
and a stand-in backend): when the guess module's entry point changes, adapt that one function."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from climbopt.nlp.guess import STRATEGIES, apply_guess
from climbopt.nlp.stages import PhaseBlock, StageStructure

Q0 = np.array([0.015, 0.0, 0.0, -0.4, 1.1, 0.9])  # start pose (x, y, phi, joints)
DY = 0.066
Q1 = Q0 + np.array([0.0, DY, 0, 0, 0, 0])  # the climb: the body rises by dy, joints as before
DT = 13.75  # stride time, in the NLP's time unit
STANCE_FLIGHT_STANCE = [("push", ("foot_x", "foot_y", "tail_x"), 4), ("flight", (), 6),
                        ("landing", ("foot_x", "foot_y", "tail_x"), 5)]
TAILOFF = [("push", ("foot_x", "foot_y", "tail_x"), 3), ("tailoff", ("foot_x", "foot_y"), 2),
           ("flight", (), 4), ("landing", ("foot_x", "foot_y", "tail_x"), 3)]
INTERIOR = (0.1127, 0.5, 0.8873)  # collocation-like points inside a segment


def _guess(strategy, phases, q0=Q0, q1=Q1, dt=DT):
    """{(kind, phase index, fraction of the phase): value} for every q, qd, h, tau role of a
    mesh with each phase's nodes (k / segments) and three interior points per segment."""
    ocp = SimpleNamespace(phases=[SimpleNamespace(name=n, contacts=c, segments=s)
                                  for n, c, s in phases],
                          q_start=np.array(q0), q_end=np.array(q1), dt=dt,
                          qi=lambda q: np.asarray(q, float), qdi=lambda qd: np.asarray(qd, float),
                          step_guess=lambda ph: dt / sum(s for *_, s in phases))  # none held
    st = StageStructure(ocp)
    roles = []
    for iph, (_, _, segs) in enumerate(phases):
        fracs = sorted({k / segs for k in range(segs + 1)}
                       | {(k + c) / segs for k in range(segs) for c in INTERIOR})
        roles += [("q", iph, f) for f in fracs] + [("qd", iph, f) for f in fracs]
        roles += [(kind, iph, k / segs) for k in range(segs) for kind in ("h", "tau")]
        st.phases.append(PhaseBlock(iph, ocp.phases[iph], None, tau=[None] * segs))
    for i, (kind, iph, frac) in enumerate(roles):
        st.add_variable(f"v{i}", i, 1, kind, iph, frac, None)
    values = {}

    class Backend:
        def set_initial(self, var, value):
            values[roles[var]] = np.array(value, float)

    apply_guess(strategy, st, Backend())
    return values


def _path(values, kind, phases):
    """[(global stride fraction s, value)] of one kind along the stride, in order."""
    total = sum(s for *_, s in phases)
    before = np.cumsum([0] + [s for *_, s in phases])
    out = [((before[iph] + f * phases[iph][2]) / total, v)
           for (k, iph, f), v in values.items() if k == kind]
    return sorted(out, key=lambda sv: sv[0])


def _at(values, kind, iph, frac):
    return values[(kind, iph, frac)]


def test_the_strategies_are_named():
    assert {"default", "hold", "linear"} <= set(STRATEGIES)


@pytest.mark.parametrize("phases", [STANCE_FLIGHT_STANCE, TAILOFF], ids=["sfs", "tailoff"])
@pytest.mark.parametrize("strategy", ["default", "hold", "linear"])
def test_start_and_final_pose_and_every_role(strategy, phases):
    g = _guess(strategy, phases)
    last = len(phases) - 1
    np.testing.assert_allclose(_at(g, "q", 0, 0.0), Q0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(_at(g, "q", last, 1.0), Q1, rtol=0, atol=1e-15)
    assert all(v.shape == (6,) and np.all(np.isfinite(v)) for (k, *_), v in g.items()
               if k in ("q", "qd"))
    assert {k for k, *_ in g} >= {"q", "qd", "h"}  # every state and step gets a value
    for (k, *_), v in g.items():
        if k == "tau":  # torques (when set at all) start at zero
            np.testing.assert_array_equal(v, 0.0)
    # joints and the sideways coordinates are held: only y moves
    for kind in ("q", "qd"):
        for _s, v in _path(g, kind, phases):
            ref = Q0 if kind == "q" else np.zeros(6)
            np.testing.assert_allclose(np.delete(v, 1), np.delete(ref, 1), rtol=0, atol=1e-15)
    # the poses join at every phase boundary
    for iph in range(last):
        np.testing.assert_allclose(_at(g, "q", iph, 1.0), _at(g, "q", iph + 1, 0.0), atol=1e-15)
    assert _guess(strategy, phases).keys() == g.keys()
    for key, v in _guess(strategy, phases).items():  # deterministic
        np.testing.assert_array_equal(v, g[key])


@pytest.mark.parametrize("strategy", ["default", "hold", "linear"])
def test_equal_steps_fill_the_stride(strategy):
    g = _guess(strategy, STANCE_FLIGHT_STANCE)
    hs = [float(v) for (k, *_), v in g.items() if k == "h"]
    total = sum(s for *_, s in STANCE_FLIGHT_STANCE)
    assert len(hs) == total
    np.testing.assert_allclose(hs, DT / total, rtol=1e-15)


def test_default_is_the_smooth_step_at_rest_at_both_ends():
    phases = STANCE_FLIGHT_STANCE
    g = _guess("default", phases)
    last = len(phases) - 1
    np.testing.assert_allclose(_at(g, "qd", 0, 0.0), 0.0, atol=1e-15)
    np.testing.assert_allclose(_at(g, "qd", last, 1.0), 0.0, atol=1e-15)
    ys = _path(g, "q", phases)
    for s, v in ys:  # 3 s^2 - 2 s^3 of the stride fraction (equal steps: s = t / dt)
        assert v[1] == pytest.approx(Q0[1] + DY * (3 * s**2 - 2 * s**3), abs=1e-15)
    assert all(b[1][1] >= a[1][1] for a, b in zip(ys, ys[1:]))  # never moves down
    vs = _path(g, "qd", phases)
    assert max(v[1] for _, v in vs) == pytest.approx(1.5 * DY / DT, rel=1e-2)  # at s = 1/2
    assert all(v[1] >= 0 for _, v in vs)


@pytest.mark.parametrize("strategy", ["default", "linear"])
def test_velocities_are_the_time_derivative_of_the_path(strategy):
    """Central differences of q over t = s dt (the steps are equal) give qd."""
    phases = STANCE_FLIGHT_STANCE
    g = _guess(strategy, phases)
    q, qd = _path(g, "q", phases), _path(g, "qd", phases)
    assert [s for s, _ in q] == [s for s, _ in qd]
    s, first = np.unique([s for s, _ in q], return_index=True)  # phase ends appear twice
    y = np.array([q[i][1][1] for i in first])
    fd = np.gradient(y, s * DT)  # second order in the (uneven) spacing
    np.testing.assert_allclose(fd[1:-1], [qd[i][1][1] for i in first][1:-1], rtol=0,
                               atol=2e-2 * DY / DT)


def test_linear_moves_at_constant_speed():
    phases = TAILOFF
    g = _guess("linear", phases)
    for s, v in _path(g, "q", phases):
        np.testing.assert_allclose(v, Q0 + s * (Q1 - Q0), rtol=0, atol=1e-15)
    for _s, v in _path(g, "qd", phases):
        np.testing.assert_allclose(v, (Q1 - Q0) / DT, rtol=1e-14)


@pytest.mark.parametrize("phases", [STANCE_FLIGHT_STANCE, TAILOFF], ids=["sfs", "tailoff"])
def test_hold_holds_the_stances_and_moves_in_flight(phases):
    g = _guess("hold", phases)
    flight = [i for i, (_, c, _) in enumerate(phases) if not c]
    assert len(flight) == 1
    f = flight[0]
    total = sum(s for *_, s in phases)
    t_flight = DT * phases[f][2] / total
    for (kind, iph, frac), v in g.items():
        if kind not in ("q", "qd"):
            continue
        if iph < f:  # every stance before the flight holds the start pose, at rest
            want = Q0 if kind == "q" else np.zeros(6)
        elif iph > f:  # the landing holds the final pose
            want = Q1 if kind == "q" else np.zeros(6)
        else:  # the flight: straight from the start to the final pose in the flight's time
            want = Q0 + frac * (Q1 - Q0) if kind == "q" else (Q1 - Q0) / t_flight
        np.testing.assert_allclose(v, want, rtol=1e-14, atol=1e-15, err_msg=str((kind, iph,
                                                                                 frac)))


def test_a_different_climb_moves_every_coordinate_that_differs():
    """Nothing is special about y: a final pose that differs in x and a joint is reached too."""
    q1 = Q0 + np.array([0.002, 0.04, 0.0, 0.3, 0.0, -0.2])
    for strategy in ("default", "hold", "linear"):
        g = _guess(strategy, STANCE_FLIGHT_STANCE, q1=q1)
        np.testing.assert_allclose(_at(g, "q", 2, 1.0), q1, rtol=0, atol=1e-15)
        np.testing.assert_allclose(_at(g, "q", 0, 0.0), Q0, rtol=0, atol=1e-15)
