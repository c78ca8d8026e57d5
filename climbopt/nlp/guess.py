"""Initial-guess strategies: named and deterministic (the climb has several local optima).

- ``default``: the body rises along a smooth step (3 s^2 - 2 s^3) from the start pose to the
  final pose over the whole stride, joints held; velocities consistent with that path; torques,
  slacks and contact forces zero; equal steps h in every phase.
- ``hold``: the push holds the start pose, the flight moves linearly to the final pose, the
  landing holds it.
- ``linear``: the body moves along a straight line at constant speed from the start pose to the
  final pose over the whole stride, joints held (velocities constant; the rest as ``default``).
"""

from __future__ import annotations

import numpy as np

from climbopt.nlp.assembly import Discretization


def _frac(disc: Discretization, iph: int, frac: float) -> float:
    segs = [ph.segments for ph in disc.ocp.phases]
    return (sum(segs[:iph]) + frac * segs[iph]) / sum(segs)


def _smooth(disc, iph, frac):
    ocp = disc.ocp
    s = _frac(disc, iph, frac)
    q0, q1 = ocp.qi(ocp.q_start), ocp.qi(ocp.q_end)
    q = q0 + (q1 - q0) * (3 * s**2 - 2 * s**3)
    qd = (q1 - q0) * (6 * s - 6 * s**2) / ocp.dt
    return q, qd


def _hold(disc, iph, frac):
    ocp = disc.ocp
    q0, q1 = ocp.qi(ocp.q_start), ocp.qi(ocp.q_end)
    nph = len(ocp.phases)
    if not ocp.phases[iph].contacts:
        segs = [ph.segments for ph in ocp.phases]
        tf = ocp.dt * segs[iph] / sum(segs)
        return q0 + (q1 - q0) * frac, (q1 - q0) / tf
    if iph == nph - 1 or iph > 0 and any(not p.contacts for p in ocp.phases[:iph]):
        return q1, np.zeros_like(q1)
    return q0, np.zeros_like(q0)


def _linear(disc, iph, frac):
    ocp = disc.ocp
    s = _frac(disc, iph, frac)
    q0, q1 = ocp.qi(ocp.q_start), ocp.qi(ocp.q_end)
    return q0 + (q1 - q0) * s, (q1 - q0) / ocp.dt


STRATEGIES = {"default": _smooth, "hold": _hold, "linear": _linear}


def apply_guess(strategy: str, disc: Discretization, bk) -> None:
    path = STRATEGIES[strategy]
    ocp = disc.ocp
    total = sum(ph.segments for ph in ocp.phases)
    for var, (kind, iph, frac) in disc.roles:
        if kind in ("q", "qd"):
            q, qd = path(disc, iph, frac)
            bk.set_initial(var, q if kind == "q" else qd)
        elif kind == "h":
            bk.set_initial(var, ocp.dt / total)


def warm_start_from(sol, problem) -> dict | None:
    """A warm start from a saved solution: the NLP vectors, multipliers included, where the
    NLPs match in size; otherwise the saved nodes interpolated onto this mesh (per phase, by the
    fraction of the phase's duration) as the initial guess."""
    a = sol.arrays
    bk = problem.backend
    if "nlp_x" in a and a["nlp_x"].size == getattr(bk, "_nx", -1):
        return {"x": a["nlp_x"], "lam_x": a.get("nlp_lam_x"), "lam_g": a.get("nlp_lam_g")}
    disc, ocp = problem.disc, problem.ocp
    t, q, qd, ph = a["t"], a["q"], a["qd"], a["phase"]
    tau, seg_ph = a["tau"], a["seg_phase"]
    for var, (kind, iph, frac) in disc.roles:
        idx = np.where(ph == iph)[0]
        if idx.size == 0:
            continue
        tt = (t[idx] - t[idx[0]]) / max(t[idx[-1]] - t[idx[0]], 1e-300)
        if kind in ("q", "qd"):
            src = q if kind == "q" else qd
            val = np.array([np.interp(frac, tt, src[idx, i]) for i in range(src.shape[1])])
            bk.set_initial(var, ocp.qi(val) if kind == "q" else ocp.qdi(val))
        elif kind == "tau":
            segs = np.where(seg_ph == iph)[0]
            k = segs[min(int(frac * len(segs)), len(segs) - 1)]
            bk.set_initial(var, tau[k] / ocp.f("N m"))
        elif kind == "h":
            dur = t[idx[-1]] - t[idx[0]]
            bk.set_initial(var, dur / ocp.phases[iph].segments / ocp.f("s"))
    return None
