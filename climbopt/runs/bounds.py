"""The bounds of ``[limits]`` evaluated on numbers (SI), wherever a motion is checked: at the
NLP's own points (:mod:`climbopt.runs.extract`) and along a re-simulated motion
(:mod:`climbopt.runs.verify`, certification). The NLP imposes the same bounds symbolically
(:mod:`climbopt.nlp.limits`); these are their numeric twins, one definition each.

- :func:`actuator_power`: each actuator's power where ``limits.power_at`` measures it, tau_i qd_i
  at the motor or (tau_i - r_i qd_i) qd_i at the link (signed, W);
- :func:`power_load`: what P_max bounds at each sample: per actuator the largest |P_i| (or P_i
  with ``power_bound = "positive"``), or their sum with ``power_limit = "shared"``;
- :func:`force_excess`: how far contact forces go beyond ``force_min`` / ``force_max`` and the
  friction cones (N, >= 0); :func:`force_excess_samples` the same at each sample.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from climbopt.mechanics.model import Model


def actuator_power(model: Model, power_at: str, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """P (samples x actuators, W) of joint rates ``qd`` (samples x n) under torques ``tau``
    (samples x actuators, or one row for every sample)."""
    qd = np.atleast_2d(np.asarray(qd, float))
    tau = np.broadcast_to(np.asarray(tau, float), (qd.shape[0], len(model.actuated)))
    if power_at == "motor":
        return tau * qd[:, list(model.sym.act_index)]
    fn = model.sym.link_power().map(qd.shape[0])
    return np.asarray(fn(qd.T, tau.T, model._p)).T.reshape(qd.shape[0], -1)


def power_load(limits, power: np.ndarray) -> np.ndarray:
    """The value P_max bounds at each sample (row) of ``power`` (W)."""
    v = np.maximum(power, 0.0) if limits.power_bound == "positive" else np.abs(power)
    if v.size == 0:
        return np.zeros(v.shape[0])
    return v.sum(axis=1) if limits.power_limit == "shared" else v.max(axis=1)


def force_excess(ocp, contacts: Sequence[str], lam: np.ndarray) -> float:
    """The largest excess (N, >= 0) of the forces ``lam`` (samples x ``contacts``) beyond their
    bounds and friction cones (|lam_t| <= mu lam_n) in a phase holding ``contacts``."""
    e = force_excess_samples(ocp, contacts, lam)
    return float(e.max()) if e.size else 0.0


def force_excess_samples(ocp, contacts: Sequence[str], lam: np.ndarray) -> np.ndarray:
    """:func:`force_excess` at each sample (row) of ``lam`` (N, >= 0)."""
    lam = np.atleast_2d(np.asarray(lam, float))
    worst = np.zeros(lam.shape[0] if lam.size else 0)
    if lam.size == 0:
        return worst
    for ic, c in enumerate(contacts):
        lo, hi = ocp.force_min.get(c, -np.inf), ocp.force_max.get(c, np.inf)
        worst = np.maximum(worst, np.maximum(lo - lam[:, ic], lam[:, ic] - hi))
    for mu, i_n, i_t in ocp.cones(tuple(contacts)):
        worst = np.maximum(worst, np.abs(lam[:, i_t]) - mu * lam[:, i_n])
    return np.maximum(worst, 0.0)
