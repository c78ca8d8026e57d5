"""Backend ``pyomo``: the same NLP as a Pyomo ConcreteModel, solved with IPOPT through Pyomo's
cyipopt interface (PyNumero).

Nothing is written twice: the transcription is the same code, through the same verbs, and the
morphology's CasADi SX Functions are lowered to Pyomo expressions by replaying their instruction
lists with Pyomo operations (:mod:`climbopt_plugins.backends.sx_replay`). The physical
parameters are numbers (they fold into the constants), values read more than once inside a
Function become named Pyomo Expressions (defined variables of the NL file), and variables and
constraint rows are kept in the order the verbs declared them, which is the casadi backend's
order: the primal and dual vectors of the two backends are interchangeable (warm starts across
backends keep the multipliers).

Solve: PyNumero's ``PyomoNLP`` (NL file through the ASL library that
``python -m climbopt_plugins.backends.pyomo_setup`` built) wrapped in ``CyIpoptNLP``, i.e. what
``SolverFactory("cyipopt")`` does, with the initial multipliers passed on; the solve time
includes writing the NL file (``stats["nl_build_seconds"]``). Without cyipopt or PyNumero's ASL
library, an ``ipopt`` executable on PATH is used through ``SolverFactory("ipopt")`` (no
multipliers in, none out); with neither, the solve fails with how to install them
(docs/backends.md).

Progress (``reports_progress``): through cyipopt's intermediate callback, once per IPOPT
iteration, ``options[ON_ITERATION]`` gets the iteration, the objective, the largest unscaled
constraint violation (IPOPT's own, ``get_current_violations``; its ``inf_pr`` where that is
unavailable) and the seconds since the solve began. The ``ipopt`` executable reports none.

Options: ``solver`` ("ipopt"), ``interface`` ("cyipopt", "executable" for an ``ipopt`` on PATH,
"auto": cyipopt if it works, else the executable) and ``options``, a table passed to IPOPT as
with the casadi backend.
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from climbopt import hookimpl
from climbopt.nlp.result import BackendResult
from climbopt.nlp.stages import bound_rows as _vec
from climbopt.options import later
from climbopt.plugin.interfaces import ON_ITERATION, Backend
from climbopt_plugins.backends import runaway
from climbopt_plugins.backends.ipopt import DEFAULTS as DEFAULT_IPOPT
from climbopt_plugins.backends.ipopt import NEARBY_START, WARM_START, from_ipopt
from climbopt_plugins.backends.pyomo_expr import PVec, algebra, entries, is_num, pyo
from climbopt_plugins.backends.sx_replay import replay

INSTALL = ("the pyomo backend needs cyipopt with PyNumero's ASL library, or an ipopt executable "
           "on PATH. Install (docs/backends.md): apt-get install -y libamplsolver-dev (root); "
           ".venv/bin/pip install 'cyipopt-wheels==1.7.0.dev0' packaging scipy; "
           ".venv/bin/python -m climbopt_plugins.backends.pyomo_setup")

# IPOPT's ApplicationReturnStatus codes (what cyipopt reports) -> names
RETURN_STATUS = {
    0: "Solve_Succeeded", 1: "Solved_To_Acceptable_Level", 2: "Infeasible_Problem_Detected",
    3: "Search_Direction_Becomes_Too_Small", 4: "Diverging_Iterates",
    5: "User_Requested_Stop", 6: "Feasible_Point_Found", -1: "Maximum_Iterations_Exceeded",
    -2: "Restoration_Failed", -3: "Error_In_Step_Computation", -4: "Maximum_CpuTime_Exceeded",
    -5: "Maximum_WallTime_Exceeded", -10: "Not_Enough_Degrees_Of_Freedom",
    -11: "Invalid_Problem_Definition", -12: "Invalid_Option", -13: "Invalid_Number_Detected",
    -100: "Unrecoverable_Exception", -101: "NonIpopt_Exception_Thrown",
    -102: "Insufficient_Memory", -199: "Internal_Error",
}


@dataclass(frozen=True)
class PyomoOptions:
    solver: Literal["ipopt"] = "ipopt"
    interface: Literal["auto", "cyipopt", "executable"] = "auto"
    options: dict[str, Any] = field(default_factory=dict)
    # a solve whose Hessian regularisation runs away is solved again (runaway.py; cyipopt only)
    runaway: Literal["restart", "off"] = later("restart")

    def __post_init__(self):
        from climbopt_plugins.backends.ipopt import check_ipopt_option

        for k, v in self.options.items():  # "ipopt.tol" as casadi writes it; IPOPT's own list
            key = k[len("ipopt."):] if k.startswith("ipopt.") else k
            if "." in key:
                from climbopt.errors import SpecError

                raise SpecError(f"backend.options.{k}", "the pyomo backend passes options to "
                                "IPOPT only: write an IPOPT option (tol, 'ipopt.tol')")
            check_ipopt_option(key, v, f"backend.options.{k}")


def _bound(b):
    return None if not np.isfinite(b) else float(b)


def _progress(fn, t0: float, count: dict[str, int], guard=None):
    """cyipopt's intermediate callback (Pyomo's 13-argument form): counts the iterations,
    with ``fn`` calls ``fn(info)`` each iteration (see the module docstring), and stops the
    solve (returns False) when ``guard`` (:mod:`.runaway`) says so."""

    def callback(nlp, problem, alg_mod, iter_count, obj_value, inf_pr, inf_du, mu, d_norm,
                 regularization_size, alpha_du, alpha_pr, ls_trials):  # all 13, no *args
        count["iter"] = int(iter_count)
        if guard is not None and guard(int(iter_count), float(regularization_size)):
            return False
        if fn is None:
            return True
        try:
            viol = problem.get_current_violations(scaled=False)
            g = None if viol is None else np.asarray(viol["g_violation"], float)
            inf = float(np.max(np.abs(g), initial=0.0)) if g is not None else float(inf_pr)
        except Exception:  # noqa: BLE001 - IPOPT < 3.14: its own figure
            inf = float(inf_pr)
        try:
            fn({"iteration": int(iter_count), "objective": float(obj_value),
                "infeasibility": inf, "elapsed": time.perf_counter() - t0})
        except Exception:  # noqa: BLE001 - progress must never end a solve
            pass
        return True

    return callback


class PyomoBackend(Backend):
    name = "pyomo"
    Options = PyomoOptions
    reports_progress = True  # through cyipopt's intermediate callback (not the executable)

    def __init__(self, options=None):
        super().__init__(options)
        m = pyo.ConcreteModel("climbopt")
        m.x = pyo.Var(pyo.NonNegativeIntegers, dense=False)
        m.e = pyo.Expression(pyo.NonNegativeIntegers)
        m.c = pyo.ConstraintList()
        self.m = m
        self._vars: list[Any] = []  # VarData in declaration order
        self._blocks: dict[int, tuple[int, int]] = {}  # id(PVec) -> (offset, size)
        self._keep: list[PVec] = []
        self._x0: list[float] = []
        self._rows: list[Any] = []  # ConstraintData per row, None for a constant row
        self._row_tags: list[tuple[str, int, int]] = []
        self._n_e = 0
        self._nx = 0
        self._f: Any = 0.0

    # -- verbs ------------------------------------------------------------------------------------
    def parameter(self, name, value):
        # numbers: they fold into the replayed expressions' constants
        return PVec([float(v) for v in np.atleast_1d(np.asarray(value, float)).ravel()])

    def variable(self, name, shape, lb=-np.inf, ub=np.inf, init=0.0, tag=""):
        n = int(shape)
        lb, ub, x0 = _vec(lb, n), _vec(ub, n), _vec(init, n)
        out = []
        for i in range(n):
            v = self.m.x[self._nx + i]
            v.setlb(_bound(lb[i]))
            v.setub(_bound(ub[i]))
            v.set_value(float(x0[i]), skip_validation=True)
            out.append(v)
        self._vars += out
        self._x0 += [float(a) for a in x0]
        vec = PVec(out)
        self._blocks[id(vec)] = (self._nx, n)
        self._keep.append(vec)
        self._nx += n
        return vec

    def constraint(self, expr, lb=0.0, ub=0.0, tag=""):
        rows = entries(expr)
        n = len(rows)
        lb, ub = _vec(lb, n), _vec(ub, n)
        start = len(self._rows)
        for e, lo, hi in zip(rows, lb, ub):
            if is_num(e) or (not np.isfinite(lo) and not np.isfinite(hi)):
                self._rows.append(None)  # a constant row (or no bound): nothing to impose
                continue
            if lo == hi:
                c = self.m.c.add(e == float(lo))
            else:
                c = self.m.c.add(pyo.inequality(_bound(lo), e, _bound(hi)))
            self._rows.append(c)
        self._row_tags.append((tag, start, n))

    def minimize(self, expr):
        e = entries(expr)
        if len(e) != 1:
            raise ValueError("the objective must be a scalar")
        self._f = e[0]

    def _cse(self, expr):
        k = self._n_e
        self._n_e += 1
        self.m.e[k] = expr
        return self.m.e[k]

    def apply(self, fn, *args):
        import casadi as ca

        outs = replay(fn, args, algebra(), cse=self._cse)
        vecs = []
        for i, nz in enumerate(outs):
            sp = fn.sparsity_out(i)
            if sp.is_dense():
                vecs.append(PVec(nz))
            else:
                dense: list[Any] = [0.0] * sp.numel()
                for j, lin in enumerate(ca.Sparsity.find(sp)):
                    dense[lin] = nz[j]
                vecs.append(PVec(dense))
        return vecs[0] if len(vecs) == 1 else tuple(vecs)

    def nearby_start(self):
        return dict(NEARBY_START)

    def set_initial(self, var, value):
        off, n = self._blocks[id(var)]
        vals = _vec(value, n)
        for i in range(n):
            self._x0[off + i] = float(vals[i])

    # -- solve ------------------------------------------------------------------------------------
    def _ipopt_options(self, options):
        user = {**DEFAULT_IPOPT, **dict(self.options.options), **dict(options or {})}
        user.pop(ON_ITERATION, None)  # a callable for the intermediate callback, not IPOPT's
        if user.get("output_file") is None:  # None: IPOPT's output on the console
            user.pop("output_file", None)
        out = {}
        for k, v in user.items():
            if "." in k:  # casadi-style "ipopt.tol"; nlpsol-only keys are dropped
                if not k.startswith("ipopt."):
                    continue
                k = k[len("ipopt."):]
            out[k] = str(v) if isinstance(v, os.PathLike) else v
        out.setdefault("sb", "yes")
        if "output_file" in out:
            out.setdefault("file_print_level", out.get("print_level", 5))
            out["print_level"] = 0
        return out

    @classmethod
    def unavailable(cls, options=None):
        from climbopt_plugins.backends.pyomo_setup import ensure_env

        ensure_env()  # PYOMO_CONFIG_DIR before pyomo is imported, as a solve sets it
        try:
            _interface(getattr(options, "interface", "auto"))
        except RuntimeError as exc:
            return str(exc)
        return None

    def _which(self):
        return _interface(self.options.interface)

    def solve(self, options=None, warm_start=None):
        opts = self._ipopt_options(options)
        guard = runaway.guard_for(self.options.runaway, opts)
        return runaway.guarded(
            lambda watch, extra: self._solve_once({**dict(options or {}), **extra}, warm_start,
                                                  watch),
            guard, opts.get("max_iter", DEFAULT_IPOPT["max_iter"]),
            opts.get("max_wall_time"))

    def _solve_once(self, options, warm_start, guard):
        """One IPOPT solve, ``guard`` watching it (through cyipopt; the executable is not
        watched)."""
        m = self.m
        if hasattr(m, "obj"):
            m.del_component(m.obj)
        m.obj = pyo.Objective(expr=self._f, sense=pyo.minimize)
        on_iteration = dict(options or {}).get(ON_ITERATION)
        opts = self._ipopt_options(options)
        x0 = np.array(self._x0, float)
        lam_g0 = lam_x0 = None
        if warm_start is not None:
            if np.size(warm_start.get("x", [])) == self._nx:
                x0 = np.asarray(warm_start["x"], float)
            if (np.size(warm_start.get("lam_g", [])) == len(self._rows)
                    and np.size(warm_start.get("lam_x", [])) == self._nx):
                lam_g0 = np.asarray(warm_start["lam_g"], float)
                lam_x0 = np.asarray(warm_start["lam_x"], float)
                opts.setdefault("warm_start_init_point", "yes")
                for k, v in WARM_START.items():  # measured settings (.ipopt)
                    opts.setdefault(k, v)
        for v, a in zip(self._vars, x0):
            v.set_value(float(a), skip_validation=True)
        t0 = time.perf_counter()
        message = ""
        nx, ng = self._nx, len(self._rows)
        lam_x, lam_g = np.zeros(nx), np.zeros(ng)
        iterations = 0
        stats: dict[str, Any] = {}
        try:
            which = self._which()
            stats["solver"] = which
            if which == "cyipopt":
                xs, lam_x, lam_g, rs, iterations, fval, st = self._solve_cyipopt(
                    x0, lam_g0, lam_x0, opts, on_iteration, t0, guard)
                stats.update(st)
            else:
                xs, rs, iterations, fval = self._solve_executable(opts)
            status, acceptable = from_ipopt(rs)
        except Exception as exc:  # no solver, or IPOPT raised
            rs, status, acceptable = "exception", "failed", False
            message = f"{type(exc).__name__}: {exc}"
            xs, fval = x0, float("nan")
        seconds = time.perf_counter() - t0
        for v, a in zip(self._vars, xs):
            v.set_value(float(a), skip_validation=True)

        def evaluate(exprs):
            return [np.array([float(pyo.value(e)) if not is_num(e) else float(e)
                              for e in entries(ex)]) for ex in exprs]

        return BackendResult(
            status=status, return_status=rs, acceptable=acceptable, iterations=int(iterations),
            solve_seconds=seconds, objective=float(fval), x=np.asarray(xs, float),
            lam_x=lam_x, lam_g=lam_g, n_variables=nx, n_constraints=ng,
            stats=stats, evaluate=evaluate, message=message)

    def _solve_cyipopt(self, x0, lam_g0, lam_x0, opts, on_iteration=None, t_solve=None,
                       guard=None):
        from pyomo.contrib.pynumero.interfaces.cyipopt_interface import CyIpoptNLP
        from pyomo.contrib.pynumero.interfaces.pyomo_nlp import PyomoNLP

        from climbopt_plugins.backends.pyomo_setup import kept_fpu_state

        t0 = time.perf_counter()
        with kept_fpu_state():  # ASL sets the x87 FPU to 53 bits for the process (pyomo_setup)
            nlp = PyomoNLP(self.m)
        # the NL writer orders variables and rows its own way: map them to ours
        vidx = np.array(nlp.get_primal_indices(self._vars), int)
        rows = [(i, c) for i, c in enumerate(self._rows) if c is not None]
        cidx = np.array(nlp.get_constraint_indices([c for _, c in rows]), int)
        rpos = np.array([i for i, _ in rows], int)
        count = {"iter": 0}
        callback = _progress(on_iteration, t0 if t_solve is None else t_solve, count, guard)
        problem = CyIpoptNLP(nlp, intermediate_callback=callback)
        build = time.perf_counter() - t0
        for k, v in opts.items():
            problem.add_option(k, v)
        xn = np.empty(nlp.n_primals())
        xn[vidx] = x0
        kw = {}
        if lam_g0 is not None:
            yn = np.zeros(nlp.n_constraints())
            yn[cidx] = lam_g0[rpos]
            zl = np.zeros(nlp.n_primals())
            zu = np.zeros(nlp.n_primals())
            zl[vidx] = np.maximum(-lam_x0, 0.0)
            zu[vidx] = np.maximum(lam_x0, 0.0)
            kw = {"lagrange": yn, "zl": zl, "zu": zu}
        with kept_fpu_state():
            x, info = problem.solve(xn, **kw)
            problem.close()
        xs = np.asarray(x)[vidx]
        lam_g = np.zeros(len(self._rows))
        lam_g[rpos] = np.asarray(info["mult_g"])[cidx]
        lam_x = (np.asarray(info["mult_x_U"]) - np.asarray(info["mult_x_L"]))[vidx]
        code = int(info["status"])
        rs = RETURN_STATUS.get(code, f"status_{code}")
        return (xs, lam_x, lam_g, rs, count["iter"], float(info["obj_val"]),
                {"nl_build_seconds": build})

    def _solve_executable(self, opts):
        opt = pyo.SolverFactory("ipopt")
        for k, v in opts.items():
            opt.options[k] = v
        res = opt.solve(self.m, tee=False, load_solutions=False)
        msg = str(res.solver.message or "")
        tc = str(res.solver.termination_condition)
        rs = {"optimal": "Solve_Succeeded", "infeasible": "Infeasible_Problem_Detected",
              "maxIterations": "Maximum_Iterations_Exceeded",
              "maxTimeLimit": "Maximum_CpuTime_Exceeded"}.get(tc, msg or tc)
        if len(res.solution) > 0:
            self.m.solutions.load_from(res)
        xs = np.array([float(v.value) if v.value is not None else np.nan for v in self._vars])
        return xs, rs, 0, float(pyo.value(self.m.obj))


def _interface(choice: str) -> str:
    """The IPOPT interface ``choice`` (``auto``, ``cyipopt``, ``executable``) gives here:
    ``cyipopt`` or ``ipopt`` (the executable); a RuntimeError says why neither can run."""
    from climbopt_plugins.backends.pyomo_setup import cyipopt_problem

    if choice in ("auto", "cyipopt"):
        problem = cyipopt_problem()
        if problem is None:
            return "cyipopt"
        if choice == "cyipopt":
            raise RuntimeError(f"{problem}; {INSTALL}")
    if shutil.which("ipopt"):
        return "ipopt"
    raise RuntimeError(INSTALL)


@hookimpl
def climbopt_backends():
    return [PyomoBackend]
