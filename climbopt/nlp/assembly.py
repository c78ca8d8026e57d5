"""The multiphase assembly every segment-wise transcription shares (written once, against the
backend verbs, so that it runs on every backend), recorded as a :class:`StageStructure`.

A transcription plugin subclasses :class:`SegmentTranscription` and implements ``segment``: how
one segment's end state follows from its start state under a constant torque, and at which
interior points (with quadrature weights) the path constraints are imposed. The assembly does
the rest, identically for every transcription: a free step h per phase with
sum_n h(n) M(n) = dt, piecewise-constant torques, continuity, the power slacks of eq. 17, the
force and wall bounds, lift-off, the plastic impact (eq. 12-14), and the boundary poses at rest.
Every block it declares is recorded with its stage and kind (:mod:`climbopt.nlp.stages`).

Everything here is in the OCP's internal units; every recorded constraint carries its rows' SI
units.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from climbopt.nlp import design
from climbopt.nlp.boundary import BoundaryRows
from climbopt.nlp.limits import LimitRows
from climbopt.nlp.stages import Node, PhaseBlock, QuadPoint, Stage, StageStructure, bound_rows
from climbopt.plugin.interfaces import Backend, Transcription
from climbopt.problem.ocp import OCP, PhaseOCP


@dataclass
class InteriorPoint:
    """A point inside a segment where path constraints and quadrature are evaluated."""

    q: Any
    qd: Any
    lam: Any | None
    weight: float  # quadrature weight as a fraction of h
    frac: float  # position in the segment, 0..1


@dataclass
class SegmentOut:
    q_end: Any
    qd_end: Any
    points: list[InteriorPoint]


def covered(points: list[InteriorPoint], frac: float) -> tuple[bool, bool]:
    """(power, forces): whether a piece's point at ``frac`` (0 its start, 1 its end) still
    needs its power and force rows, i.e. no interior point of the transcription sits there
    (with its contact forces, for the forces)."""
    at = [pt for pt in points if abs(pt.frac - frac) < 1e-12]
    return not at, not any(pt.lam is not None for pt in at)


class SegmentContext:
    """What a transcription's ``segment`` sees: the segment's start node ``q0``, ``qd0``, its
    torque ``tau``, step ``h`` and the parameters ``p`` (backend expressions); ``var`` and
    ``impose`` declare the segment's own variables and equations; ``apply`` evaluates a
    morphology Function on backend expressions."""

    def __init__(self, asm: Assembly, stage: Stage, phase: PhaseOCP, q0, qd0, tau, h):
        self.asm, self.stage = asm, stage
        self.backend, self.ocp = asm.backend, asm.ocp
        self.iph, self.phase, self.k = stage.phase, phase, stage.seg
        self.q0, self.qd0, self.tau, self.h, self.p = q0, qd0, tau, h, asm.p
        self.resolution = stage.resolution  # what this piece holds (transcription's keys)
        self.n = self.ocp.model.n
        self.nc = len(phase.contacts)
        self.dyn = self.ocp.model.sym.dynamics_residual(phase.contacts)
        self.tag = f"{phase.name}/{self.k}"
        self.dyn_units = (self.ocp.coord_units + self.ocp.momentum_units
                          + self.ocp.contact_units(phase.contacts, "rate"))

    def apply(self, fn, *args):
        return self.backend.apply(fn, *args)

    def var(self, name: str, n: int, role: tuple[str, float], lb=-np.inf, ub=np.inf, init=0.0):
        """A variable of this segment; ``role`` = (kind, position in the segment 0..1)."""
        frac = (self.k + role[1]) / self.phase.segments
        return self.asm.variable(f"{self.tag}/{name}", n, role[0], self.iph, frac,
                                 self.stage.index, lb, ub, init)

    def impose(self, expr, rows: int, kind: str, units: list[str], lb=0.0, ub=0.0, sub=""):
        self.asm.impose(expr, rows, f"{self.tag}/{kind}{sub}", kind, self.phase.name, units,
                        self.stage.index, lb, ub)


class SegmentTranscription(Transcription):
    """Base of segment-wise transcriptions (collocation, multiple shooting)."""

    @abstractmethod
    def segment(self, ctx: SegmentContext) -> SegmentOut:
        """Discretise one segment: create its internal variables and equations through
        ``ctx.var`` / ``ctx.impose`` and return its end state and interior points."""

    def resolution(self) -> dict[str, Any]:
        """What one constant-torque piece holds by default (the state resolution, recorded per
        stage, e.g. ``intervals``); ``segment`` reads the stage's own from ``ctx.resolution``."""
        return {}

    def transcribe(self, ocp: OCP, backend: Backend,
                   refine: Mapping[tuple[int, int], Mapping[str, Any]] | None = None
                   ) -> StageStructure:
        """The NLP on ``backend``; ``refine`` overrides the resolution of single segments,
        keyed by (phase index, segment index)."""
        return Assembly(self, ocp, backend, refine).run()


class Assembly(LimitRows, BoundaryRows):
    """One assembly of the multiphase NLP on one backend, recorded in ``self.st``."""

    def __init__(self, transcription: SegmentTranscription, ocp: OCP, backend: Backend,
                 refine: Mapping[tuple[int, int], Mapping[str, Any]] | None = None):
        self.transcription, self.ocp, self.backend = transcription, ocp, backend
        self.refine = dict(refine or {})
        self.st = StageStructure(ocp)
        self.p = None
        self.q_end: Any = None  # the final pose, internal units (an expression with [design])

    # -- recording verbs ---------------------------------------------------------------------
    def variable(self, name, n, role, phase, frac, stage, lb=-np.inf, ub=np.inf, init=0.0):
        v = self.backend.variable(name, n, lb, ub, init, tag=name)
        self.st.add_variable(name, v, n, role, phase, frac, stage)
        return v

    def impose(self, expr, rows, tag, kind, phase, units, stage, lb=0.0, ub=0.0):
        lb, ub = bound_rows(lb, rows), bound_rows(ub, rows)
        self.backend.constraint(expr, lb, ub, tag=tag)
        self.st.add_constraint(tag, kind, phase, expr, lb, ub, units, True, stage)

    def check(self, expr, tag, kind, phase, units, stage, lb, ub):
        """A bound already held by variable bounds, recorded to be checked and reported."""
        self.st.add_constraint(tag, kind, phase, expr, lb, ub, units, False, stage)

    def node(self, iph, ph, k, lb_q=-np.inf, ub_q=np.inf, lb_qd=-np.inf, ub_qd=np.inf):
        n, frac = self.ocp.model.n, k / ph.segments
        q = self.variable(f"{ph.name}/{k}/q", n, "q", iph, frac, None, lb_q, ub_q)
        qd = self.variable(f"{ph.name}/{k}/qd", n, "qd", iph, frac, None, lb_qd, ub_qd)
        return q, qd

    def new_stage(self, kind, iph, seg, start: Node, **kw) -> Stage:
        s = Stage(len(self.st.stages), kind, iph, seg, start, **kw)
        self.st.stages.append(s)
        if kind == "segment":
            self.st.phases[iph].stages.append(s.index)
        return s

    # -- the NLP --------------------------------------------------------------------------------
    def run(self) -> StageStructure:
        ocp, st, n = self.ocp, self.st, self.ocp.model.n
        self.p = st.p = design.parameters(self)  # design variables in p ([design])
        q, qd = design.start_node(self, ocp.phases[0])
        self.q_end = design.end_pose(self, q)
        h_total = 0
        resolution = self.transcription.resolution()
        for iph, ph in enumerate(ocp.phases):
            M = ph.segments
            lo, hi, h0 = self.step_bounds(ph)
            h = self.backend.variable(f"{ph.name}/h", 1, lo, hi, h0, tag=f"{ph.name}/h")
            hv = st.add_variable(f"{ph.name}/h", h, 1, "h", iph, 0.0, None)
            st.phases.append(PhaseBlock(iph, ph, hv))
            h_total = h_total + h * M
            if iph > 0 and ph.added:  # plastic impact into this phase's contacts (eq. 12-14)
                qd = self.impact(iph, ph, Node(iph - 1, ocp.phases[iph - 1].segments, q, qd))
            block = st.phases[iph]
            block.nodes.append(Node(iph, 0, q, qd))
            # a node's wall clearance belongs to the segment it starts: create them all first
            stages = [self.new_stage("segment", iph, k, block.nodes[0], h=h,
                                     continuity="projected" if ph.contacts else "explicit",
                                     resolution={**resolution, **self.refine.get((iph, k), {})})
                      for k in range(M)]
            for k, stage in enumerate(stages):
                stage.start = block.nodes[k]
                tau = self.torque(stage, ph)
                block.tau.append(tau)
                ctx = SegmentContext(self, stage, ph, q, qd, tau, h)
                out = self.transcription.segment(ctx)
                # a piece's first or last point that is an interior point of the transcription
                # (explicit RK's first stage, Radau's last) holds its bounds already: a second
                # copy of an active row would make the constraints linearly dependent
                ends = [covered(out.points, 0.0), covered(out.points, 1.0)]
                if ocp.spec.limits.piece_starts:
                    self.piece_start(stage, ph, q, qd, tau, *ends[0])
                # a point on the lift-off node has the lift-off's forces (zero, or bounded by the
                # lift-off rows): its own rows would contradict or repeat them
                held = self.liftoff_held(ph) if k + 1 == M and ph.released else ()
                for j, pt in enumerate(out.points):
                    end = abs(pt.frac - 1.0) < 1e-12
                    self.point_constraints(stage, ph, j, pt, tau, h, held if end else (),
                                           self.end_clearance(iph, k) if end else None)
                q_prev = q
                q, qd = self.node(iph, ph, k + 1)
                if ocp.spec.limits.piece_ends:
                    power, forces = ends[1]
                    self.piece_end(stage, ph, q, qd, tau, power,
                                   forces and not (k + 1 == M and ph.released))
                if ph.contacts:
                    self.projected_continuity(stage, ph, q, qd, out, q_prev)
                else:
                    self.impose(q - out.q_end, n, f"{ph.name}/{k}/continuity_q", "continuity",
                                ph.name, ocp.coord_units, stage.index)
                    self.impose(qd - out.qd_end, n, f"{ph.name}/{k}/continuity_qd",
                                "continuity", ph.name, ocp.rate_units, stage.index)
                    stage.closing += st.constraints[-2:]
                if k + 1 < M:
                    self.wall(stages[k + 1], ph, q, f"{ph.name}/{k + 1}")
                block.nodes.append(Node(iph, k + 1, q, qd))
                stage.end = block.nodes[-1]
            if ph.released:
                self.liftoff(stages[-1], ph, q, qd, block.tau[-1])
        lo, hi = ocp.dt_bounds  # sum_n h(n) M(n) = dt, or within the free stride time's bounds
        self.impose(h_total - ocp.dt, 1, "stride_time", "stride_time", "all", ["s"], None,
                    lo - ocp.dt, hi - ocp.dt)
        self.final_rest(q, qd)
        return st

    # -- pieces -----------------------------------------------------------------------------------
    def step_bounds(self, ph: PhaseOCP) -> tuple[float, float, float]:
        """(lower, upper, initial) bound of a phase's step h, internal units: at least 1 % of
        the mean step dt / (all segments), at most the whole stride in this phase; all three
        the held duration's step where ``phases.durations`` holds it."""
        ocp = self.ocp
        if ph.duration is not None:
            h = ocp.step_guess(ph)
            return h, h, h
        mean = ocp.dt / sum(q.segments for q in ocp.phases)
        return 0.01 * mean, ocp.dt_bounds[1] / ph.segments, ocp.step_guess(ph)

    def torque(self, stage: Stage, ph: PhaseOCP):
        """The segment's piecewise-constant torque tau, bounded by |tau_i| <= tau_max."""
        ocp = self.ocp
        nact = len(ocp.model.actuated)
        tmax = ocp.spec.limits.torque_max / ocp.f("N m")
        k = stage.seg
        tau = self.variable(f"{ph.name}/{k}/tau", nact, "tau", stage.phase, k / ph.segments,
                            stage.index, -tmax, tmax)
        stage.tau = tau
        self.check(tau, f"{ph.name}/{k}/torque", "torque", ph.name, ["N m"] * nact,
                   stage.index, -tmax, tmax)
        return tau

    def end_clearance(self, iph: int, k: int) -> tuple[str, ...]:
        """The wall rows a transcription's point on segment ``k``'s end node needs: none where
        the node has its own (every node inside the phase), and at the phase's last node only
        the shapes the next phase still keeps out of the wall. The others the next phase's
        contacts hold on the wall (the touchdown rows), and a second row on the same x makes
        the constraints linearly dependent: on the nominal climb at 8 substeps their
        multipliers reached 1e4 - 6e4 (docs/accuracy.md, "Multiple shooting at many
        substeps")."""
        ph, phases = self.ocp.phases[iph], self.ocp.phases
        if k + 1 < ph.segments:
            return ()
        if iph + 1 < len(phases):
            return tuple(w for w in ph.clearance if w in phases[iph + 1].clearance)
        return ph.clearance

    def point_constraints(self, stage: Stage, ph: PhaseOCP, j: int, pt: InteriorPoint, tau, h,
                          held: tuple[str, ...] = (), clearance: tuple[str, ...] | None = None):
        """Everything imposed at one interior point ``pt`` of a segment: the slacks of eq. 17
        (s+ - s- = tau_i qd_i, s+, s- >= 0), the power limit (:meth:`power_bound`), the
        contact-force bounds (:meth:`force_rows`; none for the contacts in ``held``, whose
        forces other rows hold there), the wall clearance of the phase's shapes (of
        ``clearance`` instead where given: :meth:`end_clearance`), and the point's quadrature
        entry (weight h B_j)."""
        ocp = self.ocp
        m = ocp.model
        act, nact = m.sym.act_index, len(m.actuated)
        lim = ocp.spec.limits
        pmax = lim.power_max / ocp.f("W")
        k, M, s = stage.seg, ph.segments, stage.index
        tagp = f"{ph.name}/{k}/{j}"
        # the per-actuator bound at the motor is the slacks' own bounds (s+ <= P_max, and
        # s- <= P_max when braking counts too)
        motor = lim.power_at == "motor"
        per = motor and lim.power_limit != "shared"
        two_sided = lim.power_bound == "two_sided"
        frac = (k + pt.frac) / M
        power = [tau[i] * pt.qd[act[i]] for i in range(nact)]
        sp, sm = self.slacks(stage, ph, tagp, power, frac, pmax if per else np.inf,
                             pmax if per and two_sided else np.inf)
        self.power_bound(stage, ph, tagp, pt.qd, tau, frac, (sp, sm) if motor else None)
        if pt.lam is not None:
            self.force_rows(stage, ph, pt.lam, tagp, skip=held)
        self.wall(stage, ph, pt.q, tagp, clearance)
        stage.quad.append(QuadPoint(s, stage.phase, k, h * pt.weight, pt.q, pt.qd, tau, sp, sm))

    def piece_start(self, stage: Stage, ph: PhaseOCP, q, qd, tau, power=True, forces=True):
        """The power and contact-force bounds at the piece's first point, under its own torque
        (``limits.piece_starts``): the power bound (:meth:`power_bound`, through slacks when
        shared), and the contact forces of eq. 10 there (variables qdd, lam held by
        M qdd = f_cg + u + J^T lam, J qdd + Jdot qd = 0) within their bounds."""
        frac = stage.seg / ph.segments
        tag = f"{ph.name}/{stage.seg}/start"
        if power:
            self.power_bound(stage, ph, tag, qd, tau, frac)
        if not forces or not ph.contacts or not self.bounds_forces(ph):
            return
        _, lam = self.contact_state(stage, ph, q, qd, tau, tag, frac, "start_lam", "dynamics")
        self.force_rows(stage, ph, lam, tag)

    def piece_end(self, stage: Stage, ph: PhaseOCP, q, qd, tau, power=True, forces=True):
        """The power and contact-force bounds at the piece's last point (the node that ends it),
        under its own torque (``limits.piece_ends``): under a constant torque a joint speeds
        up, so the push's power |tau_i qd_i| and the tail's force peak there (docs/accuracy.md,
        "Where the bounds break"). ``forces`` is false for a phase's last piece before
        lift-off, whose forces the lift-off rows hold already (:meth:`liftoff`)."""
        frac = (stage.seg + 1) / ph.segments
        tag = f"{ph.name}/{stage.seg}/end"
        if power:
            self.power_bound(stage, ph, tag, qd, tau, frac)
        if not forces or not ph.contacts or not self.bounds_forces(ph):
            return
        _, lam = self.contact_state(stage, ph, q, qd, tau, tag, frac, "end_lam", "dynamics",
                                    qdd_role="end_qdd")
        self.force_rows(stage, ph, lam, tag)

    def contact_state(self, stage: Stage, ph: PhaseOCP, q, qd, tau, tag: str, frac: float,
                      role: str, kind: str, lb=-np.inf, ub=np.inf, qdd_role="qdd"):
        """Variables qdd, lam held by eq. 6 + 9 at one state under torque ``tau`` (roles
        ``qdd_role`` and ``role``: a node's end-of-piece pair under the piece's torque is not
        the next piece's start pair)."""
        ocp, s = self.ocp, stage.index
        m = ocp.model
        nc, n = len(ph.contacts), m.n
        qdd = self.variable(f"{tag}/qdd", n, qdd_role, stage.phase, frac, s)
        lam = self.variable(f"{tag}/lam", nc, role, stage.phase, frac, s, lb, ub)
        r = self.backend.apply(m.sym.liftoff_residual(ph.contacts), q, qd, tau, qdd, lam, self.p)
        self.impose(r, n + nc, tag if kind == "liftoff" else f"{tag}/dynamics", kind, ph.name,
                    ["N"] * 2 + ["N m"] * (n - 2) + ocp.contact_units(ph.contacts, "rate"), s)
        return qdd, lam

    def wall(self, stage: Stage, ph: PhaseOCP, q, tag: str,
             clearance: tuple[str, ...] | None = None):
        """x >= 0 at ``q`` for every shape the phase keeps out of the wall (``clearance``)."""
        w = ph.clearance if clearance is None else clearance
        if w:
            x = self.backend.apply(self.ocp.model.sym.clearance(w), q, self.p)
            self.impose(x, len(w), f"{tag}/wall", "wall", ph.name, ["m"] * len(w), stage.index,
                        0.0, np.inf)

    def projected_continuity(self, stage: Stage, ph: PhaseOCP, q, qd, out: SegmentOut, q_prev):
        """Stance continuity with the contacts held exactly at every node (see
        :meth:`climbopt.mechanics.derive.SymbolicModel.projection_residual`)."""
        ocp = self.ocp
        n, kc, s = ocp.model.n, len(ph.contacts), stage.index
        tag = f"{ph.name}/{stage.seg}"
        frac = (stage.seg + 1) / ph.segments
        mu = self.backend.variable(f"{tag}/mu", kc, tag=f"{tag}/projection_q")
        self.st.add_variable(f"{tag}/mu", mu, kc, "mu", stage.phase, frac, s)
        nu = self.backend.variable(f"{tag}/nu", kc, tag=f"{tag}/projection_qd")
        self.st.add_variable(f"{tag}/nu", nu, kc, "nu", stage.phase, frac, s)
        r = self.backend.apply(ocp.model.sym.projection_residual(ph.contacts), q, qd, out.q_end,
                               out.qd_end, q_prev, mu, nu, self.p)
        self.impose(r, 2 * n + 2 * kc, f"{tag}/continuity", "continuity", ph.name,
                    ocp.coord_units + ocp.rate_units + ocp.contact_units(ph.contacts, "value")
                    + ocp.contact_units(ph.contacts, "rate"), s)
        stage.closing.append(self.st.constraints[-1])
