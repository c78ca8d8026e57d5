"""The multiphase climb as a stage-wise OCP for CasADi's ``fatrop`` (``[backend] solver =
"fatrop"`` on the casadi backend; docs/fatrop.md).

fatrop (through ``nlpsol`` with ``structure_detection = "manual"``) takes the NLP
x = [x_0, u_0, x_1, u_1, ..., x_N, u_N] with constraints [gap_0; path_0; gap_1; ...; path_N],
where every gap row block reads ``x_{k+1} - F(x_k, u_k)`` (coefficient exactly +1 on x_{k+1}),
every path row depends on (x_k, u_k) of its own stage only, and the Lagrangian Hessian is block
diagonal per stage. The multiphase NLP of :class:`climbopt.nlp.assembly.SegmentTranscription`
breaks that in four places, and the assembly here rewrites each into an equivalent stage-wise form
(same optimum, a few more variables):

- the free step h of a phase (one variable for all its segments) -> a state ``h`` with zero
  dynamics, copied stage to stage; the next phase's h is a control of the stage before it;
- the stride-time constraint sum_n h(n) M(n) = dt -> an accumulated-time state t
  (t_0 = 0, t_{k+1} = t_k + h_k) with the terminal constraint t_N = dt;
- the projected stance continuity (q+ = q_end + J(q+)^T mu, implicit in q+) and the lift-off
  condition (on the last node with the last segment's torque) -> the projected node is a control
  of the segment's stage (under its usual name), held by the projection residual as a path
  constraint, and the next state is a copy of it (an explicit gap);
- the plastic impact -> a stage of its own: state (q, qd-), controls (qd+, impulse, the landing's
  h), path constraints impact + touchdown, gap (q, qd+).

Everything a segment transcription declares through ``ctx.var`` / ``ctx.impose`` becomes a
control / path constraint of the segment's stage, so every segment transcription whose end state
is an expression of its own variables runs unchanged.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from typing import Any

import casadi as ca
import numpy as np

from climbopt.nlp.assembly import Check, Discretization, Node, SegmentContext
from climbopt.nlp.result import BackendResult
from climbopt_plugins.backends import fatrop_blasfeo
from climbopt_plugins.backends.fatrop_options import (
    fatrop_options,
    from_fatrop,
    log_file,
    with_barrier,
)


class StageLayout:
    """Which stage, and whether state / control, each variable block of a casadi backend is;
    which stage, and whether gap / path, each constraint block is."""

    def __init__(self, bk):
        self.bk = bk
        self.cur = 0
        self.var: dict[int, tuple[int, str]] = {}  # variable block -> (stage, "x" | "u")
        self.states: dict[int, list[int]] = {}  # stage -> state blocks, in gap-row order
        self.con: dict[int, tuple[int, str]] = {}  # constraint block -> (stage, "gap" | "path")
        self.src: dict[int, Any] = {}  # id(copy variable) -> its value in original variables
        self.copies: list[tuple[Any, Any]] = []  # (copy variable, source expression)

    def _block(self, v) -> int:
        return self.bk._offset[id(v)][0]

    def state(self, v, stage: int, copy_of=None):
        self.var[self._block(v)] = (stage, "x")
        self.states.setdefault(stage, []).append(self._block(v))
        if copy_of is not None:
            src = self.orig(copy_of)
            self.src[id(v)] = src
            self.copies.append((v, src))
        return v

    def orig(self, expr):
        """``expr`` (a variable or a sum of variables) in terms of original variables."""
        if id(expr) in self.src:
            return self.src[id(expr)]
        return expr

    def gap(self, stage: int):
        self.con[len(self.bk._g) - 1] = (stage, "gap")

    def sweep(self):
        """Every block not yet placed belongs to the current stage (control / path)."""
        for b in range(len(self.bk._x)):
            self.var.setdefault(b, (self.cur, "u"))
        for b in range(len(self.bk._g)):
            self.con.setdefault(b, (self.cur, "path"))

    def structure(self):
        """(x permutation, g permutation, nx, nu, ng): new order -> declaration index."""
        self.sweep()
        bk = self.bk
        xoff = np.cumsum([0] + [v.numel() for v in bk._x])
        goff = np.cumsum([0] + [g.numel() for g in bk._g])
        N = self.cur
        px, pg, nx, nu, ng = [], [], [], [], []
        for k in range(N + 1):
            sb = self.states.get(k, [])
            cb = [b for b, (s, r) in self.var.items() if s == k and r == "u"]
            for b in sb + sorted(cb):
                px += range(xoff[b], xoff[b + 1])
            nx.append(int(sum(xoff[b + 1] - xoff[b] for b in sb)))
            nu.append(int(sum(xoff[b + 1] - xoff[b] for b in cb)))
            gaps = [b for b, (s, r) in self.con.items() if s == k and r == "gap"]
            paths = sorted(b for b, (s, r) in self.con.items() if s == k and r == "path")
            if k < N and len(gaps) != 1:
                raise RuntimeError(f"fatrop: stage {k} has {len(gaps)} gap blocks, needs one")
            for b in gaps + paths:
                pg += range(goff[b], goff[b + 1])
            ng.append(int(sum(goff[b + 1] - goff[b] for b in paths)))
        return np.array(px, int), np.array(pg, int), nx, nu, ng


# -- the stage-wise assembly ---------------------------------------------------------------------
def transcribe_stagewise(kit, ocp, bk) -> Discretization:
    """The same NLP as :meth:`SegmentTranscription.transcribe`, declared stage by stage."""
    L = StageLayout(bk)
    bk.stage_layout = L
    m = ocp.model
    n = m.n
    disc = Discretization(ocp)
    p = bk.parameter("p", ocp.p)
    phases = ocp.phases
    dt = ocp.dt
    h0 = kit.step_bounds(ocp, phases[0])[2]
    imp = kit.impose

    def record(v, role):
        disc.roles.append((v, role))
        return v

    def h_bounds(ph):
        return kit.step_bounds(ocp, ph)[:2]

    def new_state(stage, names, ends, roles, t_src):
        """State (q, qd, h, t) of ``stage`` with the gap x - ends of the stage before."""
        q_end, qd_end, h_end, t_end = ends
        qn, qdn, hn, tn = names
        q = bk.variable(qn, n, tag=qn)
        qd = bk.variable(qdn, n, tag=qdn)
        h = bk.variable(hn, 1, init=h0, tag=hn)
        t = bk.variable(tn, 1, init=t_src, tag=tn)
        L.state(q, stage, copy_of=roles.get("q_copy"))
        L.state(qd, stage, copy_of=roles.get("qd_copy"))
        L.state(h, stage, copy_of=h_end)
        L.state(t, stage)
        L.src[id(t)] = L.orig(t_end[0]) + L.orig(t_end[1])
        L.copies.append((t, L.src[id(t)]))
        for v, key in ((q, "q"), (qd, "qd")):
            if key in roles:
                record(v, roles[key])
        record(h, roles["h"])
        t_next = t_end[0] + t_end[1]
        bk.constraint(ca.vertcat(q - q_end, qd - qd_end, h - h_end, t - t_next), 0.0, 0.0,
                      tag=f"stage/{stage - 1}/gap")
        L.gap(stage - 1)
        tag = roles["tag"]
        disc.checks.append(Check(f"{tag}/continuity_q", "continuity", roles["phase"],
                                 q - q_end, np.zeros(n), np.zeros(n), ocp.coord_units))
        disc.checks.append(Check(f"{tag}/continuity_qd", "continuity", roles["phase"],
                                 qd - qd_end, np.zeros(n), np.zeros(n), ocp.rate_units))
        disc.checks.append(Check(f"{tag}/stage_copy", "stage_copy", roles["phase"],
                                 ca.vertcat(h - h_end, t - t_next), np.zeros(2), np.zeros(2),
                                 ["s", "s"]))
        return q, qd, h, t

    # stage 0: the start pose at rest, phase 0's step, t = 0
    ph0 = phases[0]
    q0i = ocp.qi(ocp.q_start)
    q = record(bk.variable(f"{ph0.name}/0/q", n, q0i, q0i, 0.0, f"{ph0.name}/0/q"),
               ("q", 0, 0.0))
    qd = record(bk.variable(f"{ph0.name}/0/qd", n, 0.0, 0.0, 0.0, f"{ph0.name}/0/qd"),
                ("qd", 0, 0.0))
    lo, hi = h_bounds(ph0)
    h = record(bk.variable(f"{ph0.name}/h", 1, lo, hi, h0, f"{ph0.name}/h"), ("h", 0, 0.0))
    t = bk.variable("stage/0/t", 1, 0.0, 0.0, 0.0, "stage/0/t")
    for v in (q, qd, h, t):
        L.state(v, 0)
    L.src[id(t)] = ca.SX(0)
    L.copies.append((t, L.src[id(t)]))
    stage = 0
    h_orig = [h]
    seg_done = 0
    for iph, ph in enumerate(phases):
        M = ph.segments
        if iph > 0 and ph.added:  # the impact: a stage of its own
            L.cur = stage
            qd_plus = bk.variable(f"{ph.name}/impact/qd+", n, tag=f"{ph.name}/impact/qd+")
            disc.roles.append((qd_plus, ("qd", iph, 0.0)))
            lo, hi = h_bounds(ph)
            h_new = record(bk.variable(f"{ph.name}/h", 1, lo, hi, h0, f"{ph.name}/h"),
                           ("h", iph, 0.0))
            h_orig.append(h_new)
            k_c = len(ph.contacts)
            Lam = bk.variable(f"{ph.name}/impact/impulse", k_c, tag=f"{ph.name}/impact/impulse")
            r = bk.apply(m.sym.impact_residual(ph.contacts), q, qd, qd_plus, Lam, p)
            imp(bk, disc, r, n + k_c, f"{ph.name}/impact", "impact", ph.name,
                ocp.momentum_units + ocp.contact_units(ph.contacts, "rate"))
            cf = m.sym.constraint_values(ph.added)
            target = np.asarray(cf(ocp.qi(ocp.q_end), ocp.p)).ravel()
            imp(bk, disc, bk.apply(cf, q, p) - target, len(ph.added), f"{ph.name}/touchdown",
                "touchdown", ph.name, ocp.contact_units(ph.added, "value"))
            disc.impacts.append((iph, q, qd, qd_plus))
            L.sweep()
            stage += 1
            q, qd, h, t = new_state(
                stage, (f"{ph.name}/0/q@stage", f"{ph.name}/0/qd@stage", f"{ph.name}/h@0",
                        f"stage/{stage}/t"),
                (q, qd_plus, h_new, (t, 0.0)),
                {"q_copy": q, "qd_copy": qd_plus, "h": ("h", iph, 0.0), "q": ("q", iph, 0.0),
                 "qd": ("qd", iph, 0.0),
                 "tag": f"{ph.name}/impact", "phase": ph.name}, t_src=seg_done * h0)
        elif iph > 0:
            h_orig.append(h)  # declared by the stage before (see below)
        disc.h.append(h_orig[iph])
        nodes = [Node(iph, 0, q, qd)]
        taus = []
        nxt = phases[iph + 1] if iph + 1 < len(phases) else None
        for k in range(M):
            L.cur = stage
            if k > 0:
                kit._wall(bk, ocp, disc, ph, q, p, f"{ph.name}/{k}")
            tau = kit.torque(bk, disc, iph, ph, k)
            taus.append(tau)
            ctx = SegmentContext(kit, bk, ocp, disc, iph, ph, k, q, qd, tau, h, p)
            out = kit.segment(ctx)
            for j, pt in enumerate(out.points):
                kit.point_constraints(bk, disc, iph, ph, k, j, pt, tau, h, p)
            last = k + 1 == M
            roles = {"h": ("h", iph, 0.0), "tag": f"{ph.name}/{k}", "phase": ph.name}
            names = [f"{ph.name}/{k + 1}/q", f"{ph.name}/{k + 1}/qd", f"{ph.name}/h@{k + 1}",
                     f"stage/{stage + 1}/t"]
            if ph.contacts:  # the projected node: a control here, copied into the next state
                qn = record(bk.variable(names[0], n, tag=names[0]), ("q", iph, (k + 1) / M))
                qdn = record(bk.variable(names[1], n, tag=names[1]), ("qd", iph, (k + 1) / M))
                kit._projected_continuity(bk, ocp, disc, ph, k, qn, qdn, out, q, p)
                if last and ph.released:
                    kit._liftoff(bk, ocp, disc, iph, ph, qn, qdn, tau, p)
                ends_q, ends_qd = qn, qdn
                roles.update(q_copy=qn, qd_copy=qdn)
                names[0] += "@stage"
                names[1] += "@stage"
            else:
                ends_q, ends_qd = out.q_end, out.qd_end
            roles.update(q=("q", iph, (k + 1) / M), qd=("qd", iph, (k + 1) / M))
            h_end = h
            if last and nxt is not None and not nxt.added:  # the next phase's step
                lo, hi = h_bounds(nxt)
                h_end = record(bk.variable(f"{nxt.name}/h", 1, lo, hi, h0, f"{nxt.name}/h"),
                               ("h", iph + 1, 0.0))
                roles["h"] = ("h", iph + 1, 0.0)
            L.sweep()
            stage += 1
            seg_done += 1
            q, qd, h, t = new_state(stage, names, (ends_q, ends_qd, h_end, (t, ctx.h)), roles,
                                    t_src=seg_done * h0)
            nodes.append(Node(iph, k + 1, q, qd))
        disc.nodes.append(nodes)
        disc.tau.append(taus)
    L.cur = stage
    imp(bk, disc, t - dt, 1, "stride_time", "stride_time", "all", ["s"])
    kit._final_rest(bk, ocp, disc, q, qd)
    L.sweep()
    return disc


# -- solving ---------------------------------------------------------------------------------
def _np(v) -> np.ndarray:
    return v.full().ravel() if hasattr(v, "full") else np.asarray(v, float).ravel()


def solve(bk, options=None, warm_start=None) -> BackendResult:
    """Solve the stage-wise NLP on ``bk`` (a casadi backend) with fatrop; results come back in
    the backend's declaration order, like an IPOPT solve."""
    L = getattr(bk, "stage_layout", None)
    x = ca.vertcat(*bk._x)
    g = ca.vertcat(*bk._g)
    nxv, ngv = x.numel(), g.numel()
    if L is None:
        raise RuntimeError("fatrop: the transcription declared no stage structure (only segment "
                           "transcriptions present stages; see docs/fatrop.md)")
    px, pg, nx, nu, ng = L.structure()
    p = ca.vertcat(*bk._p)
    pval = np.concatenate(bk._pval) if bk._pval else np.zeros(0)
    nlp = {"x": x[px.tolist()], "p": p, "f": bk._f, "g": g[pg.tolist()]}
    extra, ignored = fatrop_options(bk, options)
    warm = warm_start is not None and np.size(warm_start.get("x", [])) == nxv
    extra["fatrop"] = with_barrier(extra["fatrop"], warm)
    opts = {"structure_detection": "manual", "N": len(nx) - 1, "nx": nx, "nu": nu, "ng": ng,
            "print_time": False, **extra}
    x0 = np.asarray(warm_start["x"], float) if warm else np.concatenate(bk._x0)
    lbx, ubx = np.concatenate(bk._lbx), np.concatenate(bk._ubx)
    lbg, ubg = np.concatenate(bk._lbg), np.concatenate(bk._ubg)
    message, blasfeo = "", ""
    log, level = log_file(bk, options)
    if log is not None:
        opts["fatrop"]["print_level"] = level
    t0 = time.perf_counter()
    try:
        blasfeo = fatrop_blasfeo.activate(bk.options.blasfeo)
        with _stdout_to(log):
            solver = ca.nlpsol("climbopt_fatrop", "fatrop", nlp, opts)
            t0 = time.perf_counter()
            sol = solver(x0=x0[px], p=pval, lbx=lbx[px], ubx=ubx[px], lbg=lbg[pg], ubg=ubg[pg])
        stats = solver.stats()
        status, rs = from_fatrop(stats.get("unified_return_status", ""),
                                 stats.get("return_status"))
        xs = np.empty(nxv)
        xs[px] = _np(sol["x"])
        lam_x = np.empty(nxv)
        lam_x[px] = _np(sol["lam_x"])
        lam_g = np.empty(ngv)
        lam_g[pg] = _np(sol["lam_g"])
        f = float(sol["f"])
    except RuntimeError as exc:  # structure rejected, or fatrop raised
        stats, rs, status = {}, "exception", "failed"
        message = str(exc).strip().splitlines()[-1] if str(exc).strip() else repr(exc)
        xs, lam_x, lam_g, f = x0, np.zeros(nxv), np.zeros(ngv), np.nan
    seconds = time.perf_counter() - t0
    if ignored:
        message = (message + "; " if message else "") + f"ignored for fatrop: {sorted(ignored)}"

    def evaluate(exprs):
        ex = [ca.SX(e) if not isinstance(e, ca.SX) else e for e in exprs]
        fn = ca.Function("ev", [x, p], ex)
        out = fn(xs, pval)
        return [_np(v) for v in out] if len(ex) > 1 else [_np(out)]

    flat = {k: v for k, v in stats.items() if isinstance(v, (int, float, str, bool))}
    flat.update(solver="fatrop", stages=len(nx) - 1, blasfeo=blasfeo)
    return BackendResult(
        status=status, return_status=rs, acceptable=False,
        iterations=int(stats.get("iter_count", 0)), solve_seconds=seconds, objective=f,
        x=xs, lam_x=lam_x, lam_g=lam_g, n_variables=int(nxv), n_constraints=int(ngv),
        stats=flat, evaluate=evaluate, message=message)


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


# -- moving a primal point between the IPOPT and the stage-wise NLP ---------------------------
def element_names(bk) -> list[str]:
    """One name per scalar decision variable, in declaration order."""
    out = []
    for v in bk._x:
        base = v.name() if v.numel() == 1 else None
        out += [base] if base is not None else [v[i].name() for i in range(v.numel())]
    return out


def transfer(src_bk, x_src, dst_bk) -> np.ndarray:
    """The primal point ``x_src`` of ``src_bk``'s NLP on ``dst_bk``'s NLP: variables matched by
    name; the stage-wise copies (h per stage, accumulated time, projected-node copies) computed
    from the originals. Raises KeyError when a variable of ``dst_bk`` has no source."""
    src = dict(zip(element_names(src_bk), np.asarray(x_src, float)))
    x = ca.vertcat(*dst_bk._x)
    names = element_names(dst_bk)
    out = np.array([src.get(nm, np.nan) for nm in names])
    L = getattr(dst_bk, "stage_layout", None)
    if L is not None and L.copies:
        fill = np.where(np.isnan(out), 0.0, out)
        fn = ca.Function("copies", [x], [ca.vertcat(*[ca.vec(ca.SX(e)) for _, e in L.copies])])
        vals = _np(fn(fill))
        i = 0
        for v, _ in L.copies:
            b, off = dst_bk._offset[id(v)]
            k = v.numel()
            out[off:off + k] = vals[i:i + k]
            i += k
    missing = [nm for nm, v in zip(names, out) if np.isnan(v)]
    if missing:
        raise KeyError(f"no source for {len(missing)} variables, e.g. {missing[:3]}")
    return out
