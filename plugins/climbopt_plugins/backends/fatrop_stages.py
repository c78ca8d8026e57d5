"""The multiphase climb as a stage-wise OCP for CasADi's ``fatrop`` (``[backend] solver =
"fatrop"`` on the casadi backend; docs/fatrop.md), lowered from the NLP's stage structure.

fatrop (through ``nlpsol`` with ``structure_detection = "manual"``) takes the NLP
x = [x_0, u_0, x_1, u_1, ..., x_N, u_N] with constraints [gap_0; path_0; gap_1; ...; path_N],
where every gap row block reads ``x_{k+1} - F(x_k, u_k)`` (coefficient exactly +1 on x_{k+1}),
every path row depends on (x_k, u_k) of its own stage only, and the Lagrangian Hessian is block
diagonal per stage. The multiphase NLP (climbopt.nlp.assembly) breaks that in four places; this
module rewrites each into an equivalent stage-wise form (same optimum, a few more variables),
reading only the stage structure (climbopt.nlp.stages) and the backend's flat NLP:

- the free step h of a phase (one variable for all its segments) -> a state ``h`` copied stage
  to stage; the next phase's h is a control of the stage before it;
- the stride-time constraint sum_n h(n) M(n) = dt -> an accumulated-time state t
  (t_0 = 0, t_{k+1} = t_k + h_k) with the terminal constraint t_N = dt;
- a projected end node (stance: implicit in the node itself) -> the node is a control of its
  segment's stage, held by the projection residual as a path constraint, and the next state is a
  copy of it (an explicit gap);
- the plastic impact -> a stage of its own: state (q, qd-), controls (qd+, impulse, the landing's
  h), path constraints impact + touchdown, gap (q, qd+).

Each stage's path constraints and its share of the objective (the objective must be separable,
climbopt.plugin.interfaces.Objective) are the flat NLP's own expressions with the stage's copies
substituted. The primal and dual results map back onto the flat NLP, so a fatrop solution and an
IPOPT solution of the same spec are interchangeable warm starts.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from climbopt.nlp.result import BackendResult
from climbopt.nlp.stages import StageStructure
from climbopt_plugins.backends import fatrop_blasfeo
from climbopt_plugins.backends.fatrop_options import (
    fatrop_options,
    from_fatrop,
    log_file,
    with_barrier,
)


@dataclass(frozen=True)
class StageNLP:
    """The stage-wise NLP: its x (new order), the source of each entry in the flat NLP's
    variables (an SX of the flat x), g and bounds, the stage sizes, and where each flat
    variable and constraint row went."""

    x: ca.SX
    source: ca.SX  # x's values as expressions of the flat x (copies, accumulated time)
    f: ca.SX
    g: ca.SX
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    nx: list[int]
    nu: list[int]
    ng: list[int]
    x_of_flat: np.ndarray  # flat variable index -> index in x
    g_of_flat: np.ndarray  # flat constraint row -> row in g (-1: rewritten)
    stride_row: int  # the row of t_N = dt, which stands for the flat stride-time row
    stride_flat: int  # the flat stride-time row


def lower(flat, st: StageStructure) -> StageNLP:
    """The stage-wise NLP of ``st`` on the casadi backend's flat NLP ``flat``."""
    if st.objective_of is None:
        raise RuntimeError("fatrop: the objective is not separable by stage (Objective."
                           "separable); solve it with IPOPT")
    S, n = st.stages, st.ocp.model.n
    N = len(S)
    h_of = [ph.h.handle for ph in st.phases]
    # the phase whose step each stage's h state carries (an impact carries the one before)
    hp = []
    for i, s in enumerate(S):
        hp.append(s.phase if s.kind == "segment" else hp[i - 1])
    hp.append(hp[-1])
    X, src = [], []  # per stage: state parts (q, qd, h, t) and their sources
    t_src: ca.SX = ca.SX(0)
    for i in range(N + 1):
        prev = S[i - 1] if i > 0 else None
        if i == 0:
            q, qd, h = S[0].start.q, S[0].start.qd, h_of[hp[0]]
            sq, sqd = q, qd
        else:
            if prev.continuity == "explicit":
                q, qd = prev.end.q, prev.end.qd
                sq, sqd = q, qd
            else:
                q, qd = ca.SX.sym(f"stage{i}/q", n), ca.SX.sym(f"stage{i}/qd", n)
                sq, sqd = prev.end.q, prev.end.qd
            h = ca.SX.sym(f"stage{i}/h")
            if prev.kind == "segment":
                t_src = t_src + h_of[hp[i - 1]]
        t = ca.SX.sym(f"stage{i}/t")
        X.append((q, qd, h, t))
        src.append((sq, sqd, h_of[hp[i]], t_src))
    x_parts, s_parts, g_parts, lbg, ubg = [], [], [], [], []
    lbx, ubx = [], []
    nx, nu, ng = [], [], []
    placed_x: dict[int, int] = {}  # flat offset -> x offset, per flat variable block
    placed_g: dict[int, int] = {}  # flat row -> g row
    xoff = [0]
    goff = [0]

    def put_x(sym, source, lo, hi, flat_offset=None):
        if flat_offset is not None:
            placed_x[flat_offset] = xoff[0]
        x_parts.append(sym)
        s_parts.append(source)
        k = sym.numel()
        lbx.append(np.broadcast_to(lo, (k,)))
        ubx.append(np.broadcast_to(hi, (k,)))
        xoff[0] += k
        return k

    flat_var = {id(v.handle): v for v in st.variables}

    def put_flat(handle) -> int:
        v = flat_var[id(handle)]
        return put_x(handle, handle, flat.lbx[v.index], flat.ubx[v.index], v.offset)

    def put_g(expr, lo, hi, flat_rows=None):
        if flat_rows is not None:
            for j, r in enumerate(flat_rows):
                placed_g[r] = goff[0] + j
        e = ca.vec(ca.SX(expr))
        g_parts.append(e)
        lbg.append(np.broadcast_to(lo, (e.numel(),)))
        ubg.append(np.broadcast_to(hi, (e.numel(),)))
        goff[0] += e.numel()
        return e.numel()

    for i in range(N + 1):
        q, qd, h, t = X[i]
        sub_from, sub_to = [], []
        if i > 0 and S[i - 1].continuity != "explicit":
            sub_from += [S[i - 1].end.q, S[i - 1].end.qd]
            sub_to += [q, qd]
        if i > 0:
            sub_from.append(h_of[hp[i]])
            sub_to.append(h)

        def local(e, sub_from=sub_from, sub_to=sub_to):
            e = ca.SX(e)
            return ca.substitute([e], sub_from, sub_to)[0] if sub_from else e

        # state
        k = 0
        for part, sp in zip((q, qd, h, t), src[i]):
            if i == 0 and part is not t:
                k += put_flat(part)
            elif i > 0 and part is q and S[i - 1].continuity == "explicit":
                k += put_flat(part)
            elif i > 0 and part is qd and S[i - 1].continuity == "explicit":
                k += put_flat(part)
            else:
                lo = 0.0 if part is t and i == 0 else -np.inf
                hi = 0.0 if part is t and i == 0 else np.inf
                k += put_x(part, sp, lo, hi)
        nx.append(k)
        if i == N:  # the terminal stage: the end pose at rest and t_N = dt
            nu.append(0)
            rows = 0
            for c in st.constraints:
                if c.rows is not None and c.kind in ("final_pose", "final_rest"):
                    rows += put_g(local(c.expr), c.lb, c.ub, c.rows)
            stride = next(c for c in st.constraints if c.kind == "stride_time")
            stride_row = goff[0]
            rows += put_g(t - st.ocp.dt, float(stride.lb[0]), float(stride.ub[0]))
            ng.append(rows)
            break
        s = S[i]
        # controls: the stage's own blocks, a projected end node, the next phase's step
        controls = list(s.variables)
        if s.continuity != "explicit" and s.kind == "segment":
            controls += [flat_var[id(s.end.q)], flat_var[id(s.end.qd)]]
        changes = hp[i + 1] != hp[i]
        if changes:
            controls.append(st.phases[hp[i + 1]].h)
        # in the flat NLP's declaration order
        nu.append(sum(put_flat(v.handle) for v in sorted(controls, key=lambda v: v.offset)))
        # the gap: x_{i+1} - F(x_i, u_i)
        qn, qdn, hn, tn = X[i + 1]
        if s.continuity == "explicit":
            cq, cqd = s.closing
            put_g(local(cq.expr), 0.0, 0.0, cq.rows)
            put_g(local(cqd.expr), 0.0, 0.0, cqd.rows)
        else:
            put_g(qn - (s.end.q if s.kind == "segment" else q), 0.0, 0.0)
            put_g(qdn - s.end.qd, 0.0, 0.0)
        put_g(hn - (h_of[hp[i + 1]] if changes else h), 0.0, 0.0)
        put_g(tn - t - (h if s.kind == "segment" else 0.0), 0.0, 0.0)
        # path constraints of the stage
        closing = {id(c) for c in s.closing} if s.continuity == "explicit" else set()
        rows = 0
        for c in s.constraints:
            if c.rows is not None and id(c) not in closing:
                rows += put_g(local(c.expr), c.lb, c.ub, c.rows)
        ng.append(rows)
    # the objective: each stage's share, with that stage's copies
    f = ca.SX(0)
    for i, s in enumerate(S):
        if s.quad:
            term = ca.SX(st.objective_of([i]))
            if i > 0:
                frm, to = [h_of[hp[i]]], [X[i][2]]
                if S[i - 1].continuity != "explicit":
                    frm += [S[i - 1].end.q, S[i - 1].end.qd]
                    to += [X[i][0], X[i][1]]
                term = ca.substitute([term], frm, to)[0]
            f = f + term
    x_of_flat = np.full(flat.x.numel(), -1)
    for v in st.variables:
        if v.offset in placed_x:
            x_of_flat[v.index] = np.arange(placed_x[v.offset], placed_x[v.offset] + v.size)
    if (x_of_flat < 0).any():
        missing = [v.name for v in st.variables if v.offset not in placed_x]
        raise RuntimeError(f"fatrop: variables in no stage: {missing[:5]}")
    g_of_flat = np.full(flat.g.numel(), -1)
    for r, j in placed_g.items():
        g_of_flat[r] = j
    return StageNLP(ca.vertcat(*x_parts), ca.vertcat(*[ca.vec(ca.SX(e)) for e in s_parts]), f,
                    ca.vertcat(*g_parts), np.concatenate(lbx), np.concatenate(ubx),
                    np.concatenate(lbg), np.concatenate(ubg), nx, nu, ng, x_of_flat, g_of_flat,
                    stride_row, stride.rows[0])


# -- solving ---------------------------------------------------------------------------------
def _np(v) -> np.ndarray:
    return v.full().ravel() if hasattr(v, "full") else np.asarray(v, float).ravel()


def solve(bk, options=None, warm_start=None) -> BackendResult:
    """Solve the NLP on ``bk`` (a casadi backend with its stage structure bound) with fatrop;
    results come back in the flat NLP's declaration order, like an IPOPT solve."""
    flat = bk.nlp()
    if bk.structure is None:
        raise RuntimeError("fatrop: no stage structure was bound to the backend")
    x, p, pval = flat.x, flat.p, flat.pval
    nxv, ngv = x.numel(), flat.g.numel()
    t_low = time.perf_counter()
    sn = lower(flat, bk.structure)
    nlp = {"x": sn.x, "p": p, "f": sn.f, "g": sn.g}
    extra, ignored = fatrop_options(bk, options)
    warm = warm_start is not None and np.size(warm_start.get("x", [])) == nxv
    extra["fatrop"] = with_barrier(extra["fatrop"], warm)
    opts = {"structure_detection": "manual", "N": len(sn.nx) - 1, "nx": sn.nx, "nu": sn.nu,
            "ng": sn.ng, "print_time": False, **extra}
    x_flat0 = np.asarray(warm_start["x"], float) if warm else flat.x0
    x0 = _np(ca.Function("sources", [x], [sn.source])(x_flat0))
    message, blasfeo = "", ""
    log, level = log_file(bk, options)
    if log is not None:
        opts["fatrop"]["print_level"] = level
    lower_seconds = time.perf_counter() - t_low
    t0 = time.perf_counter()
    try:
        blasfeo = fatrop_blasfeo.activate(bk.options.blasfeo)
        with _stdout_to(log):
            solver = ca.nlpsol("climbopt_fatrop", "fatrop", nlp, opts)
            t0 = time.perf_counter()
            sol = solver(x0=x0, p=pval, lbx=sn.lbx, ubx=sn.ubx, lbg=sn.lbg, ubg=sn.ubg)
        stats = solver.stats()
        status, rs = from_fatrop(stats.get("unified_return_status", ""),
                                 stats.get("return_status"))
        xs_stage, lx, lg = _np(sol["x"]), _np(sol["lam_x"]), _np(sol["lam_g"])
        xs, lam_x = xs_stage[sn.x_of_flat], lx[sn.x_of_flat]
        lam_g = np.where(sn.g_of_flat >= 0, lg[np.maximum(sn.g_of_flat, 0)], 0.0)
        lam_g[sn.stride_flat] = lg[sn.stride_row]
        f = float(sol["f"])
    except RuntimeError as exc:  # structure rejected, or fatrop raised
        stats, rs, status = {}, "exception", "failed"
        message = str(exc).strip().splitlines()[-1] if str(exc).strip() else repr(exc)
        xs, lam_x, lam_g, f = x_flat0, np.zeros(nxv), np.zeros(ngv), np.nan
    seconds = time.perf_counter() - t0
    if ignored:
        message = (message + "; " if message else "") + f"ignored for fatrop: {sorted(ignored)}"

    def evaluate(exprs):
        ex = [ca.SX(e) if not isinstance(e, ca.SX) else e for e in exprs]
        fn = ca.Function("ev", [x, p], ex)
        out = fn(xs, pval)
        return [_np(v) for v in out] if len(ex) > 1 else [_np(out)]

    flat_stats = {k: v for k, v in stats.items() if isinstance(v, (int, float, str, bool))}
    flat_stats.update(solver="fatrop", stages=len(sn.nx) - 1, blasfeo=blasfeo,
                      stage_variables=int(sn.x.numel()), stage_constraints=int(sn.g.numel()),
                      lower_seconds=lower_seconds)
    return BackendResult(
        status=status, return_status=rs, acceptable=False,
        iterations=int(stats.get("iter_count", 0)), solve_seconds=seconds, objective=f,
        x=xs, lam_x=lam_x, lam_g=lam_g, n_variables=int(nxv), n_constraints=int(ngv),
        stats=flat_stats, evaluate=evaluate, message=message)


@contextlib.contextmanager
def _stdout_to(path: str | None):
    """fatrop's log goes to standard output: through CasADi's output stream, which Python's
    casadi hands to ``sys.stdout``, and whatever C code prints to file descriptor 1. Both point
    at ``path`` for the solve, then are restored."""
    if path is None:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(path, "w") as f, contextlib.redirect_stdout(f):
            os.dup2(f.fileno(), 1)
            try:
                yield
            finally:
                _flush_c_stdout()
                f.flush()
                os.dup2(saved, 1)
    finally:
        os.close(saved)


def _flush_c_stdout() -> None:
    import ctypes

    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - no libc symbols here
        pass
