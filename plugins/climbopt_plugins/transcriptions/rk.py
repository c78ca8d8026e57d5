"""Runge-Kutta schemes written once against the backend verbs (used by multiple_shooting).

- Implicit: collocation Runge-Kutta methods of any order, from CasADi's collocation points:
  odd order 2s-1 -> Radau IIA with s stages (L-stable, the stiff default), even order 2s ->
  Gauss-Legendre with s stages (A-stable). Butcher A_ij = int_0^c_i l_j, b_j = int_0^1 l_j over
  the Lagrange basis l_j of the stage abscissae c. The stages are written in stage-value form:
  the stage states Y_j are NLP variables, the scaled stage derivatives are
  dY = A^-1 (Y - y0) and the step ends at y0 + b^T dY; each stage imposes the implicit dynamics
  (climbopt.mechanics.derive.SymbolicModel.dynamics_residual) with its contact forces as unknowns.
- Explicit: classical tableaux of order 1-4 (Euler, midpoint, Kutta 3, RK4) on the explicit
  dynamics of eq. 10 (KKT system solved symbolically); stable here only with substeps below
  about 0.2 ms (docs/paper.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Tableau:
    name: str
    A: np.ndarray
    b: np.ndarray
    c: np.ndarray
    implicit: bool

    @property
    def stages(self) -> int:
        return len(self.b)


@cache
def implicit_tableau(order: int) -> Tableau:
    """Radau IIA (odd order) or Gauss-Legendre (even order)."""
    if order < 1:
        raise ValueError("order must be >= 1")
    if order % 2:
        s, kind, name = (order + 1) // 2, "radau", f"Radau IIA, {(order + 1) // 2} stages"
    else:
        s, kind, name = order // 2, "legendre", f"Gauss-Legendre, {order // 2} stages"
    c = np.array([float(t) for t in ca.collocation_points(s, kind)])
    A = np.zeros((s, s))
    b = np.zeros(s)
    for j in range(s):
        others = [c[m] for m in range(s) if m != j]
        poly = np.poly1d([1.0])
        for cm in others:
            poly = poly * np.poly1d([1.0, -cm]) / (c[j] - cm)
        integ = poly.integ()
        b[j] = integ(1.0) - integ(0.0)
        for i in range(s):
            A[i, j] = integ(c[i]) - integ(0.0)
    return Tableau(name, A, b, c, True)


_EXPLICIT = {
    1: ("explicit Euler", [[0.0]], [1.0], [0.0]),
    2: ("explicit midpoint", [[0.0, 0.0], [0.5, 0.0]], [0.0, 1.0], [0.0, 0.5]),
    3: ("Kutta 3", [[0, 0, 0], [0.5, 0, 0], [-1.0, 2.0, 0]], [1 / 6, 2 / 3, 1 / 6],
        [0.0, 0.5, 1.0]),
    4: ("classical RK4", [[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]],
        [1 / 6, 1 / 3, 1 / 3, 1 / 6], [0.0, 0.5, 0.5, 1.0]),
}


def explicit_tableau(order: int) -> Tableau:
    if order not in _EXPLICIT:
        raise ValueError(f"explicit Runge-Kutta orders are 1-4; got {order}")
    name, A, b, c = _EXPLICIT[order]
    return Tableau(name, np.array(A, float), np.array(b, float), np.array(c, float), False)


def lin(coeffs, vecs):
    """sum_k coeffs[k] * vecs[k] on backend vectors, skipping zero coefficients."""
    out = None
    for a, v in zip(coeffs, vecs):
        a = float(a)
        if a == 0.0:
            continue
        term = v if a == 1.0 else a * v
        out = term if out is None else out + term
    return out


def implicit_step(ctx, tab: Tableau, y0, h_sub, label: str, frac0: float, dfrac: float):
    """One implicit RK step from (q0, qd0) = y0 over h_sub (internal units).

    Returns the end state and the stages [(Q_j, QD_j, lam_j, b_j, c_j)]."""
    q0, qd0 = y0
    n, nc, s = ctx.n, ctx.nc, tab.stages
    Ainv = np.linalg.inv(tab.A)
    Q, QD, LAM = [], [], []
    for j in range(s):
        fr = frac0 + dfrac * float(tab.c[j])
        Q.append(ctx.var(f"{label}/s{j + 1}/q", n, ("q", fr)))
        QD.append(ctx.var(f"{label}/s{j + 1}/qd", n, ("qd", fr)))
        LAM.append(ctx.var(f"{label}/s{j + 1}/lam", nc, ("lam", fr)) if nc else np.zeros(0))
    dQ = [lin(Ainv[j], [Q[m] - q0 for m in range(s)]) for j in range(s)]
    dQD = [lin(Ainv[j], [QD[m] - qd0 for m in range(s)]) for j in range(s)]
    stages = []
    for j in range(s):
        res = ctx.apply(ctx.dyn, Q[j], QD[j], dQ[j], dQD[j], h_sub, ctx.tau, LAM[j], ctx.p)
        ctx.impose(res, 2 * n + nc, "dynamics", ctx.dyn_units, sub=f"/{label}/{j + 1}")
        stages.append((Q[j], QD[j], LAM[j] if nc else None, float(tab.b[j]), float(tab.c[j])))
    # end of the step: y0 + b^T dY (for Radau IIA, whose last abscissa is 1, exactly Y_s)
    if abs(tab.c[-1] - 1.0) < 1e-14 and np.allclose(tab.A[-1], tab.b):
        return (Q[-1], QD[-1]), stages
    w = tab.b @ Ainv  # weights on (Y_m - y0)
    q1 = q0 + lin(w, [Q[m] - q0 for m in range(s)])
    qd1 = qd0 + lin(w, [QD[m] - qd0 for m in range(s)])
    return (q1, qd1), stages


def explicit_step(ctx, tab: Tableau, y0, h_sub, label: str = "erk", frac0: float = 0.0,
                  dfrac: float = 0.0):
    """One explicit RK step on xdot = [qd; qdd] of eq. 10; h_sub in internal units.

    The stage states follow explicitly from the step's start; each stage's accelerations and
    contact forces are NLP variables held by the contact dynamics (eq. 6 + 9, the residual
    ``liftoff_residual``), so that the NLP never holds the symbolic solve of the KKT system,
    whose expression (and Hessian) grows too large at the substeps an explicit scheme needs here.
    Returns the end state and the stages [(Q_j, QD_j, lam_j, b_j, c_j)]."""
    q0, qd0 = y0
    n, nc = ctx.n, ctx.nc
    res_fn = ctx.ocp.model.sym.liftoff_residual(tuple(ctx.phase.contacts))
    units = (["N"] * 2 + ["N m"] * (n - 2)
             + ctx.ocp.contact_units(tuple(ctx.phase.contacts), "rate"))
    Kq, Kqd, stages = [], [], []
    for j in range(tab.stages):
        if j == 0:
            Qj, QDj = q0, qd0
        else:
            dq = lin(tab.A[j, :j], Kq)
            dqd = lin(tab.A[j, :j], Kqd)
            Qj = q0 if dq is None else q0 + h_sub * dq
            QDj = qd0 if dqd is None else qd0 + h_sub * dqd
        fr = frac0 + dfrac * float(tab.c[j])
        qdd = ctx.var(f"{label}/s{j + 1}/qdd", n, ("qdd", fr))
        lam = ctx.var(f"{label}/s{j + 1}/lam", nc, ("lam", fr)) if nc else np.zeros(0)
        res = ctx.apply(res_fn, Qj, QDj, ctx.tau, qdd, lam, ctx.p)
        ctx.impose(res, n + nc, "dynamics", units, sub=f"/{label}/{j + 1}")
        Kq.append(QDj)
        Kqd.append(qdd)
        stages.append((Qj, QDj, lam if nc else None, float(tab.b[j]), float(tab.c[j])))
    q1 = q0 + h_sub * lin(tab.b, Kq)
    qd1 = qd0 + h_sub * lin(tab.b, Kqd)
    return (q1, qd1), stages
