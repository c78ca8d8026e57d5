"""Units: SI at every interface, a scaled unit system inside the NLP.

In SI the climb's NLP stalls (docs/paper.md: 2000 iterations); in units of about 1 cm, 10 g and
10 ms it converges. Mechanics is unit-invariant, so the NLP is written in the scaled system by
converting every parameter by its dimension (g becomes 9.81 * T^2 / L, and so on). A quantity of
dimension M^a L^b T^c has SI value = scaled value * mass^a * length^b * time^c.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# (mass, length, time) exponents of the units used in declarations and specs.
DIMENSIONS: dict[str, tuple[int, int, int]] = {
    "1": (0, 0, 0),
    "rad": (0, 0, 0),
    "kg": (1, 0, 0),
    "m": (0, 1, 0),
    "s": (0, 0, 1),
    "kg m^2": (1, 2, 0),
    "N m s/rad": (1, 2, -1),
    "m/s^2": (0, 1, -2),
    "m/s": (0, 1, -1),
    "rad/s": (0, 0, -1),
    "N": (1, 1, -2),
    "N m": (1, 2, -2),
    "N s": (1, 1, -1),
    "N m s": (1, 2, -1),
    "J": (1, 2, -2),
    "W": (1, 2, -3),
}


@dataclass(frozen=True)
class UnitSystem:
    """The NLP's internal units (defaults: 1 cm, 10 g, 10 ms)."""

    mass: float = 1e-2
    length: float = 1e-2
    time: float = 1e-2

    @classmethod
    def for_mass(cls, total_mass: float) -> UnitSystem:
        """The default system (1 cm, 10 g, 10 ms, suited to a climber of about 10 g) scaled to
        a climber of ``total_mass`` (kg) as geometric and dynamic similarity would scale it:
        lengths by s, masses by s^3, times by s^0.5, with s = (total_mass / 10 g)^(1/3)
        rounded to a power of 2^(1/4). A 300 g woodpecker's NLP is then written in numbers
        of the same size as a 9 g treecreeper's (IPOPT is not scale-invariant), while every
        climber within about 0.77-1.30 times the 10 g keeps the defaults exactly."""
        if not (math.isfinite(total_mass) and total_mass > 0):
            return cls()
        d = cls()
        k = round(4 * math.log2(total_mass / d.mass) / 3)
        if k == 0:
            return d
        s = 2.0 ** (k / 4)
        return cls(mass=d.mass * s**3, length=d.length * s, time=d.time * s**0.5)

    def factor(self, unit: str) -> float:
        """SI value of one internal unit of ``unit``."""
        try:
            a, b, c = DIMENSIONS[unit]
        except KeyError:
            raise ValueError(f"unknown unit {unit!r}; known: {sorted(DIMENSIONS)}") from None
        return self.mass**a * self.length**b * self.time**c

    def to_internal(self, value: float, unit: str) -> float:
        return value / self.factor(unit)

    def to_si(self, value, unit: str):
        return value * self.factor(unit)


SI = UnitSystem(1.0, 1.0, 1.0)
