"""Scaling the climber across body sizes: a scaling law applied to a spec, and the study that
solves the scaled climbers of the paper's Table I species for their optimal velocity and CoT.

A size is a factor s on length, ``s = (m / m_ref)^(1/3)`` for a climber of total mass m against
the spec's own total mass m_ref. A law gives the exponent of s for length L, mass M and time T;
every quantity then scales by the exponent of its unit, ``L^a M^b T^c -> s^(a l + b m + c t)``:
every morphology parameter (masses, lengths, inertias, damping, by the unit its morphology
declares), the start pose's lengths, the jump height, the stride time and its bounds, the
contact-force bounds. Gravity does not scale. A law may fix the exponents of the torque and
power limits apart from their units' (a muscle law). docs/design.md, "Scaling".
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from climbopt.errors import SpecError

#: dimensions (L, M, T) of the units morphologies and specs use
DIMENSIONS: dict[str, tuple[float, float, float]] = {
    "m": (1, 0, 0), "kg": (0, 1, 0), "s": (0, 0, 1), "kg m^2": (2, 1, 0),
    "N m s/rad": (2, 1, -1), "N m": (2, 1, -2), "W": (2, 1, -3), "N": (1, 1, -2),
    "m/s": (1, 0, -1), "rad": (0, 0, 0), "1": (0, 0, 0),
}


@dataclass(frozen=True)
class ScalingLaw:
    """Exponents of the length factor s for L, M and T; ``torque`` and ``power``: the
    exponents of the actuator limits where a muscle law sets them (None: by their units)."""

    name: str
    doc: str
    length: float = 1.0
    mass: float = 3.0
    time: float = 0.5
    torque: float | None = None
    power: float | None = None

    def exponent(self, unit: str, what: str = "") -> float:
        if unit not in DIMENSIONS:
            raise SpecError(what or "unit", f"unit {unit!r} has no dimensions to scale by; "
                            f"known: {', '.join(DIMENSIONS)}")
        a, b, c = DIMENSIONS[unit]
        return a * self.length + b * self.mass + c * self.time


LAWS: dict[str, ScalingLaw] = {law.name: law for law in (
    ScalingLaw("dynamic", "geometric and dynamic (Froude) similarity: L ~ s, M ~ s^3, "
               "T ~ s^0.5, every force and torque by its units (torque ~ s^4, power ~ s^3.5); "
               "the scaled problem is the same problem in other units, so the CoT is "
               "invariant"),
    ScalingLaw("muscle_stress", "geometric similarity with Hill's (1950) muscle: force ~ "
               "cross-section s^2 at a constant stress, torque ~ s^3, and a constant absolute "
               "shortening speed, power ~ s^2", torque=3.0, power=2.0),
    ScalingLaw("muscle_mass", "geometric similarity with a constant power per muscle mass "
               "(Weis-Fogh and Alexander 1977): torque ~ s^3 (constant stress), power ~ s^3",
               torque=3.0, power=3.0),
)}


def law(name: str, field: str = "law") -> ScalingLaw:
    if name not in LAWS:
        raise SpecError(field, f"unknown scaling law {name!r}; known: {', '.join(LAWS)}")
    return LAWS[name]


def factor(mass: float, m_ref: float) -> float:
    """The length factor of a climber of total mass ``mass`` (kg) against ``m_ref``."""
    return (mass / m_ref) ** (1.0 / 3.0)


def _num(v: float) -> str:
    return repr(float(v))


def overrides(spec, model, sl: ScalingLaw, s: float) -> list[str]:
    """The ``--set`` items that scale ``spec`` (its resolved ``model``) by length factor ``s``
    under law ``sl``: every morphology parameter but gravity, the start pose's lengths, the
    jump height, the stride time (and its bounds), the limits and the contact-force bounds."""
    if not (math.isfinite(s) and s > 0):
        raise SpecError("scale", f"must be a finite number > 0, got {s!r}")
    morph, items = model.morph, []
    for k, par in morph.params.items():
        if par.unit == "m/s^2":  # gravity
            continue
        e = sl.exponent(par.unit, f"morphology.params.{k}")
        items.append(f"morphology.params.{k}={_num(model.params[k] * s ** e)}")
    if isinstance(spec.morphology.pose, tuple):
        raise SpecError("morphology.pose", "a start pose given as q cannot be scaled; give "
                        "the morphology's pose parameters instead")
    for k, par in (getattr(morph, "pose_params", None) or {}).items():
        v = float((spec.morphology.pose or {}).get(k, par.value))
        e = sl.exponent(par.unit, f"morphology.pose.{k}")
        items.append(f"morphology.pose.{k}={_num(v * s ** e)}")
    task, lim = spec.task, spec.limits
    items.append(f"task.jump_height={_num(task.jump_height * s ** sl.length)}")
    for k in ("stride_time", "stride_time_min", "stride_time_max"):
        if getattr(task, k) is not None:
            items.append(f"task.{k}={_num(getattr(task, k) * s ** sl.time)}")
    e_tau = sl.exponent("N m") if sl.torque is None else sl.torque
    e_pow = sl.exponent("W") if sl.power is None else sl.power
    items += [f"limits.torque_max={_num(lim.torque_max * s ** e_tau)}",
              f"limits.power_max={_num(lim.power_max * s ** e_pow)}"]
    for side in ("force_min", "force_max"):
        bounds = getattr(lim, side)
        bounds = dict(getattr(morph, side) if bounds is None else bounds)
        for c, v in bounds.items():
            unit = model.lam_unit(c)
            if math.isfinite(v) and v != 0:
                items.append(f"limits.{side}.{c}={_num(v * s ** sl.exponent(unit))}")
    return items


def ballistic_velocity(jump_height: float, g: float = 9.81) -> float:
    """The fastest mean velocity dy / dt of a stride from rest that rises ``jump_height``:
    a stride of time dt rises at most g dt^2 / 2 (the ballistic limit), so
    dt >= sqrt(2 dy / g) and dy / dt <= sqrt(g dy / 2) (m/s)."""
    return math.sqrt(g * jump_height / 2.0)


def at_bound(summary: Mapping[str, Any]) -> str:
    """``"min"`` / ``"max"`` where a free stride time ended on its bound (to 1e-6), else ``""``."""
    task = (summary.get("spec") or {}).get("task") or {}
    dt, lo, hi = summary.get("stride_time"), task.get("stride_time_min"), task.get(
        "stride_time_max")
    if dt is None or lo is None or hi is None:
        return ""
    if abs(dt - lo) <= 1e-6 * lo:
        return "min"
    return "max" if abs(dt - hi) <= 1e-6 * hi else ""
