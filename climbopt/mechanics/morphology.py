"""The Morphology interface: what a morphology plugin declares, from which the core derives its
equations (:mod:`climbopt.mechanics.derive`). Listed with the other plugin interfaces in
:mod:`climbopt.plugin.interfaces`."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from climbopt.mechanics.declare import Declaration, Param


@dataclass(frozen=True)
class NoOptions:
    """A plugin without options."""


class Morphology(ABC):
    """A planar climber: declares its bodies, joints, points and contacts (see declare.py).

    ``coordinates`` lists q: the base's ``x, y, phi`` first, then one name per joint in the order
    the declaration lists the joints.
    """

    name: ClassVar[str]
    Options: ClassVar[type] = NoOptions
    coordinates: ClassVar[tuple[str, ...]]
    params: ClassVar[dict[str, Param]]
    #: Default contact-force bounds (N or N m) keyed by constraint name; the spec may override.
    force_min: ClassVar[dict[str, float]] = {}
    force_max: ClassVar[dict[str, float]] = {}

    @abstractmethod
    def declare(self, p: Mapping[str, Any]) -> Declaration:
        """Return the declaration, with parameters ``p`` (name -> CasADi SX symbol)."""

    @abstractmethod
    def default_pose(self, params: Mapping[str, float]) -> np.ndarray:
        """q of the documented start pose (SI, contacts on the wall) for numeric ``params``."""
