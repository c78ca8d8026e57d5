"""spec -> model -> OCP -> transcribed NLP -> solved -> numbers (SI).

``Problem(spec)`` builds (symbolic model once per process, NLP per call); ``solve()`` runs the
backend and returns a :class:`climbopt.runs.solution.Solution` with the nodes, torques, contact
forces and the NLP-side figures of the summary (re-simulation is added by
:mod:`climbopt.runs.verify`).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from climbopt.mechanics.model import Model
from climbopt.nlp.guess import apply_guess
from climbopt.nlp.objective_context import ObjectiveContext
from climbopt.plugin.registry import registry
from climbopt.problem.ocp import build_ocp
from climbopt.problem.spec import Spec
from climbopt.runs.solution import SCHEMA_VERSION, Solution


class Problem:
    def __init__(self, spec: Spec):
        t0 = time.perf_counter()
        reg = registry()
        self.spec = spec
        self.morph = reg.get("morphology", spec.morphology.name)()
        self.model = Model(self.morph, spec.morphology.params)
        self.phase_seq = reg.get("phases", spec.phases.name)(spec.phases.options)
        self.ocp = build_ocp(spec, self.model, self.phase_seq.phases())
        self.transcription = reg.get("transcription", spec.transcription.name)(
            spec.transcription.options)
        self.backend = reg.get("backend", spec.backend.name)(spec.backend.options)
        self.objective = reg.get("objective", spec.objective.name)(spec.objective.options)
        self.disc = self.transcription.transcribe(self.ocp, self.backend)
        self.ctx = ObjectiveContext(self.disc, self.backend)
        self.backend.minimize(self.objective.expression(self.ctx))
        apply_guess(spec.initial_guess.strategy, self.disc, self.backend)
        self.build_seconds = time.perf_counter() - t0

    def solve(self, options: dict[str, Any] | None = None, warm_start=None) -> Solution:
        res = self.backend.solve(options or {}, warm_start=warm_start)
        return self.extract(res)

    # ----------------------------------------------------------------------------------------
    def extract(self, res) -> Solution:
        ocp, disc, m = self.ocp, self.disc, self.model
        nact = len(m.actuated)
        exprs: list[Any] = list(disc.h)
        for nodes in disc.nodes:
            for nd in nodes:
                exprs += [nd.q, nd.qd]
        for taus in disc.tau:
            exprs += taus
        nq = len(exprs)
        for qp in disc.quad:
            exprs += [qp.w, qp.qd, qp.tau]
        nc = len(exprs)
        exprs += [c.expr for c in disc.checks]
        vals = res.values(exprs)
        it = iter(vals[:nq])
        f = ocp.f
        h = [float(next(it).ravel()[0]) * f("s") for _ in disc.h]
        t, Q, QD, PH = [], [], [], []
        t_start = 0.0
        for iph, nodes in enumerate(disc.nodes):
            for nd in nodes:
                Q.append(np.asarray(next(it)).ravel() * ocp.q_scale)
                QD.append(np.asarray(next(it)).ravel() * ocp.qd_scale)
                t.append(t_start + nd.seg * h[iph])
                PH.append(iph)
            t_start += h[iph] * ocp.phases[iph].segments
        TAU, TSEG, SEGPH = [], [], []
        t_start = 0.0
        for iph, taus in enumerate(disc.tau):
            for k, _ in enumerate(taus):
                TAU.append(np.asarray(next(it)).ravel() * f("N m"))
                TSEG.append(t_start + k * h[iph])
                SEGPH.append(iph)
            t_start += h[iph] * ocp.phases[iph].segments
        # work per actuator at the quadrature points (eq. 16, |tau qd| directly)
        work = np.zeros(nact)
        peak_power = 0.0
        qv = vals[nq:nc]
        for i in range(len(disc.quad)):
            w = float(qv[3 * i].ravel()[0]) * f("s")
            qd = np.asarray(qv[3 * i + 1]).ravel() * ocp.qd_scale
            tau = np.asarray(qv[3 * i + 2]).ravel() * f("N m")
            pw = np.abs(tau * qd[list(m.sym.act_index)])
            work += w * pw
            peak_power = max(peak_power, float(pw.max()))
        # constraint values in SI at the points where they are imposed
        checks = []
        max_violation = 0.0
        for c, v in zip(disc.checks, vals[nc:]):
            v = np.asarray(v).ravel()
            fac = np.array([f(u) for u in c.units])
            viol = np.maximum(np.maximum(c.lb - v, v - c.ub), 0.0) * fac
            viol = np.where(np.isnan(viol), np.inf, viol)
            max_violation = max(max_violation, float(viol.max()) if viol.size else 0.0)
            checks.append((c, v * fac, c.lb * fac, c.ub * fac, viol))
        self.last_checks = checks
        q_arr, qd_arr, tau_arr = np.array(Q), np.array(QD), np.array(TAU)
        lam = self._node_forces(q_arr, qd_arr, np.array(PH), np.array(t), tau_arr,
                                np.array(TSEG), np.array(SEGPH))
        W = float(work.sum())
        g, dy = m.params["g"], self.spec.task.jump_height
        durations = [h[i] * ph.segments for i, ph in enumerate(ocp.phases)]
        first_end = len(disc.nodes[0]) - 1
        summary = {
            "status": res.status, "success": res.status == "optimal",
            "acceptable": res.acceptable, "return_status": res.return_status,
            "message": res.message,
            "cot": W / (m.total_mass * g * dy), "objective": res.objective,
            "work": dict(zip(m.actuated, work.tolist())),
            "work_fraction": dict(zip(m.actuated, (work / W if W > 0 else work).tolist())),
            "work_total": W, "potential_energy": m.total_mass * g * dy,
            "flight_fraction": sum(d for d, ph in zip(durations, ocp.phases)
                                   if not ph.contacts) / self.spec.task.stride_time,
            "liftoff_dx": float(Q[first_end][0] - Q[0][0]),
            "peak_torque": float(np.abs(tau_arr).max()), "peak_power": peak_power,
            "iterations": res.iterations, "build_seconds": self.build_seconds,
            "solve_seconds": res.solve_seconds, "n_variables": res.n_variables,
            "n_constraints": res.n_constraints, "max_violation": max_violation,
            "final_pose_error": float(np.abs(Q[-1] - ocp.q_end).max()),
            "phases": [{"name": ph.name, "contacts": list(ph.contacts), "duration": d}
                       for ph, d in zip(ocp.phases, durations)],
        }
        arrays = {
            "schema_version": np.array(SCHEMA_VERSION), "coordinates": np.array(m.coordinates),
            "actuated": np.array(m.actuated), "t": np.array(t), "q": q_arr, "qd": qd_arr,
            "phase": np.array(PH), "t_seg": np.array(TSEG), "seg_phase": np.array(SEGPH),
            "tau": tau_arr, "lam": lam, "lam_names": np.array(m.contacts),
            "phase_names": np.array([ph.name for ph in ocp.phases]),
            "nlp_x": res.x, "nlp_lam_x": res.lam_x, "nlp_lam_g": res.lam_g,
        }
        return Solution(arrays, summary)

    def _node_forces(self, q, qd, ph, t, tau, t_seg, seg_phase):
        """lam at the nodes from eq. 10, with the torque of the segment the node starts (or,
        for a phase's last node, ends); NaN where a constraint is inactive."""
        m = self.model
        lam = np.full((len(t), len(m.contacts)), np.nan)
        for i in range(len(t)):
            phase = self.ocp.phases[ph[i]]
            if not phase.contacts:
                continue
            segs = np.where(seg_phase == ph[i])[0]
            k = segs[np.searchsorted(t_seg[segs], t[i] + 1e-15, side="right") - 1]
            _, lm = m.forward_dynamics(q[i], qd[i], tau[k], phase.contacts)
            lam[i, m.sym.rows(phase.contacts)] = lm
        return lam

    def active_report(self, tol: float = 1e-6) -> dict[str, Any]:
        """Which torque, power, force and wall limits are hit, per phase (from the last solve)."""
        out: dict[str, dict[str, dict[str, float]]] = {}
        for c, v, lb, ub, _ in getattr(self, "last_checks", []):
            if c.kind not in ("torque", "power", "force", "wall"):
                continue
            span = np.where(np.isfinite(ub - lb), np.abs(ub - lb), 1.0)
            near = ((np.isfinite(lb) & (v - lb <= tol * np.maximum(span, 1e-12)))
                    | (np.isfinite(ub) & (ub - v <= tol * np.maximum(span, 1e-12))))
            rec = out.setdefault(c.phase, {}).setdefault(c.kind, {"points": 0, "active": 0,
                                                                  "peak_ratio": 0.0})
            rec["points"] += int(v.size)
            rec["active"] += int(near.sum())
            bound = np.where(np.isfinite(ub), np.abs(ub), np.abs(lb))
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.where(bound > 0, np.abs(v) / bound, 0.0)
            rec["peak_ratio"] = max(rec["peak_ratio"], float(np.nanmax(r)) if r.size else 0.0)
        return out
