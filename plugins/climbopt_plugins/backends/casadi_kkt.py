"""The casadi backend's KKT parts at a point (Backend.kkt_parts): what the core's parametric
sensitivity of the solution, dx*/dp (:mod:`climbopt.runs.kkt`), needs of the NLP as declared.

L(x, lam_g) = f(x) + lam_g^T g(x) (CasADi's and IPOPT's sign: lam > 0 on an upper bound);
its gradient in x, the constraint values g, the bounds, and optionally the Hessian of L and the
Jacobian of g (scipy sparse), and the value and gradient of one more expression of x (the CoT
under an objective that is not the CoT).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp


def _np(v) -> np.ndarray:
    return np.asarray(ca.DM(v).full(), float).ravel()


def _sparse(v) -> sp.csc_matrix:
    return sp.csc_matrix(ca.DM(v).sparse())


def kkt_parts(flat, x, lam_g, expr=None, second: bool = True) -> dict[str, Any]:
    """KKT parts of ``flat`` (a FlatNLP) at ``x`` with multipliers ``lam_g`` (see the module
    docstring); ``second`` adds ``H`` (n x n, symmetric) and ``J`` (m x n)."""
    x = np.asarray(x, float).ravel()
    lam_g = np.asarray(lam_g, float).ravel()
    if x.size != flat.x.numel() or lam_g.size != flat.g.numel():
        raise ValueError(f"the NLP has {flat.x.numel()} variables and {flat.g.numel()} "
                         f"constraints; got x {x.size}, lam_g {lam_g.size}")
    lam = ca.SX.sym("lam", flat.g.numel())
    lag = flat.f + ca.dot(lam, flat.g) if flat.g.numel() else flat.f
    grad = ca.gradient(lag, flat.x)
    outs, names = [grad, flat.g], ["grad_lag", "g"]
    if second:
        outs += [ca.hessian(lag, flat.x)[0], ca.jacobian(flat.g, flat.x)]
        names += ["H", "J"]
    if expr is not None:
        e = ca.SX(expr)
        outs += [e, ca.gradient(e, flat.x)]
        names += ["expr", "grad_expr"]
    vals = ca.Function("kkt_parts", [flat.x, flat.p, lam], outs)(x, flat.pval, lam_g)
    vals = vals if isinstance(vals, (list, tuple)) else [vals]
    out: dict[str, Any] = {}
    for name, v in zip(names, vals):
        out[name] = _sparse(v) if name in ("H", "J") else _np(v)
    if "expr" in out:
        out["expr"] = float(out["expr"][0])
    out.update(lbx=flat.lbx, ubx=flat.ubx, lbg=flat.lbg, ubg=flat.ubg)
    return out
