"""The multiphase assembly every segment-wise transcription shares (written once, against the
backend verbs, so that it runs on every backend).

A transcription plugin subclasses :class:`SegmentTranscription` and implements ``segment``: how
one segment's end state follows from its start state under a constant torque, and at which
interior points (with quadrature weights) the path constraints are imposed. This class does the
rest, identically for every transcription: free step h per phase with sum_n h(n) M(n) = dt,
piecewise-constant torques, continuity, the power slacks of eq. 17, the force and wall bounds,
lift-off, the plastic impact (eq. 12-14), and the boundary poses at rest.

Everything here is in the OCP's internal units; every recorded Check carries its rows' SI units.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from climbopt.plugin.interfaces import Backend, Transcription
from climbopt.problem.ocp import OCP, PhaseOCP


def vsum(v, n: int):
    """Sum of the n entries of a backend vector."""
    out = v[0]
    for i in range(1, n):
        out = out + v[i]
    return out


@dataclass
class Check:
    """One imposed constraint block: expression rows with bounds, the SI unit of each row."""

    tag: str
    kind: str
    phase: str
    expr: Any
    lb: np.ndarray
    ub: np.ndarray
    units: list[str]


@dataclass
class Point:
    """An interior point of a segment where path constraints and quadrature are evaluated."""

    q: Any
    qd: Any
    lam: Any | None
    weight: float  # quadrature weight as a fraction of h
    frac: float  # position in the segment, 0..1


@dataclass
class SegmentOut:
    q_end: Any
    qd_end: Any
    points: list[Point]


@dataclass
class QuadPoint:
    phase: int
    seg: int
    w: Any  # internal time weight h * B_j
    q: Any
    qd: Any
    tau: Any
    s_plus: Any
    s_minus: Any


@dataclass
class Node:
    phase: int
    seg: int
    q: Any
    qd: Any


@dataclass
class Discretization:
    ocp: OCP
    h: list[Any] = field(default_factory=list)
    nodes: list[list[Node]] = field(default_factory=list)
    tau: list[list[Any]] = field(default_factory=list)
    quad: list[QuadPoint] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)
    projections: list[Any] = field(default_factory=list)  # (phase, mu, nu) per stance node
    impacts: list[tuple[int, Any, Any, Any]] = field(default_factory=list)  # phase, q, qd-, qd+
    roles: list[tuple[Any, tuple]] = field(default_factory=list)  # (variable, role)


class SegmentContext:
    """What a transcription's ``segment`` sees; ``var`` and ``impose`` record roles and checks."""

    def __init__(self, kit: SegmentTranscription, bk: Backend, ocp: OCP, disc: Discretization,
                 iph: int, phase: PhaseOCP, k: int, q0, qd0, tau, h, p):
        self.kit, self.bk, self.ocp, self.disc = kit, bk, ocp, disc
        self.iph, self.phase, self.k = iph, phase, k
        self.q0, self.qd0, self.tau, self.h, self.p = q0, qd0, tau, h, p
        self.n = ocp.model.n
        self.nc = len(phase.contacts)
        self.dyn = ocp.model.sym.dynamics_residual(phase.contacts)
        self.tag = f"{phase.name}/{k}"
        self.dyn_units = (ocp.coord_units + ocp.momentum_units
                          + ocp.contact_units(phase.contacts, "rate"))

    def var(self, name: str, n: int, role: tuple, lb=-np.inf, ub=np.inf, init=0.0):
        v = self.bk.variable(f"{self.tag}/{name}", n, lb, ub, init, tag=f"{self.tag}/{name}")
        self.disc.roles.append((v, (role[0], self.iph, (self.k + role[1]) / self.phase.segments)))
        return v

    def impose(self, expr, rows: int, kind: str, units: list[str], lb=0.0, ub=0.0, sub=""):
        self.kit.impose(self.bk, self.disc, expr, rows, f"{self.tag}/{kind}{sub}", kind,
                        self.phase.name, units, lb, ub)


class SegmentTranscription(Transcription):
    """Base of segment-wise transcriptions (collocation, multiple shooting)."""

    @abstractmethod
    def segment(self, ctx: SegmentContext) -> SegmentOut:
        """Discretise one segment: create its internal variables and equations through
        ``ctx.var`` / ``ctx.impose`` and return its end state and interior points."""

    # ------------------------------------------------------------------------------------------
    @staticmethod
    def impose(bk, disc, expr, rows, tag, kind, phase, units, lb=0.0, ub=0.0):
        lb = np.broadcast_to(np.asarray(lb, float), (rows,)).copy()
        ub = np.broadcast_to(np.asarray(ub, float), (rows,)).copy()
        bk.constraint(expr, lb, ub, tag=tag)
        disc.checks.append(Check(tag, kind, phase, expr, lb, ub, list(units)))

    def transcribe(self, ocp: OCP, bk: Backend) -> Discretization:
        stagewise = getattr(bk, "stagewise", None)  # a stage-structured solver (docs/fatrop.md)
        if stagewise is not None:
            return stagewise(self, ocp)
        n = ocp.model.n
        disc = Discretization(ocp)
        p = bk.parameter("p", ocp.p)
        dt = ocp.dt

        def record(v, role):
            disc.roles.append((v, role))
            return v

        def node_vars(iph, ph, k, lb_q=-np.inf, ub_q=np.inf, lb_qd=-np.inf, ub_qd=np.inf):
            frac = k / ph.segments
            q = record(bk.variable(f"{ph.name}/{k}/q", n, lb_q, ub_q, 0.0, f"{ph.name}/{k}/q"),
                       ("q", iph, frac))
            qd = record(bk.variable(f"{ph.name}/{k}/qd", n, lb_qd, ub_qd, 0.0,
                                    f"{ph.name}/{k}/qd"), ("qd", iph, frac))
            return q, qd

        q0i, qd0 = ocp.qi(ocp.q_start), np.zeros(n)
        q, qd = node_vars(0, ocp.phases[0], 0, q0i, q0i, qd0, qd0)
        h_total = 0
        for iph, ph in enumerate(ocp.phases):
            M = ph.segments
            lo, hi, h0 = self.step_bounds(ocp, ph)
            h = record(bk.variable(f"{ph.name}/h", 1, lo, hi, h0, f"{ph.name}/h"),
                       ("h", iph, 0.0))
            disc.h.append(h)
            h_total = h_total + h * M
            if iph > 0 and ph.added:  # plastic impact into this phase's contacts (eq. 12-14)
                qd = self._impact(bk, ocp, disc, iph, ph, q, qd, p)
            nodes = [Node(iph, 0, q, qd)]
            taus = []
            for k in range(M):
                tau = self.torque(bk, disc, iph, ph, k)
                taus.append(tau)
                ctx = SegmentContext(self, bk, ocp, disc, iph, ph, k, q, qd, tau, h, p)
                out = self.segment(ctx)
                for j, pt in enumerate(out.points):
                    self.point_constraints(bk, disc, iph, ph, k, j, pt, tau, h, p)
                q_prev = q
                q, qd = node_vars(iph, ph, k + 1)
                if ph.contacts:
                    self._projected_continuity(bk, ocp, disc, ph, k, q, qd, out, q_prev, p)
                else:
                    self.impose(bk, disc, q - out.q_end, n, f"{ph.name}/{k}/continuity_q",
                                "continuity", ph.name, ocp.coord_units)
                    self.impose(bk, disc, qd - out.qd_end, n, f"{ph.name}/{k}/continuity_qd",
                                "continuity", ph.name, ocp.rate_units)
                if k + 1 < M:
                    self._wall(bk, ocp, disc, ph, q, p, f"{ph.name}/{k + 1}")
                nodes.append(Node(iph, k + 1, q, qd))
            disc.nodes.append(nodes)
            disc.tau.append(taus)
            if ph.released:
                self._liftoff(bk, ocp, disc, iph, ph, q, qd, taus[-1], p)
        self.impose(bk, disc, h_total - dt, 1, "stride_time", "stride_time", "all", ["s"])
        self._final_rest(bk, ocp, disc, q, qd)
        return disc

    # -- pieces -----------------------------------------------------------------------------------
    @staticmethod
    def step_bounds(ocp, ph) -> tuple[float, float, float]:
        """(lower, upper, initial) bound of a phase's step h, internal units: at least 1 % of
        the mean step dt / (all segments), at most the whole stride in this phase."""
        mean = ocp.dt / sum(q.segments for q in ocp.phases)
        return 0.01 * mean, ocp.dt / ph.segments, mean

    @staticmethod
    def torque(bk, disc, iph, ph, k):
        """Segment ``k``'s piecewise-constant torque tau, bounded by |tau_i| <= tau_max, with
        its role and its torque check."""
        ocp = disc.ocp
        nact = len(ocp.model.actuated)
        tmax = ocp.spec.limits.torque_max / ocp.f("N m")
        tag = f"{ph.name}/{k}/tau"
        tau = bk.variable(tag, nact, -tmax, tmax, 0.0, tag)
        disc.roles.append((tau, ("tau", iph, k / ph.segments)))
        disc.checks.append(Check(f"{ph.name}/{k}/torque", "torque", ph.name, tau,
                                 np.full(nact, -tmax), np.full(nact, tmax), ["N m"] * nact))
        return tau

    def point_constraints(self, bk, disc, iph, ph, k, j, pt, tau, h, p):
        """Everything imposed at one interior point ``pt`` of segment ``k`` (shared by every
        assembly of the NLP): the slacks of eq. 17 (s+ - s- = tau_i qd_i, s+, s- >= 0), the
        power limit (per actuator on s+ + s-, or their sum), the contact-force bounds, the wall
        clearance of the free wall points, and the point's quadrature entry (weight h B_j)."""
        ocp = disc.ocp
        m = ocp.model
        act, nact = m.sym.act_index, len(m.actuated)
        lim = ocp.spec.limits
        pmax = lim.power_max / ocp.f("W")
        shared = lim.power_limit == "shared"
        M = ph.segments
        cx = ocp.contact_units(ph.contacts, "force")
        tagp = f"{ph.name}/{k}/{j}"
        ub_s = pmax if not shared else np.inf
        sp = bk.variable(f"{tagp}/s+", nact, 0.0, ub_s, 0.0, f"{tagp}/s+")
        disc.roles.append((sp, ("s", iph, (k + pt.frac) / M)))
        sm = bk.variable(f"{tagp}/s-", nact, 0.0, ub_s, 0.0, f"{tagp}/s-")
        disc.roles.append((sm, ("s", iph, (k + pt.frac) / M)))
        power = [tau[i] * pt.qd[act[i]] for i in range(nact)]
        for i in range(nact):  # eq. 17: s+ - s- = tau_i qd_i
            self.impose(bk, disc, sp[i] - sm[i] - power[i], 1,
                        f"{tagp}/slack/{m.actuated[i]}", "slack", ph.name, ["W"])
        if shared:
            self.impose(bk, disc, vsum(sp + sm, nact), 1, f"{tagp}/power", "power",
                        ph.name, ["W"], -np.inf, pmax)
        else:
            disc.checks.append(Check(f"{tagp}/power", "power", ph.name, sp + sm,
                                     np.zeros(nact), np.full(nact, pmax), ["W"] * nact))
        if pt.lam is not None:
            for ic, c in enumerate(ph.contacts):
                lo = ocp.force_min.get(c, -np.inf)
                hi = ocp.force_max.get(c, np.inf)
                if np.isfinite(lo) or np.isfinite(hi):
                    fu = ocp.f(cx[ic])
                    self.impose(bk, disc, pt.lam[ic], 1, f"{tagp}/force/{c}", "force",
                                ph.name, [cx[ic]], lo / fu, hi / fu)
        self._wall(bk, ocp, disc, ph, pt.q, p, tagp)
        disc.quad.append(QuadPoint(iph, k, h * pt.weight, pt.q, pt.qd, tau, sp, sm))

    def _wall(self, bk, ocp, disc, ph, q, p, tag):
        if ph.free_wall_points:
            w = ph.free_wall_points
            x = bk.apply(ocp.model.sym.point_x(w), q, p)
            self.impose(bk, disc, x, len(w), f"{tag}/wall", "wall", ph.name, ["m"] * len(w),
                        0.0, np.inf)

    def _projected_continuity(self, bk, ocp, disc, ph, k, q, qd, out, q_prev, p):
        """Stance continuity with the contacts held exactly at every node (see
        :meth:`climbopt.mechanics.derive.SymbolicModel.projection_residual`)."""
        n, kc = ocp.model.n, len(ph.contacts)
        tag = f"{ph.name}/{k}"
        mu = bk.variable(f"{tag}/mu", kc, tag=f"{tag}/projection_q")
        nu = bk.variable(f"{tag}/nu", kc, tag=f"{tag}/projection_qd")
        disc.projections.append((ph.name, mu, nu))
        r = bk.apply(ocp.model.sym.projection_residual(ph.contacts), q, qd, out.q_end,
                     out.qd_end, q_prev, mu, nu, p)
        self.impose(bk, disc, r, 2 * n + 2 * kc, f"{tag}/continuity", "continuity", ph.name,
                    ocp.coord_units + ocp.rate_units + ocp.contact_units(ph.contacts, "value")
                    + ocp.contact_units(ph.contacts, "rate"))

    def _impact(self, bk, ocp, disc, iph, ph, q, qd_minus, p):
        n, k = ocp.model.n, len(ph.contacts)
        qd_plus = bk.variable(f"{ph.name}/impact/qd+", n, tag=f"{ph.name}/impact/qd+")
        disc.roles.append((qd_plus, ("qd", iph, 0.0)))
        Lam = bk.variable(f"{ph.name}/impact/impulse", k, tag=f"{ph.name}/impact/impulse")
        r = bk.apply(ocp.model.sym.impact_residual(ph.contacts), q, qd_minus, qd_plus, Lam, p)
        self.impose(bk, disc, r, n + k, f"{ph.name}/impact", "impact", ph.name,
                    ocp.momentum_units + ocp.contact_units(ph.contacts, "rate"))
        # the landing contacts sit where the final pose has them
        cf = ocp.model.sym.constraint_values(ph.added)
        target = np.asarray(cf(ocp.qi(ocp.q_end), ocp.p)).ravel()
        self.impose(bk, disc, bk.apply(cf, q, p) - target, len(ph.added),
                    f"{ph.name}/touchdown", "touchdown", ph.name,
                    ocp.contact_units(ph.added, "value"))
        disc.impacts.append((iph, q, qd_minus, qd_plus))
        return qd_plus

    def _liftoff(self, bk, ocp, disc, iph, ph, q, qd, tau, p):
        n, k = ocp.model.n, len(ph.contacts)
        qdd = bk.variable(f"{ph.name}/liftoff/qdd", n, tag=f"{ph.name}/liftoff/qdd")
        lb = np.array([0.0 if c in ph.released else -np.inf for c in ph.contacts])
        lam = bk.variable(f"{ph.name}/liftoff/lam", k, lb, -lb, 0.0, f"{ph.name}/liftoff/lam")
        r = bk.apply(ocp.model.sym.liftoff_residual(ph.contacts), q, qd, tau, qdd, lam, p)
        self.impose(bk, disc, r, n + k, f"{ph.name}/liftoff", "liftoff", ph.name,
                    ["N"] * 2 + ["N m"] * (n - 2) + ocp.contact_units(ph.contacts, "rate"))

    def _final_rest(self, bk, ocp, disc, q, qd):
        N = ocp.rest_projector()
        qe = ocp.qi(ocp.q_end)
        nr = N.shape[1]
        n = ocp.model.n
        # N^T (q - q_end) = 0 and N^T qd = 0. A row mixes lengths and angles, so its violation is
        # reported in the unit with the larger SI factor (rad, rad/s): an upper bound.
        rows_q = [sum(float(N[i, j]) * (q[i] - float(qe[i])) for i in range(n))
                  for j in range(nr)]
        rows_qd = [sum(float(N[i, j]) * qd[i] for i in range(n)) for j in range(nr)]
        for j in range(nr):
            self.impose(bk, disc, rows_q[j], 1, f"final/pose/{j}", "final_pose", "final",
                        ["rad"])
            self.impose(bk, disc, rows_qd[j], 1, f"final/rest/{j}", "final_rest", "final",
                        ["rad/s"])
