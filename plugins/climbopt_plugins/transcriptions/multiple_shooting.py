"""Transcription ``multiple_shooting``: each segment integrated by a fixed-step scheme fit for
the stiff damped joints (docs/paper.md: joint time constants 0.1-0.4 ms; explicit RK4 with 1.7 ms
substeps gave NaN, it is stable here only below about 0.2 ms).

Same phases, objective and limits as ``collocation`` (climbopt.nlp.assembly does the assembly);
this module only says how a segment's end state follows from its start node under its constant
torque. Options:

- ``integrator = "irk"`` (default): an implicit Runge-Kutta scheme written once against the
  backend verbs (climbopt_plugins.transcriptions.rk), so it serves every backend. ``order``
  chooses it: odd orders are Radau IIA (L-stable; order 3 = 2 stages, the default), even orders
  Gauss-Legendre; ``substeps`` fixed steps per segment, their stage states NLP variables.
- ``integrator = "erk"``: explicit Runge-Kutta of ``order`` 1-4 on the explicit dynamics
  (eq. 10); each substep's start state is lifted into the NLP. Needs substeps below ~0.2 ms.
- ``integrator = "casadi"`` (casadi backend only): CasADi's own ``casadi_plugin`` integrator
  (cvodes, idas, rk, collocation) over the segment, time-scaled to [0, 1], output on
  ``substeps`` equal sub-intervals; it is a black box to the NLP, not expressible through
  ``apply`` on other backends.

The work integral and the power, force and wall bounds are evaluated at the scheme's internal
nodes: the stage points of every substep with weights b_j / substeps (eq. 16-17 with the slacks
per actuator and point); for the casadi integrators, the output grid with trapezoid weights.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from climbopt import hookimpl
from climbopt.nlp.assembly import (
    InteriorPoint,
    SegmentContext,
    SegmentOut,
    SegmentTranscription,
)
from climbopt.options import num
from climbopt_plugins.transcriptions.rk import (
    explicit_step,
    explicit_tableau,
    implicit_step,
    implicit_tableau,
)

ALL_BACKENDS = None


@dataclass(frozen=True)
class MultipleShootingOptions:
    integrator: Literal["irk", "erk", "casadi"] = "irk"
    order: int = num(3, "1", "Runge-Kutta order (irk: odd Radau IIA, even Gauss; erk: 1-4)",
                     min=1, max=9)
    substeps: int = num(2, "1", "fixed integration steps per segment", min=1, max=400)
    casadi_plugin: Literal["cvodes", "idas", "rk", "collocation"] = "cvodes"

    def __post_init__(self):
        if self.integrator == "erk" and self.order > 4:
            raise ValueError(f"transcription.order: explicit Runge-Kutta orders are 1-4; "
                             f"got {self.order}")


class MultipleShooting(SegmentTranscription):
    name = "multiple_shooting"
    Options = MultipleShootingOptions
    backends = None  # every backend for irk / erk; see supported_backends

    @classmethod
    def supported_backends(cls, options=None):
        if options is not None and getattr(options, "integrator", "irk") == "casadi":
            return ("casadi",)
        return None

    def __init__(self, options=None):
        super().__init__(options)
        o = self.options
        if o.integrator == "irk":
            self.tab = implicit_tableau(o.order)
        elif o.integrator == "erk":
            self.tab = explicit_tableau(o.order)
        else:
            self.tab = None

    def transcribe(self, ocp, bk, refine=None):
        allowed = self.supported_backends(self.options)
        if allowed is not None and bk.name not in allowed:
            raise ValueError(f"transcription 'multiple_shooting' with integrator "
                             f"{self.options.integrator!r} does not run on backend "
                             f"{bk.name!r}; supported pairs: "
                             + ", ".join(f"multiple_shooting x {b}" for b in allowed))
        return super().transcribe(ocp, bk, refine)

    def resolution(self):
        o = self.options
        return {"integrator": o.integrator, "order": o.order, "substeps": o.substeps}

    def refined(self, resolution):
        if self.options.integrator == "casadi":
            return None
        s = int(resolution.get("substeps", self.options.substeps))
        return {**resolution, "substeps": 2 * s} if 2 * s <= 400 else None

    def segment(self, ctx: SegmentContext) -> SegmentOut:
        o = self.options
        S = int(ctx.resolution.get("substeps", o.substeps))
        if o.integrator == "casadi":
            return self._casadi_segment(ctx)
        h_sub = ctx.h * (1.0 / S)
        y = (ctx.q0, ctx.qd0)
        points = []
        for sub in range(S):
            label = f"sub{sub}"
            if o.integrator == "irk":
                y, stages = implicit_step(ctx, self.tab, y, h_sub, label, sub / S, 1.0 / S)
            else:
                if sub > 0:  # lift the substep's start state into the NLP
                    q = ctx.var(f"{label}/q", ctx.n, ("q", sub / S))
                    qd = ctx.var(f"{label}/qd", ctx.n, ("qd", sub / S))
                    ctx.impose(q - y[0], ctx.n, "continuity", ctx.ocp.coord_units,
                               sub=f"/{label}/q")
                    ctx.impose(qd - y[1], ctx.n, "continuity", ctx.ocp.rate_units,
                               sub=f"/{label}/qd")
                    y = (q, qd)
                y, stages = explicit_step(ctx, self.tab, y, h_sub, label, sub / S, 1.0 / S)
            for Q, QD, lam, b, c in stages:
                frac = (sub + c) / S
                # force bounds at interior points only (docs/paper.md): a stage on the segment's
                # end (Radau, RK4) is the next node, where lift-off may set the forces to zero
                points.append(InteriorPoint(Q, QD, lam if frac < 1.0 - 1e-12 else None, b / S,
                                            frac))
        return SegmentOut(y[0], y[1], points)

    # -- CasADi's own integrators (casadi backend only) -----------------------------------------
    def _casadi_segment(self, ctx: SegmentContext) -> SegmentOut:
        o = self.options
        S, n = o.substeps, ctx.n
        F = _segment_integrator(ctx.ocp.model.sym, ctx.phase.contacts, o.casadi_plugin, S)
        xs = ctx.apply(F, ctx.q0, ctx.qd0, ctx.tau, ctx.h, ctx.p)
        f = ctx.ocp.model.sym.explicit_dynamics(ctx.phase.contacts)
        points = []
        w = np.full(S + 1, 1.0 / S)
        w[0] = w[-1] = 0.5 / S
        for j in range(S + 1):
            if j == 0:
                q, qd = ctx.q0, ctx.qd0
            else:
                q, qd = xs[(j - 1) * 2 * n:(j - 1) * 2 * n + n], \
                    xs[(j - 1) * 2 * n + n:j * 2 * n]
            lam = ctx.apply(f, q, qd, ctx.tau, ctx.p)[1] if ctx.nc else None
            points.append(InteriorPoint(q, qd, lam, float(w[j]), j / S))
        return SegmentOut(points[-1].q, points[-1].qd, points)


_INTEGRATORS: dict[tuple, ca.Function] = {}


def _segment_integrator(sym, contacts, plugin: str, S: int) -> ca.Function:
    """(q0, qd0, tau, h, p) -> the states at the end of each of S sub-intervals, stacked."""
    key = (id(sym), contacts, plugin, S)
    if key not in _INTEGRATORS:
        n = sym.n
        f = sym.explicit_dynamics(contacts)
        x = ca.SX.sym("x", 2 * n)
        tau = ca.SX.sym("tau", len(sym.actuated))
        h = ca.SX.sym("h")
        p = ca.SX.sym("p", sym.p.numel())
        xdot, _ = f(x[:n], x[n:], tau, p)
        dae = {"x": x, "p": ca.vertcat(tau, h, p), "ode": h * xdot}
        opts = {}
        if plugin in ("rk", "collocation"):
            opts["number_of_finite_elements"] = 4
        else:
            opts.update({"abstol": 1e-10, "reltol": 1e-10})
        grid = list(np.linspace(0.0, 1.0, S + 1)[1:])
        F = ca.integrator("segment", plugin, dae, 0.0, grid, opts)
        q0, qd0 = ca.SX.sym("q0", n), ca.SX.sym("qd0", n)
        xf = F(x0=ca.vertcat(q0, qd0), p=ca.vertcat(tau, h, p))["xf"]
        _INTEGRATORS[key] = ca.Function("segment_states", [q0, qd0, tau, h, p], [ca.vec(xf)])
    return _INTEGRATORS[key]


@hookimpl
def climbopt_transcriptions():
    return [MultipleShooting]
