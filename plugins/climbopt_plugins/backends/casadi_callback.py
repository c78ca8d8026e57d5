"""nlpsol's ``iteration_callback`` for the casadi backend: the progress line
(``options[ON_ITERATION]``) and the runaway guard (:mod:`.runaway`), once per call of IPOPT's
intermediate callback: once per iteration, and once more when a restoration phase hands back."""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np


class IterationCallback(ca.Callback):
    """Calls ``fn(info)`` (if given) with the iteration, objective, max constraint violation and
    elapsed seconds, and asks ``guard`` (if given) whether to stop, from IPOPT's Hessian
    regularisation of the iteration (read from the solver's statistics, which nlpsol records
    before it calls back). ``solver`` must be set once nlpsol has made it."""

    def __init__(self, fn, guard, nx: int, ng: int, lbg, ubg):
        ca.Callback.__init__(self)
        self.fn, self.guard, self.nx, self.ng, self.lbg, self.ubg = fn, guard, nx, ng, lbg, ubg
        self.k, self.t0 = 0, time.perf_counter()
        self.solver: Any = None
        self.construct("climbopt_progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        k = self.k
        self.k += 1
        if self.fn is not None:
            a = dict(zip(ca.nlpsol_out(), arg))
            g = np.asarray(a["g"], float).ravel()
            viol = float(np.max(np.maximum(self.lbg - g, g - self.ubg), initial=0.0))
            try:
                self.fn({"iteration": k, "objective": float(a["f"]),
                         "infeasibility": max(viol, 0.0),
                         "elapsed": time.perf_counter() - self.t0})
            except Exception:  # noqa: BLE001 - progress must never end a solve
                pass
        if self.guard is not None and self.solver is not None:
            rg = self.solver.stats().get("iterations", {}).get("regularization_size") or [0.0]
            if self.guard(k, float(rg[-1])):
                return [1]  # nlpsol: a non-zero return stops IPOPT (User_Requested_Stop)
        return [0]
