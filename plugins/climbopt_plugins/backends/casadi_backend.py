"""Backend ``casadi``: the NLP as CasADi SX (model functions expanded in place), solved with
IPOPT through ``nlpsol``.

Options: ``solver`` ("ipopt"; "fatrop" solves the stage-wise NLP of docs/fatrop.md) and
``options``, a table passed to IPOPT (``max_iter = 2000``,
``tol``, ...; keys without a dot go to IPOPT, keys with one, e.g. ``"ipopt.tol"`` or
``"print_time"``, go to nlpsol as they are).

``derivatives`` says how IPOPT's derivative functions (gradient, constraint Jacobian,
Lagrangian Hessian) are made:

- ``"blocks"`` (default): from the repeated segments (:mod:`.blocks`): a few small functions
  derived once per block algorithm, evaluated with ``map``, and compiled to C in the disk
  cache as ``codegen`` says (:mod:`.codegen`: ``"background"`` default, ``"wait"``, ``"off"``).
- ``"expanded"``: nlpsol differentiates the whole expanded SX NLP (CasADi's default; slower to
  build, kept for comparison), reused within a process when the NLP's f and g are the same.

The solver's own statistics (``t_proc_*``, ``t_wall_*``) are in ``stats``, with
``nlpsol_seconds`` (solver construction, derivatives included), ``derivatives``, and for blocks
``blocks_compiled`` / ``blocks_vm`` / ``compiling`` (background compiles started).
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from typing import Any, Literal

import casadi as ca
import numpy as np

from climbopt import hookimpl
from climbopt.errors import SpecError
from climbopt.nlp.result import BackendResult
from climbopt.nlp.stages import StageStructure
from climbopt.nlp.stages import bound_rows as _vec
from climbopt.options import later
from climbopt.plugin.interfaces import ON_ITERATION, Backend
from climbopt_plugins.backends import runaway
from climbopt_plugins.backends.casadi_callback import IterationCallback
from climbopt_plugins.backends.ipopt import DEFAULTS as DEFAULT_IPOPT
from climbopt_plugins.backends.ipopt import NEARBY_START, WARM_START, from_ipopt


@dataclass(frozen=True)
class CasadiOptions:
    solver: Literal["ipopt", "fatrop"] = "ipopt"
    options: dict[str, Any] = field(default_factory=dict)
    derivatives: Literal["blocks", "expanded"] = "blocks"
    codegen: Literal["background", "wait", "off"] = "background"
    # the blasfeo under fatrop: CasADi's portable build, or an AVX2 + FMA one (fatrop_blasfeo)
    blasfeo: Literal["bundled", "avx2"] = "bundled"
    # a solve whose Hessian regularisation runs away is solved again (runaway.py)
    runaway: Literal["restart", "off"] = later("restart")

    def __post_init__(self):
        from climbopt_plugins.backends import fatrop_blasfeo

        if self.blasfeo != "bundled" and self.solver != "fatrop":
            raise SpecError("backend.blasfeo", f"{self.blasfeo!r} applies to solver = 'fatrop' "
                                               f"only; solver is {self.solver!r}")
        why = fatrop_blasfeo.problem(self.blasfeo)
        if why:
            raise SpecError("backend.blasfeo", why)
        # $CLIMBOPT_CODEGEN overrides ``codegen``: a bad value is bad input, caught with the
        # spec (exit 2, nothing written), not in the middle of a run
        from climbopt_plugins.backends import codegen

        codegen.mode(self.codegen)
        check_options(self.solver, self.options)


def check_options(solver: str, options: dict[str, Any]) -> None:
    """Every key of ``[backend.options]`` against the solver's own option list (IPOPT's, asked
    of IPOPT; fatrop's in :mod:`.fatrop_options`; a dotted key against CasADi's nlpsol): a
    SpecError naming ``backend.options.<key>`` and what is allowed."""
    from climbopt_plugins.backends import fatrop_options as fo
    from climbopt_plugins.backends.ipopt import check_ipopt_option, check_nlpsol_option

    for k, v in fo.flat(options).items():
        field = f"backend.options.{k}"
        if solver == "ipopt":
            if "." in k:  # "ipopt.tol" (or an [backend.options.ipopt] table)
                check_nlpsol_option("ipopt", k, v, field)
            else:
                check_ipopt_option(k, v, field)
            continue
        head, dot, rest = k.partition(".")
        if (dot and head == "fatrop") or (not dot and k in fo.FATROP_OPTIONS):
            key = rest if dot else k
            if key not in fo.FATROP_OPTIONS:
                raise SpecError(field, f"{key!r} is not a fatrop option; fatrop's: "
                                f"{', '.join(fo.FATROP_OPTIONS)}")
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise SpecError(field, f"must be a number; got {v!r}")
            if v < 0:
                raise SpecError(field, f"must be >= 0; got {v!r}")
        elif k in fo.LOG_OPTIONS:
            check_ipopt_option(k, v, field)
        elif not dot and k in fo.NLPSOL_OPTIONS:
            check_nlpsol_option("fatrop", k, v, field)
        elif dot and head == "ipopt":  # ignored under fatrop (said in the run's message)
            check_ipopt_option(rest, v, field)
        elif dot:
            check_nlpsol_option("fatrop", k, v, field)
        else:  # an IPOPT option is ignored under fatrop; anything else is a typo
            try:
                check_ipopt_option(k, v, field)
            except SpecError as exc:
                raise SpecError(field, f"{k!r} is neither a fatrop option ("
                                f"{', '.join(fo.FATROP_OPTIONS)}) nor an option of its nlpsol "
                                f"({', '.join(fo.NLPSOL_OPTIONS)}) nor IPOPT's "
                                f"({exc.message})") from None


@dataclass(frozen=True)
class FlatNLP:
    """The casadi backend's NLP in declaration order (what its consumers read)."""

    x: ca.SX
    p: ca.SX
    f: ca.SX
    g: ca.SX
    pval: np.ndarray
    x0: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray


_DERIVATIVES: dict[str, dict[str, Any]] = {}  # NLP structure hash -> derivative functions


def clear_derivative_cache() -> None:
    """Forget the expanded derivative functions kept in this process (benchmarks, tests)."""
    _DERIVATIVES.clear()
_DERIVATIVE_NAMES = {"grad_f": "nlp_grad_f", "jac_g": "nlp_jac_g", "hess_lag": "nlp_hess_l"}


def _np(v) -> np.ndarray:
    return v.full().ravel() if hasattr(v, "full") else np.asarray(v, float).ravel()


class CasadiBackend(Backend):
    name = "casadi"
    Options = CasadiOptions
    reports_progress = True  # IPOPT's iterations through nlpsol's iteration_callback

    #: transcriptions fatrop has been run with here (docs/fatrop.md): multiple shooting's
    #: stage-wise NLP did not finish on the small fixture in 7 minutes
    FATROP_TRANSCRIPTIONS = ("collocation",)

    @classmethod
    def check_transcription(cls, transcription, options=None):
        if options is not None and options.solver == "fatrop" \
                and transcription not in cls.FATROP_TRANSCRIPTIONS:
            raise SpecError("backend.solver", f"solver 'fatrop' runs with transcription "
                            f"{', '.join(map(repr, cls.FATROP_TRANSCRIPTIONS))} only "
                            f"(docs/fatrop.md); got {transcription!r}")

    @classmethod
    def check_limits(cls, limits, options=None):
        if options is not None and options.solver == "fatrop" and limits.piece_ends:
            raise SpecError("limits.piece_ends", "solver 'fatrop' cannot impose it: the bounds "
                            "at the node that ends a torque piece, under that piece's torque, "
                            "tie two of fatrop's stages (docs/fatrop.md); set "
                            "limits.piece_ends = false, or accuracy.mesh = \"paper\"")

    def __init__(self, options=None):
        super().__init__(options)
        self._x, self._lbx, self._ubx, self._x0 = [], [], [], []
        self._offset: dict[int, tuple[int, int]] = {}
        self._keep: list[Any] = []
        self._nx = 0
        self._p, self._pval = [], []
        self._g, self._lbg, self._ubg = [], [], []
        self._ng = 0
        self._f = ca.SX(0)
        self.structure: StageStructure | None = None

    # -- verbs ------------------------------------------------------------------------------------
    def parameter(self, name, value):
        value = np.atleast_1d(np.asarray(value, float))
        s = ca.SX.sym(name, value.size)
        self._p.append(s)
        self._pval.append(value)
        return s

    def variable(self, name, shape, lb=-np.inf, ub=np.inf, init=0.0, tag=""):
        n = int(shape)
        s = ca.SX.sym(name, n)
        self._x.append(s)
        self._lbx.append(_vec(lb, n))
        self._ubx.append(_vec(ub, n))
        self._x0.append(_vec(init, n))
        self._offset[id(s)] = (len(self._x) - 1, self._nx)
        self._keep.append(s)
        self._nx += n
        return s

    def constraint(self, expr, lb=0.0, ub=0.0, tag=""):
        e = ca.SX(expr) if not isinstance(expr, ca.SX) else expr
        e = ca.vec(e)
        n = e.numel()
        self._g.append(e)
        self._lbg.append(_vec(lb, n))
        self._ubg.append(_vec(ub, n))
        self._ng += n

    def minimize(self, expr):
        self._f = expr

    def apply(self, fn, *args):
        out = fn.call([ca.SX(a) if isinstance(a, np.ndarray) else a for a in args])
        return out[0] if len(out) == 1 else tuple(out)

    def nearby_start(self):
        return {} if self.options.solver == "fatrop" else dict(NEARBY_START)

    def set_initial(self, var, value):
        blk, _ = self._offset[id(var)]
        self._x0[blk] = _vec(value, self._x0[blk].size)

    def bind_structure(self, structure):
        self.structure = structure

    def nlp(self) -> FlatNLP:
        """The NLP as declared: CasADi SX vectors and numeric bounds, declaration order."""
        return FlatNLP(
            x=ca.vertcat(*self._x), p=ca.vertcat(*self._p), f=ca.SX(self._f),
            g=ca.vertcat(*self._g),
            pval=np.concatenate(self._pval) if self._pval else np.zeros(0),
            x0=np.concatenate(self._x0), lbx=np.concatenate(self._lbx),
            ubx=np.concatenate(self._ubx), lbg=np.concatenate(self._lbg),
            ubg=np.concatenate(self._ubg))

    def lagrangian(self, x, lam_x, lam_g):
        """Backend.lagrangian on the declared SX NLP (the fatrop solver's too: one NLP)."""
        flat = self.nlp()
        x, lam_x, lam_g = (np.asarray(a, float).ravel() for a in (x, lam_x, lam_g))
        if (x.size, lam_x.size, lam_g.size) != (flat.x.numel(), flat.x.numel(),
                                                 flat.g.numel()):
            raise ValueError(f"the NLP has {flat.x.numel()} variables and {flat.g.numel()} "
                             f"constraints; got x {x.size}, lam_x {lam_x.size}, "
                             f"lam_g {lam_g.size}")
        f, g = ca.Function("lagrangian", [flat.x, flat.p], [flat.f, flat.g])(x, flat.pval)
        g = _np(g)
        bg = np.where(lam_g > 0, flat.ubg, flat.lbg)
        bx = np.where(lam_x > 0, flat.ubx, flat.lbx)
        bg, bx = np.where(np.isfinite(bg), bg, g), np.where(np.isfinite(bx), bx, x)
        return float(f) + float(lam_g @ (g - bg)) + float(lam_x @ (x - bx))

    def kkt_parts(self, x, lam_g, expr=None, second=True):
        """Backend.kkt_parts on the declared SX NLP (climbopt_plugins.backends.casadi_kkt)."""
        from climbopt_plugins.backends.casadi_kkt import kkt_parts

        return kkt_parts(self.nlp(), x, lam_g, expr, second)

    # -- solve ------------------------------------------------------------------------------------
    def _ipopt_options(self, options):
        user = {**DEFAULT_IPOPT, **dict(self.options.options), **dict(options or {})}
        log = user.pop("output_file", None)
        opts: dict[str, Any] = {"print_time": False}
        from climbopt_plugins.backends.fatrop_options import flat

        for k, v in flat(user).items():
            opts[k if "." in k else f"ipopt.{k}"] = v
        opts.setdefault("ipopt.sb", "yes")
        if log is not None:
            opts["ipopt.output_file"] = str(log)
            opts.setdefault("ipopt.file_print_level", opts.get("ipopt.print_level", 5))
            opts["ipopt.print_level"] = 0
        return opts

    def solve(self, options=None, warm_start=None):
        options = dict(options or {})
        on_iteration = options.pop(ON_ITERATION, None)
        if self.options.solver == "fatrop":
            from climbopt_plugins.backends import fatrop_stages

            return fatrop_stages.solve(self, options, warm_start)
        opts = self._ipopt_options(options)
        guard = runaway.guard_for(self.options.runaway, opts)
        return runaway.guarded(
            lambda watch, extra: self._solve_ipopt({**options, **extra}, warm_start,
                                                   on_iteration, watch),
            guard, opts.get("ipopt.max_iter", DEFAULT_IPOPT["max_iter"]),
            opts.get("ipopt.max_wall_time"))

    def _solve_ipopt(self, options, warm_start, on_iteration, guard):
        """One IPOPT solve through nlpsol, ``guard`` (:mod:`.runaway`) watching it."""
        flat = self.nlp()
        x, p, g, pval = flat.x, flat.p, flat.g, flat.pval
        nlp = {"x": x, "p": p, "f": flat.f, "g": g}
        opts = self._ipopt_options(options)
        args = dict(x0=flat.x0, p=pval, lbx=flat.lbx, ubx=flat.ubx, lbg=flat.lbg, ubg=flat.ubg)
        if warm_start is not None:
            if np.size(warm_start.get("x", [])) == x.numel():
                args["x0"] = np.asarray(warm_start["x"], float)
            if (np.size(warm_start.get("lam_g", [])) == g.numel()
                    and np.size(warm_start.get("lam_x", [])) == x.numel()):
                args["lam_g0"] = np.asarray(warm_start["lam_g"], float)
                args["lam_x0"] = np.asarray(warm_start["lam_x"], float)
                opts.setdefault("ipopt.warm_start_init_point", "yes")
                for k, v in WARM_START.items():  # measured settings (.ipopt)
                    opts.setdefault(f"ipopt.{k}", v)
        t_build = time.perf_counter()
        info: dict[str, Any] = {"derivatives": self.options.derivatives}
        callback = None
        if on_iteration is not None or guard is not None:
            callback = IterationCallback(on_iteration, guard, x.numel(), g.numel(), flat.lbg,
                                         flat.ubg)
            opts["iteration_callback"] = callback
        if "ipopt.hessian_approximation" in opts:
            info["derivatives"] = "quasi-newton"
            solver = ca.nlpsol("climbopt", "ipopt", nlp, opts)
        elif self.options.derivatives == "blocks":
            from climbopt_plugins.backends import blocks, codegen

            # without a stage structure (an NLP declared through the verbs alone): one block
            cut = (blocks.row_blocks(self.structure) if self.structure is not None
                   else [np.arange(g.numel())])
            gs, cinfo = codegen.lower(blocks.groups(x, p, g, cut), self.options.codegen)
            fns = blocks.assemble(x, p, flat.f, gs)
            info.update(cinfo, block_groups=len(gs))
            solver = ca.nlpsol("climbopt", "ipopt", fns["nlp"],
                               {**opts, "calc_lam_p": False, "no_nlp_grad": True,
                                **{k: fns[k] for k in _DERIVATIVE_NAMES}})
        else:
            key = hashlib.sha256(ca.Function("nlp", [x, p], [flat.f, g]).serialize()
                                 .encode()).hexdigest()
            cached = _DERIVATIVES.get(key)
            solver = ca.nlpsol("climbopt", "ipopt", nlp, {**opts, **(cached or {})})
            if cached is None:
                if len(_DERIVATIVES) >= 4:
                    _DERIVATIVES.pop(next(iter(_DERIVATIVES)))
                _DERIVATIVES[key] = {o: solver.get_function(f)
                                     for o, f in _DERIVATIVE_NAMES.items()}
            info["derivatives_cached"] = cached is not None
        if callback is not None:
            callback.solver = solver
        nlpsol_seconds = time.perf_counter() - t_build
        t0 = time.perf_counter()
        message = ""
        try:
            sol = solver(**args)
            stats = solver.stats()
            rs = stats.get("return_status", "unknown")
            status, acceptable = from_ipopt(rs)
        except RuntimeError as exc:  # IPOPT raised (e.g. NaN in evaluation)
            stats, rs, status, acceptable = {}, "exception", "failed", False
            message = str(exc)
            sol = {"x": args["x0"], "lam_x": np.zeros(x.numel()), "lam_g": np.zeros(g.numel()),
                   "f": np.nan}
        seconds = time.perf_counter() - t0
        if guard is not None and guard.stopped_at is not None and "iter_count" in stats:
            # IPOPT's number for the stop: the callback counts its calls, one more than the
            # iterations after each restoration phase (IPOPT calls back again at the hand-back)
            guard.stopped_at = int(stats["iter_count"])
        xs = _np(sol["x"])

        def evaluate(exprs):
            ex = [ca.SX(e) if not isinstance(e, ca.SX) else e for e in exprs]
            fn = ca.Function("ev", [x, p], ex)
            out = fn(xs, pval)
            return [_np(v) for v in out] if len(ex) > 1 else [_np(out)]

        return BackendResult(
            status=status, return_status=rs, acceptable=acceptable,
            iterations=int(stats.get("iter_count", 0)), solve_seconds=seconds,
            objective=float(sol["f"]),
            x=xs, lam_x=_np(sol["lam_x"]), lam_g=_np(sol["lam_g"]),
            n_variables=int(x.numel()), n_constraints=int(g.numel()),
            stats={**{k: v for k, v in stats.items() if isinstance(v, (int, float, str, bool))},
                   "nlpsol_seconds": nlpsol_seconds, **info},
            evaluate=evaluate, message=message)


@hookimpl
def climbopt_backends():
    return [CasadiBackend]
