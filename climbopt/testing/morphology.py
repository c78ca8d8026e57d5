"""Morphology contracts: properties every registered morphology's derived dynamics must have.

Sign convention under test (climbopt.mechanics.model): M qdd = f_cg + u + J^T lam. Each test takes
the ``morphology_model`` fixture (climbopt.testing.fixtures), one parameter per registered
morphology.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import climbopt
from climbopt.testing._contract import contract
from climbopt.testing.fixtures import rng_for

HOOK = "climbopt_morphologies"
N_STATES = 20
H_REL = 1e-4  # relative step of the dynamics derivative check

__all__: list[str] = []  # filled at the end: the test functions


def _undamped(m):
    """The same morphology with every damping parameter (unit N m s/rad) set to 0."""
    zero = {k: 0.0 for k, p in type(m.morph).params.items() if p.unit == "N m s/rad"}
    return climbopt.morphology(m.name, **zero)


def _rng(m, salt: int) -> np.random.Generator:
    return rng_for(m.name, salt)


def _random_q(m, rng) -> np.ndarray:
    """Default pose plus noise: 2 mm on the base position, 0.2 rad on every angle."""
    q = m.default_pose().copy()
    q[:2] += rng.normal(0.0, 2e-3, 2)
    q[2:] += rng.normal(0.0, 0.2, m.n - 2)
    return q


def _random_qd(m, rng) -> np.ndarray:
    """Moderate velocities: about 0.5 m/s on x, y and 5 rad/s on every angle."""
    return np.concatenate([rng.normal(0.0, 0.5, 2), rng.normal(0.0, 5.0, m.n - 2)])


def _random_tau(m, rng) -> np.ndarray:
    return rng.normal(0.0, 0.02, len(m.actuated))


def _states(m, salt, k=N_STATES):
    rng = _rng(m, salt)
    return [(_random_q(m, rng), _random_qd(m, rng), _random_tau(m, rng)) for _ in range(k)]


def _contact_sets(m):
    """Every contact group on its own, and all contacts together."""
    sets = {g: tuple(cs) for g, cs in m.contact_groups.items()}
    sets["all"] = tuple(m.contacts)
    return sets


# -- mass matrix ---------------------------------------------------------------------------------
@contract(HOOK)
def test_mass_matrix_symmetric_positive_definite(morphology_model):
    m = morphology_model
    for q, _, _ in _states(m, 1):
        M = m.mass_matrix(q)
        assert M.shape == (m.n, m.n)
        scale = np.abs(M).max()
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14 * scale)
        eig = np.linalg.eigvalsh(0.5 * (M + M.T))
        assert eig.min() > 0, f"M not positive definite at q={q}: eigenvalues {eig}"
        np.linalg.cholesky(M)


@contract(HOOK)
def test_mass_matrix_base_block_is_total_mass(morphology_model):
    """The translational block of M is m0 I (the base coordinates translate every body)."""
    m = morphology_model
    for q, _, _ in _states(m, 2, 5):
        M = m.mass_matrix(q)
        np.testing.assert_allclose(M[:2, :2], m.total_mass * np.eye(2), rtol=0,
                                   atol=1e-12 * m.total_mass)


# -- energy --------------------------------------------------------------------------------------
@contract(HOOK)
def test_free_flight_conserves_energy(morphology_model):
    """Without damping and torque, M qdd = f_cg conserves T + V.

    The drift of T + V is normalised by the largest kinetic energy along the trajectory, not by
    T + V itself: V carries an arbitrary gravity offset (m0 g y) that would make a relative
    drift trivially small.
    """
    m = morphology_model
    mu = _undamped(m)
    rng = _rng(m, 3)
    q0, qd0 = _random_q(mu, rng), _random_qd(mu, rng)
    n = mu.n
    tau0 = np.zeros(len(mu.actuated))
    assert np.allclose(mu.generalized_forces(qd0, tau0), 0.0), "damping was not removed"

    def rhs(_t, x):
        q, qd = x[:n], x[n:]
        return np.concatenate([qd, np.linalg.solve(mu.mass_matrix(q), mu.f_cg(q, qd))])

    sol = solve_ivp(rhs, (0.0, 0.05), np.concatenate([q0, qd0]), method="DOP853",
                    rtol=1e-12, atol=1e-12, dense_output=False,
                    t_eval=np.linspace(0.0, 0.05, 51))
    assert sol.success, sol.message
    T = np.array([mu.kinetic_energy(x[:n], x[n:]) for x in sol.y.T])
    V = np.array([mu.potential_energy(x[:n]) for x in sol.y.T])
    E = T + V
    scale = T.max()
    assert scale > 0
    drift = np.abs(E - E[0]).max() / scale
    assert drift < 1e-6, f"relative energy drift {drift:.3e}"
    # the motion is not trivial: energy moved between T and V
    assert np.ptp(T) > 1e-3 * scale


@contract(HOOK)
def test_kinetic_energy_is_quadratic_form(morphology_model):
    m = morphology_model
    for q, qd, _ in _states(m, 4, 5):
        T = m.kinetic_energy(q, qd)
        assert T == pytest.approx(0.5 * qd @ m.mass_matrix(q) @ qd, rel=1e-12)


# -- contacts: eq. 8-10 --------------------------------------------------------------------------
@contract(HOOK)
def test_contact_forces_keep_constraints_eq10(morphology_model):
    """lam of eq. 10 makes the accelerations satisfy J qdd + Jdot qd = 0 (eq. 9)."""
    m = morphology_model
    for name, cs in _contact_sets(m).items():
        for q, qd, tau in _states(m, 5, 10):
            M = m.mass_matrix(q)
            J = m.contact_jacobian(q, cs)
            rhs = m.f_cg(q, qd) + m.generalized_forces(qd, tau)
            jd = m.jdot_qd(q, qd, cs)
            lam = m.contact_forces(q, qd, tau, cs)
            assert lam.shape == (len(cs),)
            qdd = np.linalg.solve(M, rhs + J.T @ lam)
            scale = np.abs(J @ np.linalg.solve(M, rhs)).max() + np.abs(jd).max()
            resid = np.abs(J @ qdd + jd).max() / scale
            assert resid < 1e-9, f"{name}: J qdd + Jdot qd = {resid:.3e} (relative)"
            # eq. 10 in closed form, independently of the KKT solve inside the model
            MiJt = np.linalg.solve(M, J.T)
            lam10 = np.linalg.solve(J @ MiJt, -J @ np.linalg.solve(M, rhs) - jd)
            np.testing.assert_allclose(lam, lam10, rtol=1e-8,
                                       atol=1e-10 * np.abs(lam10).max())
            qdd_fd, lam_fd = m.forward_dynamics(q, qd, tau, cs)
            np.testing.assert_allclose(qdd_fd, qdd, rtol=1e-8, atol=1e-10 * np.abs(qdd).max())
            np.testing.assert_allclose(lam_fd, lam, rtol=0, atol=1e-12 * np.abs(lam).max())


@contract(HOOK)
def test_forward_dynamics_without_contacts(morphology_model):
    m = morphology_model
    for q, qd, tau in _states(m, 6, 5):
        qdd, lam = m.forward_dynamics(q, qd, tau)
        assert lam.shape == (0,)
        np.testing.assert_allclose(m.mass_matrix(q) @ qdd,
                                   m.f_cg(q, qd) + m.generalized_forces(qd, tau),
                                   rtol=1e-10, atol=1e-14)


@contract(HOOK)
def test_generalized_forces_are_torque_minus_damping(morphology_model):
    """u = B tau - d qd (eq. 4-5): torques act on the actuated joints only; no damping on the
    floating base."""
    m = morphology_model
    rng = _rng(m, 7)
    qd = _random_qd(m, rng)
    tau = _random_tau(m, rng)
    u0 = m.generalized_forces(qd, np.zeros_like(tau))
    assert np.all(u0[:3] == 0.0)
    u = m.generalized_forces(qd, tau)
    expected = np.zeros(m.n)
    expected[list(m.sym.act_index)] = tau
    np.testing.assert_allclose(u - u0, expected, rtol=1e-12, atol=0)
    np.testing.assert_allclose(m.generalized_forces(np.zeros(m.n), tau), expected, rtol=1e-12)


@contract(HOOK)
def test_impact_map(morphology_model):
    """Plastic impact (eq. 14): J qd+ = 0 and kinetic energy does not increase."""
    m = morphology_model
    for name, cs in _contact_sets(m).items():
        for q, qdm, _ in _states(m, 8, 10):
            qdp = m.impact(q, qdm, cs)
            J = m.contact_jacobian(q, cs)
            scale = np.abs(J).max() * np.abs(qdm).max()
            assert np.abs(J @ qdp).max() < 1e-10 * scale, f"{name}: J qd+ != 0"
            Tm, Tp = m.kinetic_energy(q, qdm), m.kinetic_energy(q, qdp)
            assert Tp <= Tm * (1 + 1e-12), f"{name}: impact gained energy {Tm} -> {Tp}"
            # eq. 12: M (qd+ - qd-) = J^T Lam for some impulse Lam (lies in range of J^T)
            imp = m.mass_matrix(q) @ (qdp - qdm)
            Lam, *_ = np.linalg.lstsq(J.T, imp, rcond=None)
            np.testing.assert_allclose(J.T @ Lam, imp, rtol=0,
                                       atol=1e-10 * max(np.abs(imp).max(), 1e-300))
            # an already admissible velocity is left unchanged
            np.testing.assert_allclose(m.impact(q, qdp, cs), qdp, rtol=0,
                                       atol=1e-10 * np.abs(qdp).max())


# -- finite-difference checks --------------------------------------------------------------------
def _fd(fun, q, h):
    cols = []
    for i in range(len(q)):
        e = np.zeros_like(q)
        e[i] = h
        cols.append((np.asarray(fun(q + e)) - np.asarray(fun(q - e))) / (2 * h))
    return np.stack(cols, axis=-1)


@contract(HOOK)
def test_contact_jacobian_matches_finite_differences(morphology_model):
    m = morphology_model
    cs = tuple(m.contacts)
    for q, _, _ in _states(m, 9, 5):
        J = m.contact_jacobian(q, cs)
        J_fd = _fd(lambda x: m.constraint_values(x, cs), q, 1e-6)
        np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-8 * max(np.abs(J).max(), 1.0))


@contract(HOOK)
def test_jdot_qd_matches_finite_differences(morphology_model):
    """Jdot qd = d/dt (J(q)) qd along q(t) = q + t qd."""
    m = morphology_model
    cs = tuple(m.contacts)
    h = 1e-7
    for q, qd, _ in _states(m, 10, 5):
        dJ = (m.contact_jacobian(q + h * qd, cs) - m.contact_jacobian(q - h * qd, cs)) / (2 * h)
        jd = m.jdot_qd(q, qd, cs)
        np.testing.assert_allclose(jd, dJ @ qd, rtol=0, atol=1e-6 * np.abs(jd).max())


@contract(HOOK)
def test_static_f_cg_is_minus_potential_gradient(morphology_model):
    m = morphology_model
    for q, _, _ in _states(m, 11, 5):
        f = m.f_cg(q, np.zeros(m.n))
        grad = _fd(lambda x: np.atleast_1d(m.potential_energy(x)), q, 1e-6)[0]
        np.testing.assert_allclose(f, -grad, rtol=0, atol=1e-8 * np.abs(f).max())
        # gravity pulls the whole robot down: -dV/dy = -m0 g, no force along x
        assert f[0] == pytest.approx(0.0, abs=1e-15)
        assert f[1] == pytest.approx(-m.total_mass * m.params["g"], rel=1e-12)


@contract(HOOK)
def test_mass_matrix_matches_kinetic_energy_hessian(morphology_model):
    """M = d^2 T / d qd^2 (eq. A.6), by finite differences of T (T is quadratic in qd)."""
    m = morphology_model
    q, _, _ = _states(m, 12, 1)[0]
    M = m.mass_matrix(q)
    h = 1.0
    H = np.empty_like(M)
    for i in range(m.n):
        for j in range(m.n):
            ei, ej = np.eye(m.n)[i] * h, np.eye(m.n)[j] * h
            T = m.kinetic_energy
            H[i, j] = (T(q, ei + ej) - T(q, ei - ej) - T(q, -ei + ej) + T(q, -ei - ej)) / (4*h*h)
    np.testing.assert_allclose(H, M, rtol=0, atol=1e-12 * np.abs(M).max())


# -- default pose -------------------------------------------------------------------------------
@contract(HOOK)
def test_default_pose_touches_wall(morphology_model):
    m = morphology_model
    q = m.default_pose()
    assert q.shape == (m.n,)
    assert np.all(np.isfinite(q))
    assert q[0] > 0, "the robot lives at x > 0"
    xs = [c for c in m.contacts if m.sym.contact_kind[c] == "x"]
    assert xs, "a climber needs at least one wall contact"
    vals = m.constraint_values(q, xs)
    np.testing.assert_allclose(vals, 0.0, rtol=0, atol=1e-12)
    for p in m.wall_points:
        assert m.point(p, q)[0] == pytest.approx(0.0, abs=1e-12)


@contract(HOOK)
def test_joint_labels_name_coordinates(morphology_model):
    """``joint_labels`` (optional) gives words to coordinates the morphology has."""
    m = morphology_model
    for k, words in type(m.morph).joint_labels.items():
        assert k in m.coordinates, f"joint_labels names {k!r}, not a coordinate"
        assert isinstance(words, str) and words.strip(), f"joint_labels[{k!r}] has no words"


# -- the CasADi building blocks the backends replay agree with the numeric model ----------------
@contract(HOOK)
def test_symbolic_blocks_agree_with_numeric_model(morphology_model):
    """explicit_dynamics, liftoff_residual and impact_residual (CasADi, replayed by backends)
    agree with the numeric model.

    The KKT matrix of eq. 6 + 9 has a condition number of about 1e7 for the tail (inertias span
    1e-8 .. 1e-2), so two backward-stable solvers (CasADi's symbolic QR, numpy's LU) may differ
    by cond * eps ~ 1e-9 relative: the solutions are compared to a tolerance scaled by the
    condition number, and the residuals of eq. 6 + 9 are checked tightly.
    """
    m = morphology_model
    p = m._p
    eps = np.finfo(float).eps
    for name, cs in _contact_sets(m).items():
        xdot = m.sym.explicit_dynamics(cs)
        lift = m.sym.liftoff_residual(cs)
        imp = m.sym.impact_residual(cs)
        for q, qd, tau in _states(m, 13, 3):
            M, J = m.mass_matrix(q), m.contact_jacobian(q, cs)
            K = np.block([[M, -J.T], [J, np.zeros((len(cs), len(cs)))]])
            tol = 100 * eps * np.linalg.cond(K)
            qdd, lam = m.forward_dynamics(q, qd, tau, cs)
            xd, lam_s = (np.asarray(v).ravel() for v in xdot(q, qd, tau, p))
            np.testing.assert_allclose(xd[: m.n], qd, rtol=0, atol=0)
            np.testing.assert_allclose(xd[m.n:], qdd, rtol=0, atol=tol * np.abs(qdd).max())
            np.testing.assert_allclose(lam_s, lam, rtol=0, atol=tol * np.abs(lam).max())
            # both solutions satisfy eq. 6 + 9 to round-off (backward error)
            fscale = np.abs(M).max() * np.abs(qdd).max()
            for qdd_, lam_ in ((qdd, lam), (xd[m.n:], lam_s)):
                r = np.asarray(lift(q, qd, tau, qdd_, lam_, p)).ravel()
                assert np.abs(r[: m.n]).max() < 1e-12 * fscale, name
                jscale = np.abs(J).max() * np.abs(qdd).max()
                assert np.abs(r[m.n:]).max() < 1e-12 * jscale, name
            qdp = m.impact(q, qd, cs)
            Lam = np.linalg.lstsq(J.T, M @ (qdp - qd), rcond=None)[0]
            r = np.asarray(imp(q, qd, qdp, Lam, p)).ravel()
            assert np.abs(r).max() < 1e-10 * np.abs(M @ qd).max(), name


@contract(HOOK)
def test_f_cg_matches_euler_lagrange_by_finite_differences(morphology_model):
    """f_cg = dT/dq - dV/dq - (d/dt M(q)) qd (eq. A.7 at qdd = 0), every term by central
    differences of the numeric T, V and M: checks the Coriolis and centrifugal terms too."""
    m = morphology_model
    h = 1e-6
    for q, qd, _ in _states(m, 14, 5):
        dT = _fd(lambda x, qd=qd: np.atleast_1d(m.kinetic_energy(x, qd)), q, h)[0]
        dV = _fd(lambda x: np.atleast_1d(m.potential_energy(x)), q, h)[0]
        dM = (m.mass_matrix(q + h * qd) - m.mass_matrix(q - h * qd)) / (2 * h)
        expected = dT - dV - dM @ qd
        f = m.f_cg(q, qd)
        np.testing.assert_allclose(f, expected, rtol=0, atol=1e-6 * np.abs(f).max())


@contract(HOOK)
def test_dynamics_derivatives_match_finite_differences(morphology_model):
    """The derivatives the solver uses (CasADi AD of the contact dynamics of eq. 10, in flight
    and with every contact set) agree with central differences of the same function."""
    import casadi as ca

    m = morphology_model
    sym, n, na = m.sym, m.n, len(m.actuated)
    sets = {"flight": (), **_contact_sets(m)}
    for name, cs in sets.items():
        f = sym.explicit_dynamics(cs)
        z = ca.SX.sym("z", 2 * n + na)
        xdot = ca.vertcat(*f(z[:n], z[n:2 * n], z[2 * n:], m._p))
        fz = ca.Function("fz", [z], [xdot])
        jz = ca.Function("jz", [z], [ca.jacobian(xdot, z)])
        for q, qd, tau in _states(m, 15, 3):
            z0 = np.concatenate([q, qd, tau])
            J = np.asarray(jz(z0))
            h = H_REL * np.maximum(np.abs(z0), 1e-2)
            J_fd = np.empty_like(J)
            for i in range(z0.size):
                e = np.zeros_like(z0)
                e[i] = h[i]
                J_fd[:, i] = (np.asarray(fz(z0 + e)).ravel()
                              - np.asarray(fz(z0 - e)).ravel()) / (2 * h[i])
            scale = np.abs(J).max(axis=1, keepdims=True) + 1e-300
            err = np.abs(J - J_fd) / scale
            assert err.max() < 1e-4, f"{name}: AD vs FD relative error {err.max():.2e}"


__all__ += [k for k in list(globals()) if k.startswith("test_")]
