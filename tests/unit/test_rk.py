"""The Runge-Kutta tableaux of multiple_shooting (climbopt_plugins.transcriptions.rk): order
conditions, stage order, Radau IIA's and Gauss-Legendre's structure, stability functions, and
the observed order of convergence on a linear test equation, stepped with numpy from the tableaux
and through the transcription's own step functions (on a minimal stand-in context)."""

from __future__ import annotations

import math
from itertools import product
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest
from climbopt_plugins.transcriptions import rk

IMPLICIT_ORDERS = range(1, 10)  # multiple_shooting allows order 1-9 (irk)
EXPLICIT_ORDERS = range(1, 5)


def _tableau(kind, order):
    return rk.implicit_tableau(order) if kind == "irk" else rk.explicit_tableau(order)


ALL = [("irk", p) for p in IMPLICIT_ORDERS] + [("erk", p) for p in EXPLICIT_ORDERS]
IDS = [f"{k}{p}" for k, p in ALL]


def _stability(tab, z):
    """R(z) = 1 + z b^T (I - z A)^-1 1: one step of y' = lambda y with z = h lambda."""
    s = tab.stages
    return 1 + z * tab.b @ np.linalg.solve(np.eye(s) - z * tab.A, np.ones(s))


# -- the tableaux ----------------------------------------------------------------------------
@pytest.mark.parametrize("kind,order", ALL, ids=IDS)
def test_quadrature_order_and_row_sums(kind, order):
    tab = _tableau(kind, order)
    assert tab.A.shape == (tab.stages, tab.stages) and tab.b.shape == tab.c.shape == (tab.stages,)
    assert tab.implicit == (kind == "irk")
    np.testing.assert_allclose(tab.A.sum(axis=1), tab.c, rtol=0, atol=1e-13)  # c = A 1
    assert tab.b.sum() == pytest.approx(1.0, abs=1e-13)
    for k in range(1, order + 1):  # B(p): b . c^(k-1) = 1/k
        assert tab.b @ tab.c ** (k - 1) == pytest.approx(1 / k, abs=1e-13), k


def _trees(tab):
    """The elementary weights of every rooted tree of order <= 4 against 1/gamma."""
    A, b, c = tab.A, tab.b, tab.c
    return {1: [(b.sum(), 1.0)],
            2: [(b @ c, 1 / 2)],
            3: [(b @ c**2, 1 / 3), (b @ A @ c, 1 / 6)],
            4: [(b @ c**3, 1 / 4), (b @ (c * (A @ c)), 1 / 8), (b @ A @ c**2, 1 / 12),
                (b @ A @ A @ c, 1 / 24)]}


@pytest.mark.parametrize("kind,order", ALL, ids=IDS)
def test_every_tree_up_to_order_four(kind, order):
    tab = _tableau(kind, order)
    for k, trees in _trees(tab).items():
        for phi, gamma_inv in trees:
            if k <= order:
                assert phi == pytest.approx(gamma_inv, abs=1e-13), (k, phi)
    if order < 4:  # the order is not higher than claimed: some tree of order + 1 fails
        assert any(abs(phi - g) > 1e-6 for phi, g in _trees(tab)[order + 1])


@pytest.mark.parametrize("order", IMPLICIT_ORDERS)
def test_implicit_order_is_exact_and_stage_order(order):
    """Radau IIA (s stages): B(2s-1), C(s), D(s-1); Gauss-Legendre: B(2s), C(s), D(s); and the
    quadrature is not exact one degree higher."""
    tab = rk.implicit_tableau(order)
    A, b, c, s = tab.A, tab.b, tab.c, tab.stages
    radau = order % 2 == 1
    assert s == ((order + 1) // 2 if radau else order // 2)
    assert ("Radau IIA" if radau else "Gauss-Legendre") in tab.name
    assert abs(b @ c**order - 1 / (order + 1)) > 1e-8
    for k in range(1, s + 1):  # C(s): the stage order is s
        np.testing.assert_allclose(A @ c ** (k - 1), c**k / k, rtol=0, atol=1e-13)
    for k in range(1, (s - 1 if radau else s) + 1):  # D(s-1) / D(s)
        np.testing.assert_allclose((b * c ** (k - 1)) @ A, b * (1 - c**k) / k, rtol=0,
                                   atol=1e-13)
    assert np.all(np.diff(c) > 0) and np.all(b > 0)  # distinct abscissae, positive weights
    assert 0 < c[0] and c[-1] <= 1 + 1e-15


@pytest.mark.parametrize("order", [p for p in IMPLICIT_ORDERS if p % 2])
def test_radau_iia_is_stiffly_accurate(order):
    tab = rk.implicit_tableau(order)
    assert tab.c[-1] == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(tab.A[-1], tab.b, rtol=0, atol=1e-13)  # last row is b
    # the abscissae are the roots of P_s - P_(s-1) (Legendre on [0, 1]): right Radau points
    s = tab.stages
    x = 2 * tab.c - 1
    poly = np.polynomial.legendre.Legendre.basis(s) - np.polynomial.legendre.Legendre.basis(s - 1)
    np.testing.assert_allclose(poly(x), 0, atol=1e-12)


@pytest.mark.parametrize("order", [p for p in IMPLICIT_ORDERS if p % 2 == 0])
def test_gauss_legendre_is_symmetric(order):
    tab = rk.implicit_tableau(order)
    A, b, c, s = tab.A, tab.b, tab.c, tab.stages
    np.testing.assert_allclose(c + c[::-1], 1.0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(b, b[::-1], rtol=0, atol=1e-14)
    np.testing.assert_allclose(A + A[::-1, ::-1], np.tile(b, (s, 1)), rtol=0, atol=1e-13)
    np.testing.assert_allclose(np.polynomial.legendre.Legendre.basis(s)(2 * c - 1), 0,
                               atol=1e-12)


def test_known_small_tableaux():
    r3 = math.sqrt(3)
    cases = {1: ([[1.0]], [1.0], [1.0]),  # implicit Euler
             2: ([[0.5]], [1.0], [0.5]),  # implicit midpoint
             3: ([[5 / 12, -1 / 12], [3 / 4, 1 / 4]], [3 / 4, 1 / 4], [1 / 3, 1.0]),
             4: ([[1 / 4, 1 / 4 - r3 / 6], [1 / 4 + r3 / 6, 1 / 4]], [0.5, 0.5],
                 [0.5 - r3 / 6, 0.5 + r3 / 6])}
    for order, (A, b, c) in cases.items():
        tab = rk.implicit_tableau(order)
        np.testing.assert_allclose(tab.A, A, atol=1e-14, err_msg=str(order))
        np.testing.assert_allclose(tab.b, b, atol=1e-14, err_msg=str(order))
        np.testing.assert_allclose(tab.c, c, atol=1e-14, err_msg=str(order))
    rk4 = rk.explicit_tableau(4)
    np.testing.assert_array_equal(rk4.b, [1 / 6, 1 / 3, 1 / 3, 1 / 6])
    np.testing.assert_array_equal(rk4.c, [0, 0.5, 0.5, 1])


@pytest.mark.parametrize("order", EXPLICIT_ORDERS)
def test_explicit_tableaux_are_strictly_lower_triangular(order):
    tab = rk.explicit_tableau(order)
    assert not tab.implicit and tab.stages == order
    np.testing.assert_array_equal(np.triu(tab.A), 0.0)
    assert tab.c[0] == 0.0


def test_orders_out_of_range_are_refused():
    for bad in (0, -1):
        with pytest.raises(ValueError, match="order"):
            rk.implicit_tableau(bad)
    for bad in (0, 5):
        with pytest.raises(ValueError, match="1-4"):
            rk.explicit_tableau(bad)


# -- stability -------------------------------------------------------------------------------
@pytest.mark.parametrize("order", EXPLICIT_ORDERS)
def test_explicit_stability_function_is_the_taylor_polynomial(order):
    """With s = p <= 4 stages, R(z) = sum_k<=p z^k / k!."""
    tab = rk.explicit_tableau(order)
    for z in (-2.5, -0.3, 0.7, 1j, -1 + 2j):
        taylor = sum(z**k / math.factorial(k) for k in range(order + 1))
        assert _stability(tab, z) == pytest.approx(taylor, rel=1e-13, abs=1e-13)
    assert abs(_stability(tab, -10.0)) > 1  # explicit: not A-stable


@pytest.mark.parametrize("order", IMPLICIT_ORDERS)
def test_implicit_schemes_are_a_stable(order):
    tab = rk.implicit_tableau(order)
    rng = np.random.default_rng(order)
    for z in [-(10.0 ** rng.uniform(-3, 4)) + 1j * rng.normal(0, 10.0 ** rng.uniform(-2, 3))
              for _ in range(300)]:
        assert abs(_stability(tab, z)) <= 1 + 1e-12, z
    for y in (1e-2, 0.5, 3.0, 40.0, 1e3):  # the imaginary axis
        mod = abs(_stability(tab, 1j * y))
        if order % 2 == 0:
            assert mod == pytest.approx(1.0, abs=1e-12)  # Gauss: symmetric, |R(iy)| = 1
        else:
            assert mod <= 1 + 1e-12


@pytest.mark.parametrize("order", IMPLICIT_ORDERS)
def test_radau_is_l_stable_and_gauss_is_not(order):
    tab = rk.implicit_tableau(order)
    far = [abs(_stability(tab, -x)) for x in (1e4, 1e6, 1e8)]
    if order % 2:  # Radau IIA: R(-inf) = 0, R(z) = O(1/z)
        assert far[-1] < 1e-7 and far[0] > far[1] > far[2]
    else:  # Gauss-Legendre: |R(-inf)| = 1
        assert far[-1] == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("kind,order", ALL, ids=IDS)
def test_stability_function_matches_exp_to_the_order(kind, order):
    """R(z) = 1 + sum_k z^(k+1) b^T A^k 1 agrees with e^z up to z^p and not at z^(p+1)."""
    tab = _tableau(kind, order)
    coeff = [1.0] + [tab.b @ np.linalg.matrix_power(tab.A, k) @ np.ones(tab.stages)
                     for k in range(order + 1)]
    for k in range(order + 1):
        assert coeff[k] == pytest.approx(1 / math.factorial(k), rel=1e-12), k
    assert abs(coeff[order + 1] * math.factorial(order + 1) - 1) > 1e-6


# -- convergence on a linear test equation --------------------------------------------------
OMEGA, GAMMA, T_END = 2.0, 0.5, 1.0  # q'' = -omega^2 q - gamma q'
L = np.array([[0.0, 1.0], [-OMEGA**2, -GAMMA]])
Y0 = np.array([1.0, -0.3])


def _exact(t):
    w, v = np.linalg.eig(L)  # distinct complex eigenvalues
    return np.real(v @ (np.exp(w * t) * np.linalg.solve(v, Y0)))


def _numpy_step(tab, h):
    """The step matrix of one RK step on y' = L y: y1 = y0 + h (b^T x I) K with
    (I - h A x L) K = (1 x L) y0."""
    s, d = tab.stages, len(Y0)
    lhs = np.eye(s * d) - h * np.kron(tab.A, L)
    K = np.linalg.solve(lhs, np.kron(np.ones((s, 1)), L))
    return np.eye(d) + h * np.kron(tab.b[None, :], np.eye(d)) @ K


def _steps_for(order):
    return 8 if order <= 6 else 2


def _observed_order(step_matrix, order):
    errs = []
    for n in (_steps_for(order), 2 * _steps_for(order)):
        P = np.linalg.matrix_power(step_matrix(T_END / n), n)
        errs.append(np.abs(P @ Y0 - _exact(T_END)).max())
    assert errs[1] > 1e-13, "the error is at round-off: take longer steps"
    return math.log2(errs[0] / errs[1])


@pytest.mark.parametrize("kind,order", ALL, ids=IDS)
def test_numpy_steps_converge_at_the_order(kind, order):
    tab = _tableau(kind, order)
    assert _observed_order(lambda h: _numpy_step(tab, h), order) == pytest.approx(order, abs=0.3)


class _Context:
    """What rk.implicit_step / rk.explicit_step read from a transcription context, for the linear
    oscillator (n = 1, no contacts): variables are CasADi symbols, every imposed residual is
    kept, and the (linear) stage equations are solved exactly afterwards."""

    n, nc = 1, 0

    def __init__(self):
        q, qd, dq, dqd, h, qdd = (ca.SX.sym(s) for s in ("q", "qd", "dq", "dqd", "h", "qdd"))
        tau, lam, p = ca.SX.sym("tau"), ca.SX.sym("lam", 0), ca.SX.sym("p")
        accel = -OMEGA**2 * q - GAMMA * qd
        self.dyn = ca.Function("dyn", [q, qd, dq, dqd, h, tau, lam, p],
                               [ca.vertcat(dq - h * qd, dqd - h * accel)])
        liftoff = ca.Function("liftoff", [q, qd, tau, qdd, lam, p], [qdd - accel])
        self.ocp = SimpleNamespace(model=SimpleNamespace(sym=SimpleNamespace(
            liftoff_residual=lambda contacts: liftoff)), contact_units=lambda *a: [])
        self.phase = SimpleNamespace(contacts=())
        self.tau, self.p, self.dyn_units = 0.0, 0.0, ["m", "m/s"]
        self.vars, self.residuals = [], []

    def apply(self, fn, *args):
        return fn(*args)

    def var(self, name, size, role):
        v = ca.SX.sym(name.replace("/", "_"), size)
        self.vars.append(v)
        return v

    def impose(self, res, size, kind, units, sub=""):
        assert res.numel() == size and kind == "dynamics"
        self.residuals.append(res)


def _step_matrix_through(step, tab, h):
    ctx = _Context()
    y0 = ca.SX.sym("y0", 2)
    (q1, qd1), stages = step(ctx, tab, (y0[0], y0[1]), h, "s", 0.0, 1.0)
    assert len(stages) == tab.stages
    assert [b for *_, b, _c in stages] == pytest.approx(list(tab.b))
    x, g = ca.vertcat(*ctx.vars), ca.vertcat(*ctx.residuals)
    assert x.numel() == g.numel()  # one equation per stage unknown
    # linear in x: x = -J^-1 g(x = 0); the step is linear in y0: its matrix is the Jacobian
    J = ca.jacobian(g, x)
    xs = -ca.solve(J, ca.substitute(g, x, ca.DM.zeros(x.numel())))
    y1 = ca.substitute(ca.vertcat(q1, qd1), x, xs)
    return np.array(ca.evalf(ca.jacobian(y1, y0)))


@pytest.mark.parametrize("kind,order", [a for a in ALL if a[1] <= 6],
                         ids=[i for a, i in zip(ALL, IDS) if a[1] <= 6])
def test_transcription_steps_match_numpy_and_converge(kind, order):
    """implicit_step (stage-value form, Radau's end at Y_s, Gauss's b^T dY) and explicit_step
    give the step of the tableau, and so converge at its order."""
    tab = _tableau(kind, order)
    step = rk.implicit_step if kind == "irk" else rk.explicit_step
    for h in (0.05, 0.3):
        np.testing.assert_allclose(_step_matrix_through(step, tab, h), _numpy_step(tab, h),
                                   rtol=1e-12, atol=1e-13)
    assert _observed_order(lambda h: _step_matrix_through(step, tab, h), order) == \
        pytest.approx(order, abs=0.3)


def test_lin_skips_zero_coefficients():
    assert rk.lin([0.0, 0.0], [1.0, 2.0]) is None
    assert rk.lin([0.0, 1.0, 2.5], [7.0, 3.0, 2.0]) == 8.0
    v = np.array([1.0, 2.0])
    assert rk.lin([1.0], [v]) is v  # a unit coefficient is not multiplied
    for a, b in product((0.0, 1.0, -2.0), repeat=2):
        got = rk.lin([a, b], [v, 2 * v])
        assert (got is None) if a == b == 0 else np.allclose(got, (a + 2 * b) * v)
