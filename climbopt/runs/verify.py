"""Verification of a solution by re-simulation (CVODES, stiff BDF, through CasADi).

Each phase is integrated from the NLP's own state at that phase's first node, with the optimal
piecewise-constant torques, under that phase's contact dynamics (eq. 6 + 9 solved for qdd and lam
at every step, i.e. eq. 10; eq. 7 in flight). The deviation from the NLP's nodes is reported per
phase: body position (m, the base's x, y), body angle (rad, phi) and joint rates (rad/s, where
the joints' stiffness shows; docs/paper.md). The peak power of the re-simulated motion (|tau_i
qd_i|, or at the link as ``limits.power_at`` says) is reported beside the power bound, which the
NLP imposes only at its interior points, with the largest value that bound holds along the motion
and the largest excess of a contact force beyond its bounds and friction cones
(:mod:`climbopt.runs.bounds`). The NLP's
pre-impact state mapped through eq. 14 is compared with its post-impact state.

Each phase's integrator is built once per process (time scaled to the segment, s in [0, 1], so
that one integrator serves every segment) from the symbolic model; a segment is one call in C.
It replaced scipy's Radau (15 000 Python-level right-hand-side calls, 1.3 s on the nominal climb;
now about 0.1 s); the two agree on the nominal figures to 1e-6 relative.
"""

from __future__ import annotations

import numpy as np

from climbopt.mechanics.model import Model
from climbopt.runs.bounds import actuator_power, force_excess, power_load
from climbopt.runs.solution import Solution


def resimulate(model: Model, sol: Solution, phases, samples_per_segment: int = 20,
               rtol: float = 1e-8, atol: float = 1e-10, ocp=None) -> dict:
    """Figures of the re-simulation (SI); adds nothing to ``sol`` itself. With the ``ocp``,
    the power is measured as its ``[limits]`` say and the bounds are checked along the motion:
    ``power_load_resim`` (W, the largest value P_max bounds) and ``force_excess_resim`` (N,
    the largest excess of a contact force beyond its bounds and friction cones)."""
    n = model.n
    lim = ocp.spec.limits if ocp is not None else None
    power_at = lim.power_at if lim is not None else "motor"
    load, excess = 0.0, 0.0
    ang = [i for i, u in enumerate(model.coordinate_units()) if u == "rad" and i >= 3]
    t, q, qd, ph = sol.arrays["t"], sol.arrays["q"], sol.arrays["qd"], sol.arrays["phase"]
    tau, seg_ph = sol.arrays["tau"], sol.arrays["seg_phase"]
    by_phase = []
    peak_power = 0.0
    traj_t, traj_x = [], []
    for iph, phase in enumerate(phases):
        nodes = np.where(ph == iph)[0]
        segs = np.where(seg_ph == iph)[0]
        cons = tuple(phase.contacts)
        x = np.concatenate([q[nodes[0]], qd[nodes[0]]])
        err_m = err_rad = err_rate = 0.0
        ok = True
        F = _integrator(model, cons, samples_per_segment, rtol, atol)
        for j, k in enumerate(segs):
            t0, t1 = t[nodes[j]], t[nodes[j + 1]]
            u = tau[k]
            if t1 <= t0:
                continue
            try:
                ys = F(x0=x, u=u, p=np.concatenate([model._p, [t1 - t0]]))["xf"].full()
            except RuntimeError:  # the integrator gave up (e.g. a singular contact system)
                ok = False
                break
            ys = np.hstack([x[:, None], ys])
            if not np.all(np.isfinite(ys)):
                ok = False
                break
            ts = np.linspace(t0, t1, samples_per_segment)
            pw = actuator_power(model, power_at, ys[n:].T, u)
            peak_power = max(peak_power, float(np.abs(pw).max()))
            if lim is not None:
                load = max(load, float(power_load(lim, pw).max()))
                if cons:
                    lam = [model.contact_forces(a, b, u, cons) for a, b in zip(ys[:n].T,
                                                                               ys[n:].T)]
                    excess = max(excess, force_excess(ocp, cons, np.array(lam)))
            traj_t.append(ts)
            traj_x.append(ys.T)
            x = ys[:, -1]
            ref_q, ref_qd = q[nodes[j + 1]], qd[nodes[j + 1]]
            err_m = max(err_m, float(np.hypot(*(x[:2] - ref_q[:2]))))
            err_rad = max(err_rad, float(abs(x[2] - ref_q[2])))
            if ang:
                err_rate = max(err_rate, float(np.abs(x[n:][ang] - ref_qd[ang]).max()))
        if not ok:
            err_m = err_rad = err_rate = float("inf")
        by_phase.append({"phase": phase.name, "resim_error_m": err_m, "resim_error_rad": err_rad,
                         "resim_error_rate": err_rate, "success": ok})
    out = {
        "resim_error_m": max(p["resim_error_m"] for p in by_phase),
        "resim_error_rad": max(p["resim_error_rad"] for p in by_phase),
        "resim_error_rate": max(p["resim_error_rate"] for p in by_phase),
        "resim_by_phase": by_phase,
        "peak_power_resim": peak_power,
        "impact_error": impact_error(model, sol, phases),
    }
    if lim is not None:
        out.update(power_load_resim=load, force_excess_resim=excess)
    out["trajectory"] = (np.concatenate(traj_t) if traj_t else np.zeros(0),
                         np.concatenate(traj_x) if traj_x else np.zeros((0, 2 * n)))
    out.update(penetration(model, out["trajectory"][1][:, :n]))
    return out


def segment_motion(model: Model, sol: Solution, phases, samples: int = 20,
                   rtol: float = 1e-8, atol: float = 1e-10) -> list[dict]:
    """Every segment re-simulated on its own, from the NLP's start node with the segment's
    torque: its phase index, segment index, the sampled q and qd (rows), the torque, and the
    body position (m) and joint-rate (rad/s) errors at its end against the NLP's end node (inf
    where the integrator gave up)."""
    n = model.n
    ang = [i for i, u in enumerate(model.coordinate_units()) if u == "rad" and i >= 3]
    t, q, qd, ph = sol.arrays["t"], sol.arrays["q"], sol.arrays["qd"], sol.arrays["phase"]
    tau, seg_ph = sol.arrays["tau"], sol.arrays["seg_phase"]
    out = []
    for iph, phase in enumerate(phases):
        nodes = np.where(ph == iph)[0]
        segs = np.where(seg_ph == iph)[0]
        F = _integrator(model, tuple(phase.contacts), samples, rtol, atol)
        for j, k in enumerate(segs):
            a, b = nodes[j], nodes[j + 1]
            x0 = np.concatenate([q[a], qd[a]])
            try:
                ys = F(x0=x0, u=tau[k], p=np.concatenate([model._p, [t[b] - t[a]]]))["xf"]
                ys = np.hstack([x0[:, None], ys.full()])
            except RuntimeError:  # the integrator gave up
                ys = np.full((2 * n, samples), np.nan)
            end = ys[:, -1]
            ok = bool(np.all(np.isfinite(ys)))
            body = float(np.hypot(*(end[:2] - q[b][:2]))) if ok else float("inf")
            rate = (float(np.abs(end[n:][ang] - qd[b][ang]).max()) if ang else 0.0) if ok \
                else float("inf")
            good = ys if ok else np.repeat(x0[:, None], samples, axis=1)
            out.append({"phase": iph, "seg": j, "q": good[:n].T, "qd": good[n:].T, "tau": tau[k],
                        "body": body, "joint_rate": rate})
    return out


def penetration(model: Model, q: np.ndarray) -> dict:
    """The deepest any declared shape (every linked point, every drawn ellipse; the
    morphology's ``clearance``) goes into the wall (m, >= 0) along the motion ``q`` (rows), and
    which shape: whatever ``limits.wall`` kept out of it in the NLP."""
    shapes = model.sym.shapes
    if not shapes or q.size == 0:
        return {"penetration_m": 0.0, "penetration_shape": ""}
    fn = model.sym.clearance(shapes)
    x = np.asarray(fn.map(q.shape[0])(q.T, model._p)).reshape(len(shapes), -1)
    i, j = np.unravel_index(np.argmin(x), x.shape)
    return {"penetration_m": max(0.0, -float(x[i, j])),
            "penetration_shape": shapes[i] if x[i, j] < 0 else ""}


def _integrator(model: Model, cons: tuple[str, ...], samples: int, rtol: float,
                atol: float):
    """CVODES over one segment of duration T: dx/ds = T xdot(x, tau, p), s in [0, 1], output at
    ``samples - 1`` equally spaced s after 0. xdot is the symbolic model's explicit dynamics
    (eq. 10, eq. 7 in flight: the KKT system solved symbolically). Inputs x0, u (tau) and p (the
    parameter vector with T appended)."""
    import casadi as ca

    sym, n = model.sym, model.n
    key = ("resim", cons, samples, rtol, atol)
    if key not in sym._fn:
        x, u = ca.SX.sym("x", 2 * n), ca.SX.sym("tau", len(model.actuated))
        p, T = ca.SX.sym("p", sym.p.numel()), ca.SX.sym("T")
        xdot, _ = sym.explicit_dynamics(cons)(x[:n], x[n:], u, p)
        dae = {"x": x, "u": u, "p": ca.vertcat(p, T), "ode": T * xdot}
        grid = np.linspace(0.0, 1.0, samples)[1:].tolist()
        sym._fn[key] = ca.integrator("resim", "cvodes", dae, 0.0, grid,
                                     {"reltol": rtol, "abstol": atol, "max_num_steps": 100000})
    return sym._fn[key]


def impact_error(model: Model, sol: Solution, phases) -> float:
    """max |impact(q, qd-) - qd+| (SI, mixed m/s and rad/s) over the impacts of the stride."""
    ph, qd, q = sol.arrays["phase"], sol.arrays["qd"], sol.arrays["q"]
    worst = 0.0
    for iph in range(1, len(phases)):
        added = [c for c in phases[iph].contacts if c not in phases[iph - 1].contacts]
        if not added:
            continue
        pre = np.where(ph == iph - 1)[0][-1]
        post = np.where(ph == iph)[0][0]
        qd_plus = model.impact(q[pre], qd[pre], tuple(phases[iph].contacts))
        worst = max(worst, float(np.abs(qd_plus - qd[post]).max()))
    return worst
