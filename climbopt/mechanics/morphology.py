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

    The coordinates q are derived from the declaration (``x, y, phi`` of the base, then one per
    joint in declaration order; ``climbopt.mechanics.derive``). ``coordinates`` may still be set
    as a class attribute: the core then checks it against the declaration. The plugin receives
    its validated ``Options`` (the ``[morphology]`` keys besides name, params and pose).
    """

    name: ClassVar[str]
    Options: ClassVar[type] = NoOptions
    #: Optional: q's names, checked against the declaration (None: derived).
    coordinates: ClassVar[tuple[str, ...] | None] = None
    params: ClassVar[dict[str, Param]]
    #: The start pose's physical parameters (name -> default, unit and admissible range
    #: ``lower``..``upper``): ``declare`` receives them as symbols beside ``params`` and may use
    #: them only in its ``Pose`` targets; the spec sets them (``[morphology] pose = {...}``) and
    #: the core solves q from the targets (climbopt.mechanics.pose).
    pose_params: ClassVar[dict[str, Param]] = {}
    #: Default contact-force bounds (N or N m) keyed by constraint name; the spec may override.
    force_min: ClassVar[dict[str, float]] = {}
    force_max: ClassVar[dict[str, float]] = {}
    #: Words for the joint coordinates (``{"alpha_A": "hip A"}``), for the console and the
    #: figures (:func:`climbopt.labels.joint_label`); a coordinate without one is named from
    #: its own name (``alpha_E`` -> ``joint E``).
    joint_labels: ClassVar[dict[str, str]] = {}

    def __init__(self, options: Any = None):
        self.options = options if options is not None else self.Options()

    @abstractmethod
    def declare(self, p: Mapping[str, Any]) -> Declaration:
        """Return the declaration, with parameters ``p`` (name -> CasADi SX symbol; the names
        of ``params`` and of ``pose_params``)."""

    def default_pose(self, params: Mapping[str, float]) -> np.ndarray | None:
        """q of the documented start pose (SI, contacts on the wall) for numeric ``params``, or
        None (the default): the core then solves the declaration's ``pose`` targets
        (:func:`climbopt.mechanics.pose.solve_pose`). Override it for an analytic pose."""
        return None
