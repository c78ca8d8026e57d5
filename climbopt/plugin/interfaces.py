"""The five plugin interfaces, one small abstract class each.

Every plugin class has a ``name`` (what specs and the registry call it) and an ``Options``
frozen dataclass: the keys its spec section accepts besides ``name`` (the core validates them).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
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
    #: Default contact-force bounds (N or N m) keyed by constraint name; the spec may override.
    force_min: ClassVar[dict[str, float]] = {}
    force_max: ClassVar[dict[str, float]] = {}

    def __init__(self, options: Any = None):
        self.options = options if options is not None else self.Options()

    @abstractmethod
    def declare(self, p: Mapping[str, Any]) -> Declaration:
        """Return the declaration, with parameters ``p`` (name -> CasADi SX symbol)."""

    def default_pose(self, params: Mapping[str, float]) -> np.ndarray:
        """q of the documented start pose (SI, contacts on the wall) for numeric ``params``.

        By default the core solves the declaration's ``pose`` targets
        (climbopt.mechanics.pose.solve_pose); override it for an analytic pose.
        """
        from climbopt.mechanics.pose import solve_pose

        return solve_pose(self, params)


@dataclass(frozen=True)
class PhaseDef:
    """One phase: its name and the contact groups held (``("all",)`` for every group)."""

    name: str
    contacts: tuple[str, ...]


class PhaseSequence(ABC):
    """An ordered sequence of phases; transitions follow from the change of contacts.

    Contacts released between two phases lift off (their forces vanish at the end of the first);
    contacts added land with a plastic impact (eq. 14) where the final pose has them.
    """

    name: ClassVar[str]
    Options: ClassVar[type] = NoOptions

    def __init__(self, options: Any = None):
        self.options = options if options is not None else self.Options()

    @abstractmethod
    def phases(self) -> Sequence[PhaseDef]:
        """The phases, in order."""


class Objective(ABC):
    """A cost written against the backend verbs, in SI, from an ObjectiveContext."""

    name: ClassVar[str]
    Options: ClassVar[type] = NoOptions

    def __init__(self, options: Any = None):
        self.options = options if options is not None else self.Options()

    @abstractmethod
    def expression(self, ctx: Any) -> Any:
        """Return the backend expression to minimise (climbopt.nlp.objective_context)."""


class Transcription(ABC):
    """Turns an OCP into an NLP through the backend verbs; returns a Discretization."""

    name: ClassVar[str]
    Options: ClassVar[type] = NoOptions
    #: Backends this transcription runs on; ``None`` means every backend.
    backends: ClassVar[tuple[str, ...] | None] = None

    def __init__(self, options: Any = None):
        self.options = options if options is not None else self.Options()

    @classmethod
    def supported_backends(cls, options: Any = None) -> tuple[str, ...] | None:
        """Backends this transcription runs on with ``options`` (``None``: every backend);
        spec validation checks the pair with it. Default: the class attribute ``backends``."""
        return cls.backends

    @abstractmethod
    def transcribe(self, ocp: Any, bk: Backend) -> Any:
        """Declare variables and constraints on ``bk``; return the Discretization."""


class Backend(ABC):
    """The binding verbs of CONVENTIONS.md. Expressions are backend objects supporting + - * /,
    indexing ``v[i]`` and slicing of vectors."""

    name: ClassVar[str]
    Options: ClassVar[type] = NoOptions

    def __init__(self, options: Any = None):
        self.options = options if options is not None else self.Options()

    @abstractmethod
    def parameter(self, name: str, value: Any) -> Any: ...

    @abstractmethod
    def variable(self, name: str, shape: int, lb: Any = -np.inf, ub: Any = np.inf,
                 init: Any = 0.0, tag: str = "") -> Any: ...

    @abstractmethod
    def constraint(self, expr: Any, lb: Any = 0.0, ub: Any = 0.0, tag: str = "") -> None: ...

    @abstractmethod
    def minimize(self, expr: Any) -> None: ...

    @abstractmethod
    def apply(self, fn: Any, *args: Any) -> Any:
        """Evaluate a CasADi Function on backend expressions (one output: returned bare)."""

    @abstractmethod
    def solve(self, options: Mapping[str, Any], warm_start: Any = None) -> Any:
        """Solve; return a climbopt.nlp.result.BackendResult."""

    @abstractmethod
    def set_initial(self, var: Any, value: Any) -> None:
        """Set the initial value of a variable (used by initial-guess strategies)."""
