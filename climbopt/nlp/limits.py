"""The rows of ``[limits]`` at one point of the NLP, written once for the multiphase assembly
(:mod:`climbopt.nlp.assembly`, a mixin of its ``Assembly``): the slacks of eq. 17, the power
bound as the spec measures it, the contact-force bounds and friction cones.

Everything is in the OCP's internal units; every row carries its SI unit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from climbopt.nlp.objective_context import vsum
from climbopt.nlp.stages import Stage
from climbopt.problem.ocp import OCP, PhaseOCP


class LimitRows:
    """Power and force rows; the assembly provides ``ocp``, ``backend``, ``p`` and the
    recording verbs ``variable``, ``impose`` and ``check``."""

    ocp: OCP
    backend: Any
    p: Any
    variable: Any
    impose: Any
    check: Any

    def slacks(self, stage: Stage, ph: PhaseOCP, tag: str, power, frac: float, ub_plus=np.inf,
               ub_minus=np.inf, roles=("s+", "s-")):
        """Slacks s+ - s- = P_i (s+, s- >= 0) on each actuator's ``power`` (eq. 17)."""
        m, s = self.ocp.model, stage.index
        nact = len(m.actuated)
        sp = self.variable(f"{tag}/{roles[0]}", nact, roles[0], stage.phase, frac, s, 0.0,
                           ub_plus)
        sm = self.variable(f"{tag}/{roles[1]}", nact, roles[1], stage.phase, frac, s, 0.0,
                           ub_minus)
        for i in range(nact):
            self.impose(sp[i] - sm[i] - power[i], 1, f"{tag}/slack/{m.actuated[i]}", "slack",
                        ph.name, ["W"], s)
        return sp, sm

    def power_bound(self, stage: Stage, ph: PhaseOCP, tag: str, qd, tau, frac: float,
                    slacks=None):
        """P_max on the power as ``[limits]`` measures it (``power_at``: tau_i qd_i at the
        motor, (tau_i - r_i qd_i) qd_i at the link) and bounds it (``power_bound``: |P_i|, or
        P_i only), per actuator or on the sum (``power_limit``). ``slacks``: eq. 17's slacks on
        this very power (at the motor), whose bounds already hold the per-actuator limit."""
        ocp = self.ocp
        m, lim, s = ocp.model, ocp.spec.limits, stage.index
        nact = len(m.actuated)
        pmax = lim.power_max / ocp.f("W")
        positive = lim.power_bound == "positive"
        shared = lim.power_limit == "shared"
        if slacks is None and shared:
            roles = ("s+", "s-") if lim.power_at == "motor" else ("p+", "p-")
            slacks = self.slacks(stage, ph, tag, self.measured_power(qd, tau), frac, roles=roles)
        if slacks is not None:
            load = slacks[0] if positive else slacks[0] + slacks[1]
            if shared:
                self.impose(vsum(load, nact), 1, f"{tag}/power", "power", ph.name, ["W"], s,
                            -np.inf, pmax)
            else:
                self.check(load, f"{tag}/power", "power", ph.name, ["W"] * nact, s, 0.0, pmax)
            return
        power = self.measured_power(qd, tau)
        for i in range(nact):
            self.impose(power[i], 1, f"{tag}/power/{m.actuated[i]}", "power", ph.name, ["W"], s,
                        -np.inf if positive else -pmax, pmax)

    def measured_power(self, qd, tau) -> list:
        """Each actuator's power where ``limits.power_at`` measures it (internal units)."""
        m = self.ocp.model
        act, nact = m.sym.act_index, len(m.actuated)
        if self.ocp.spec.limits.power_at == "motor":
            return [tau[i] * qd[act[i]] for i in range(nact)]
        pw = self.backend.apply(m.sym.link_power(), qd, tau, self.p)
        return [pw[i] for i in range(nact)]

    def force_rows(self, stage: Stage, ph: PhaseOCP, lam, tag: str, skip: tuple[str, ...] = ()):
        """The contact-force bounds (``limits.force_min``, ``force_max``) and friction cones
        (``limits.friction``: mu lam_n -+ lam_t >= 0) on one point's forces ``lam``, but none
        on the contacts in ``skip`` (nor a cone with one of them)."""
        ocp, s = self.ocp, stage.index
        cx = ocp.contact_units(ph.contacts, "force")
        for ic, c in enumerate(ph.contacts):
            if c in skip:
                continue
            lo, hi = ocp.force_min.get(c, -np.inf), ocp.force_max.get(c, np.inf)
            if np.isfinite(lo) or np.isfinite(hi):
                fu = ocp.f(cx[ic])
                self.impose(lam[ic], 1, f"{tag}/force/{c}", "force", ph.name, [cx[ic]], s,
                            lo / fu, hi / fu)
        for mu, i_n, i_t in ocp.cones(ph.contacts):
            if ph.contacts[i_n] in skip or ph.contacts[i_t] in skip:
                continue
            for side, sign in (("+", 1.0), ("-", -1.0)):
                self.impose(mu * lam[i_n] - sign * lam[i_t], 1,
                            f"{tag}/friction/{ph.contacts[i_n]}{side}", "force", ph.name, ["N"],
                            s, 0.0, np.inf)

    def bounds_forces(self, ph: PhaseOCP) -> bool:
        """Whether a phase's contact forces have any bound or cone."""
        ocp = self.ocp
        return bool(ocp.cones(ph.contacts)) or any(
            np.isfinite(ocp.force_min.get(c, -np.inf)) or np.isfinite(ocp.force_max.get(c, np.inf))
            for c in ph.contacts)

