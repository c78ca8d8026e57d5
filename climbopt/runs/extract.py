"""From a backend's result to the numbers of a run (SI): nodes, torques, contact forces, the
work of eq. 16 (per actuator and phase), CoT (eq. 15), the power against its bound per phase,
the forces at lift-off, constraint values where they are imposed, the summary."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from climbopt.labels import joint_label
from climbopt.nlp.design import values_si
from climbopt.nlp.result import BackendResult
from climbopt.nlp.stages import Constraint, StageStructure
from climbopt.problem.spec import Spec
from climbopt.runs.bounds import actuator_power, power_load
from climbopt.runs.solution import SCHEMA_VERSION, Solution


@dataclass(frozen=True)
class Checked:
    """A constraint block's values at the solution, in SI: value, bounds and violation."""

    constraint: Constraint
    value: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    violation: np.ndarray


def extract(st: StageStructure, res: BackendResult, spec: Spec, build_seconds: float,
            work_counting: str = "absolute") -> tuple[Solution, list[Checked]]:
    """The Solution of a solve and every constraint block checked at its imposed points.

    ``work_counting`` (the objective's, :meth:`climbopt.plugin.interfaces.Objective.
    work_counting`): how ``cot``, ``work`` and ``work_fraction`` count the work, |tau_i qd_i|
    (eq. 16) or its positive part; ``cot_absolute`` and ``cot_positive`` give both."""
    ocp, m = st.ocp, st.ocp.model
    design = values_si(st, res)  # [design]: the optimum's parameters, for every figure below
    if design:
        m = m.with_params(design)
    nact = len(m.actuated)
    exprs: list[Any] = [ph.h.handle for ph in st.phases]
    for ph in st.phases:
        for nd in ph.nodes:
            exprs += [nd.q, nd.qd]
    for ph in st.phases:
        exprs += ph.tau
    nq = len(exprs)
    quad = st.quad
    for qp in quad:
        exprs += [qp.w, qp.qd, qp.tau]
    nc = len(exprs)
    exprs += [c.expr for c in st.constraints]
    vals = res.values(exprs)
    it = iter(vals[:nq])
    f = ocp.f
    h = [float(next(it).ravel()[0]) * f("s") for _ in st.phases]
    t, Q, QD, PH = [], [], [], []
    t_start = 0.0
    for iph, ph in enumerate(st.phases):
        for nd in ph.nodes:
            Q.append(np.asarray(next(it)).ravel() * ocp.q_scale)
            QD.append(np.asarray(next(it)).ravel() * ocp.qd_scale)
            t.append(t_start + nd.seg * h[iph])
            PH.append(iph)
        t_start += h[iph] * ocp.phases[iph].segments
    TAU, TSEG, SEGPH = [], [], []
    t_start = 0.0
    for iph, ph in enumerate(st.phases):
        for k, _ in enumerate(ph.tau):
            TAU.append(np.asarray(next(it)).ravel() * f("N m"))
            TSEG.append(t_start + k * h[iph])
            SEGPH.append(iph)
        t_start += h[iph] * ocp.phases[iph].segments
    # work per actuator and phase at the quadrature points (eq. 16, tau qd directly): |.| and
    # the positive part; the power where [limits] measures and bounds it
    nph = len(ocp.phases)
    work_abs, work_pos = np.zeros((nph, nact)), np.zeros((nph, nact))
    total_abs, total_pos = np.zeros(nact), np.zeros(nact)  # summed in stride order
    load = np.zeros(nph)
    peak_power = 0.0
    qv = vals[nq:nc]
    for i, qp in enumerate(quad):
        w = float(qv[3 * i].ravel()[0]) * f("s")
        qd = np.asarray(qv[3 * i + 1]).ravel() * ocp.qd_scale
        tau = np.asarray(qv[3 * i + 2]).ravel() * f("N m")
        pw = tau * qd[list(m.sym.act_index)]
        work_abs[qp.phase] += w * np.abs(pw)
        work_pos[qp.phase] += w * np.maximum(pw, 0.0)
        total_abs += w * np.abs(pw)
        total_pos += w * np.maximum(pw, 0.0)
        measured = actuator_power(m, spec.limits.power_at, qd, tau)
        peak_power = max(peak_power, float(np.abs(measured).max()))
        load[qp.phase] = max(load[qp.phase], float(power_load(spec.limits, measured)[0]))
    # constraint values in SI at the points where they are imposed
    checked = []
    max_violation = 0.0
    for c, v in zip(st.constraints, vals[nc:]):
        v = np.asarray(v).ravel()
        fac = np.array([f(u) for u in c.units])
        viol = np.maximum(np.maximum(c.lb - v, v - c.ub), 0.0) * fac
        viol = np.where(np.isnan(viol), np.inf, viol)
        max_violation = max(max_violation, float(viol.max()) if viol.size else 0.0)
        checked.append(Checked(c, v * fac, c.lb * fac, c.ub * fac, viol))
    q_arr, qd_arr, tau_arr = np.array(Q), np.array(QD), np.array(TAU)
    lam = node_forces(st, q_arr, qd_arr, np.array(PH), np.array(t), tau_arr, np.array(TSEG),
                      np.array(SEGPH), m)
    positive = work_counting == "positive"
    by_phase = work_pos if positive else work_abs
    work = total_pos if positive else total_abs
    W = float(work.sum())
    g, dy = m.params["g"], spec.task.jump_height
    weight_height = m.total_mass * g * dy
    durations = [h[i] * ph.segments for i, ph in enumerate(ocp.phases)]
    first_end = len(st.phases[0].nodes) - 1
    summary = {
        "status": res.status, "success": res.status == "optimal",
        "acceptable": res.acceptable, "return_status": res.return_status,
        "message": res.message,
        "cot": W / weight_height, "objective": res.objective,
        "work": dict(zip(m.actuated, work.tolist())),
        "work_fraction": dict(zip(m.actuated, (work / W if W > 0 else work).tolist())),
        "joint_labels": {a: joint_label(a, m.joint_labels) for a in m.actuated},
        "work_total": W, "potential_energy": weight_height,
        "work_counting": work_counting,
        "cot_absolute": float(total_abs.sum()) / weight_height,
        "cot_positive": float(total_pos.sum()) / weight_height,
        "work_by_phase": {ph.name: dict(zip(m.actuated, by_phase[i].tolist()))
                          for i, ph in enumerate(ocp.phases)},
        "work_fraction_by_phase": {ph.name: _shares(m.actuated, by_phase[i])
                                   for i, ph in enumerate(ocp.phases)},
        "power_load_by_phase": {ph.name: float(load[i]) for i, ph in enumerate(ocp.phases)},
        "flight_fraction": sum(d for d, ph in zip(durations, ocp.phases)
                               if not ph.contacts) / sum(durations),
        "stride_time": float(sum(durations)),
        "velocity": dy / float(sum(durations)),
        "liftoff_dx": float(Q[first_end][0] - Q[0][0]),
        "peak_torque": float(np.abs(tau_arr).max()), "peak_power": peak_power,
        "iterations": res.iterations, "restarts": list(res.restarts),
        "build_seconds": build_seconds,
        "solve_seconds": res.solve_seconds, "n_variables": res.n_variables,
        "n_constraints": res.n_constraints, "max_violation": max_violation,
        "final_pose_error": float(np.abs(Q[-1] - (Q[0] + ocp.q_end - ocp.q_start) if design
                                         else Q[-1] - ocp.q_end).max()),
        "phases": [{"name": ph.name, "contacts": list(ph.contacts), "duration": d}
                   for ph, d in zip(ocp.phases, durations)],
        "liftoff_forces": liftoff_forces(ocp, lam, np.array(PH)),
    }
    if design:  # SI, with the bounds the spec gave (MLflow: design.l_tail, ...)
        summary.update(design=design, **design_bounds(spec))
    arrays = {
        "schema_version": np.array(SCHEMA_VERSION), "coordinates": np.array(m.coordinates),
        "actuated": np.array(m.actuated), "t": np.array(t), "q": q_arr, "qd": qd_arr,
        "phase": np.array(PH), "t_seg": np.array(TSEG), "seg_phase": np.array(SEGPH),
        "tau": tau_arr, "lam": lam, "lam_names": np.array(m.contacts),
        "phase_names": np.array([ph.name for ph in ocp.phases]),
        "nlp_x": res.x, "nlp_lam_x": res.lam_x, "nlp_lam_g": res.lam_g,
    }
    return Solution(arrays, summary), checked


def _shares(names, work: np.ndarray) -> dict[str, float]:
    total = float(work.sum())
    return dict(zip(names, (work / total if total > 0 else work).tolist()))


def liftoff_forces(ocp, lam: np.ndarray, ph: np.ndarray) -> dict[str, float]:
    """The contact forces (N, N m) at the last node of the first phase that releases contacts
    (from eq. 10 with its last segment's torque): zero where ``liftoff = "zero"`` imposes it."""
    for iph, phase in enumerate(ocp.phases):
        if phase.released:
            last = np.where(ph == iph)[0][-1]
            rows = ocp.model.sym.rows(phase.contacts)
            return {c: float(lam[last, r]) for c, r in zip(phase.contacts, rows)}
    return {}


def design_bounds(spec: Spec) -> dict[str, dict[str, float]]:
    """``design_min`` and ``design_max``: the bounds of each design variable (SI)."""
    ps = spec.design.params if spec.design is not None else ()
    return {"design_min": {d.name: d.min for d in ps}, "design_max": {d.name: d.max for d in ps}}


def solution_model(model, summary: dict[str, Any]):
    """The model a solution's motion belongs to: ``model`` at the summary's design values
    (a [design] optimum), else ``model`` itself."""
    design = summary.get("design")
    return model.with_params(design) if design else model


def node_forces(st: StageStructure, q, qd, ph, t, tau, t_seg, seg_phase,
                m=None) -> np.ndarray:
    """lam at the nodes from eq. 10, with the torque of the segment the node starts (or, for a
    phase's last node, ends); NaN where a constraint is inactive. ``m``: the model (default
    the OCP's; a design optimum's, climbopt.nlp.design)."""
    m = st.ocp.model if m is None else m
    lam = np.full((len(t), len(m.contacts)), np.nan)
    for i in range(len(t)):
        phase = st.ocp.phases[ph[i]]
        if not phase.contacts:
            continue
        segs = np.where(seg_phase == ph[i])[0]
        k = segs[np.searchsorted(t_seg[segs], t[i] + 1e-15, side="right") - 1]
        _, lm = m.forward_dynamics(q[i], qd[i], tau[k], phase.contacts)
        lam[i, m.sym.rows(phase.contacts)] = lm
    return lam


def active_report(checked: list[Checked], tol: float = 1e-6) -> dict[str, Any]:
    """Which torque, power, force and wall limits are hit, per phase."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for ch in checked:
        c, v, lb, ub = ch.constraint, ch.value, ch.lb, ch.ub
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
