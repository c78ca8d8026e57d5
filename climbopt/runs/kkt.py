"""The solution's parametric sensitivity dx*/dp from the KKT system, for the CoT's derivative
under an objective that is not the CoT (docs/design.md, "Sensitivities in every run").

At an optimum x* with multipliers lam (L = f + lam_g^T g, lam > 0 on an upper bound), with
the active set fixed (the rows A: equalities and inequalities whose multiplier is not ~0;
the variables B at an active bound, F the others), differentiating the KKT conditions in a
parameter p gives (Fiacco 1976, Theorem 2.1)

    [ H_FF  J_AF^T ] [ dx_F   ]     [ d/dp grad_x L |_F + H_FB dx_B       ]
    [ J_AF  0      ] [ dlam_A ] = - [ d/dp (g - b)  |_A + J_AB dx_B       ],   dx_B = d b_x/dp

with H the Hessian of L, J the Jacobian of g, b the active bounds; the partial derivatives
d/dp at the fixed (x*, lam) are central differences over NLPs rebuilt at p +- h, as for
dJ*/dp (:mod:`climbopt.runs.sensitivity`). Then for any expression c(x; p) of the NLP,
dc*/dp = d/dp c |_x* + grad_x c . dx/dp: the CoT's derivative under eq. 19's objective.
The matrix is factorised once per optimum.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from climbopt.nlp.objective_context import ObjectiveContext

#: a multiplier above this fraction of the largest (floor 1) marks its row or bound active
ACTIVE = 1e-6


def cot_expression(problem) -> Any:
    """The CoT of eq. 15 as an expression of ``problem``'s NLP: W / (m0 g dy), the work
    counted as the objective counts it (eq. 16-17's slacks)."""
    ctx = ObjectiveContext(problem.structure, problem.backend)
    positive = problem.objective.work_counting() == "positive"
    return ctx.work(positive=positive) / (ctx.m0 * ctx.g * ctx.dy)


def parts_at(problem, x, lam_g, second: bool = False) -> dict[str, Any]:
    """``problem``'s KKT parts at (x, lam_g), with the CoT's value and gradient."""
    return problem.backend.kkt_parts(x, lam_g, cot_expression(problem), second)


def _active_bound(lb, ub, lam):
    return np.where(lam > 0, ub, lb)


def active_set(parts: dict[str, Any], lam_x, lam_g) -> tuple[np.ndarray, np.ndarray]:
    """(A, B): the active rows (equalities, and inequalities whose multiplier exceeds ACTIVE of
    the largest) and the variables held at a bound, of KKT ``parts`` at these multipliers."""
    lam_x, lam_g = np.asarray(lam_x, float), np.asarray(lam_g, float)
    scale = ACTIVE * max(1.0, np.abs(lam_g).max(initial=0.0), np.abs(lam_x).max(initial=0.0))
    bg = _active_bound(parts["lbg"], parts["ubg"], lam_g)
    A = ((parts["lbg"] == parts["ubg"]) | (np.abs(lam_g) > scale)) & np.isfinite(bg)
    bx = _active_bound(parts["lbx"], parts["ubx"], lam_x)
    B = ((parts["lbx"] == parts["ubx"]) | (np.abs(lam_x) > scale)) & np.isfinite(bx)
    return A, B


@dataclass
class KKT:
    """The factorised KKT matrix of one optimum and its active set."""

    base: dict[str, Any]
    lam_x: np.ndarray
    lam_g: np.ndarray
    A: np.ndarray
    B: np.ndarray
    lu: Any
    HFB: Any  # H's free-by-bound block, J's active-by-bound block (the right sides' terms)
    JAB: Any

    @classmethod
    def at(cls, problem, x, lam_x, lam_g) -> KKT:
        base = parts_at(problem, x, lam_g, second=True)
        lam_x, lam_g = np.asarray(lam_x, float), np.asarray(lam_g, float)
        A, B = active_set(base, lam_x, lam_g)
        F = ~B
        H, J = base["H"].tocsr(), base["J"].tocsr()
        HFF, JAF = H[F][:, F], J[A][:, F]
        K = sp.bmat([[HFF, JAF.T], [JAF, None]], format="csc")
        return cls(base, lam_x, lam_g, A, B, spla.splu(K), H[F][:, B], J[A][:, B])

    def _residual(self, parts) -> np.ndarray:
        """g - b at the fixed point, with the side each base multiplier made active."""
        return parts["g"] - _active_bound(parts["lbg"], parts["ubg"], self.lam_g)

    def dx(self, up: dict[str, Any], down: dict[str, Any], h: float) -> np.ndarray:
        """dx*/dp from the parts of the NLPs rebuilt at p + h and p - h (``down`` may be the
        base parts for a forward difference, ``h`` then the step)."""
        A, B, F, base = self.A, self.B, ~self.B, self.base
        width = 2 * h if down is not self.base else h
        d_grad = (up["grad_lag"] - down["grad_lag"]) / width
        d_res = (self._residual(up) - self._residual(down)) / width
        lam = self.lam_x[B]
        dxB = (_active_bound(up["lbx"][B], up["ubx"][B], lam)
               - _active_bound(down["lbx"][B], down["ubx"][B], lam)) / width
        rhs = -np.concatenate([d_grad[F] + self.HFB @ dxB, d_res[A] + self.JAB @ dxB])
        sol = self.lu.solve(rhs)
        out = np.zeros(base["grad_lag"].size)
        out[F], out[B] = sol[:int(F.sum())], dxB
        return out

    def dcot(self, up: dict[str, Any], down: dict[str, Any], h: float) -> float:
        """dCoT*/dp: the CoT's partial derivative plus its gradient along dx*/dp."""
        width = 2 * h if down is not self.base else h
        return float((up["expr"] - down["expr"]) / width
                     + self.base["grad_expr"] @ self.dx(up, down, h))
