"""The five plugin interfaces, one small abstract class each, in one place for plugin authors.

Every plugin class has a ``name`` (what specs and the registry call it) and an ``Options``
frozen dataclass: the keys its spec section accepts besides ``name`` (the core validates them).
``Morphology`` is defined with the mechanics that derive its equations
(:mod:`climbopt.mechanics.morphology`) and listed here; the other four are defined here.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from climbopt.mechanics.morphology import Morphology, NoOptions
from climbopt.nlp.objective_context import ObjectiveContext
from climbopt.nlp.result import BackendResult
from climbopt.nlp.stages import StageStructure
from climbopt.problem.ocp import OCP

__all__ = ["Backend", "Morphology", "NoOptions", "Objective", "PhaseDef", "PhaseSequence",
           "Transcription"]


@dataclass(frozen=True)
class PhaseDef:
    """One phase: its name, the contact groups held (``("all",)`` for every group) and how the
    contacts it releases at its end lift off: ``"zero"``, every contact force of the phase zero
    at its last node (from the end state and the last segment's torque, eq. 10), or ``"free"``,
    the forces there only within their bounds (``limits.force_min``, ``force_max``,
    ``friction``): the contact may break while loaded."""

    name: str
    contacts: tuple[str, ...]
    liftoff: Literal["zero", "free"] = "zero"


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
    """A cost written against the backend verbs, in SI, from an ObjectiveContext.

    ``separable`` says that the objective is a sum over the transcription's quadrature points
    (as CoT and eq. 19 are): evaluated on a context restricted to some stages it gives their
    share. Stage-wise solvers need that; an objective that is not (a ratio of integrals, say)
    sets it False and runs on the others.
    """

    name: ClassVar[str]
    Options: ClassVar[type] = NoOptions
    separable: ClassVar[bool] = True
    #: the objective is the CoT itself (its sensitivities are then the CoT's)
    is_cot: ClassVar[bool] = False

    def __init__(self, options: Any = None):
        self.options = options if options is not None else self.Options()

    @abstractmethod
    def expression(self, ctx: ObjectiveContext) -> Any:
        """Return the backend expression to minimise."""

    def work_counting(self) -> Literal["absolute", "positive"]:
        """How this objective counts the work of its cost of transport: ``"absolute"``
        (eq. 16, |tau_i qd_i|) or ``"positive"`` (positive work only). The summary's ``cot``,
        ``work`` and ``work_fraction`` count it the same way. Default: absolute."""
        return "absolute"


class Transcription(ABC):
    """Turns an OCP into an NLP through the backend verbs; returns its stage structure."""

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

    def refined(self, resolution: Mapping[str, Any]) -> dict[str, Any] | None:
        """The next finer state resolution after a segment's ``resolution`` (what
        certification refines a segment to), or None where it cannot be refined."""
        return None

    @abstractmethod
    def transcribe(self, ocp: OCP, backend: Backend,
                   refine: Mapping[tuple[int, int], Mapping[str, Any]] | None = None
                   ) -> StageStructure:
        """Declare the NLP's variables and constraints on ``backend`` through its verbs and
        return the record of what was declared (climbopt.nlp.stages). ``refine`` overrides the
        state resolution of single segments, keyed by (phase index, segment index)."""


#: the solve-options key of a progress callable: a backend whose ``reports_progress`` is true
#: calls ``options[ON_ITERATION](info)`` once per iteration with a dict of ``iteration``,
#: ``objective`` (NLP units), ``infeasibility`` (max constraint violation) and ``elapsed`` (s),
#: and never passes the key on to its solver
ON_ITERATION = "on_iteration"


class Backend(ABC):
    """The verbs every transcription and objective talks to a backend through (and nothing
    else, so that every transcription runs on every backend): ``parameter``, ``variable``,
    ``constraint``, ``minimize``, ``apply`` (a morphology's CasADi Function replayed on backend
    expressions), ``set_initial`` and ``solve``. Expressions are backend objects supporting
    + - * /, indexing ``v[i]`` and slicing of vectors. Tags name the phase, segment and kind of
    each block (e.g. ``flight/3/power``), for people reading logs; no consumer parses them."""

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

    @classmethod
    def check_transcription(cls, transcription: str, options: Any = None) -> None:
        """Raise a SpecError (naming the backend's own field) if this backend, with
        ``options``, cannot solve what ``transcription`` declares; spec validation calls it.
        Default: every transcription."""
        return None

    @classmethod
    def check_limits(cls, limits: Any, options: Any = None) -> None:
        """Raise a SpecError (naming the ``limits`` field) if this backend, with ``options``,
        cannot impose the spec's ``[limits]`` (a ``LimitsSpec``) as declared; spec validation
        calls it. Default: every limit."""
        return None

    def nearby_start(self) -> dict[str, Any]:
        """Solver options for a solve that starts from a primal point of a nearby problem (the
        same problem at another resolution: ``warm_start = {"x": ...}`` without multipliers);
        merged under the caller's options. Default: none."""
        return {}

    #: whether ``solve`` honours ``options[ON_ITERATION]`` (a progress callable); the core
    #: passes that key only to backends that say so
    reports_progress: ClassVar[bool] = False

    @classmethod
    def unavailable(cls, options: Any = None) -> str | None:
        """Why this backend cannot solve on this machine (what is missing and the command that
        installs it), or None when it can. ``compare`` skips such a backend; default: None."""
        return None

    def bind_structure(self, structure: StageStructure) -> None:
        """Receive the stage structure of the NLP just declared (called once, after the
        objective). A backend that exploits structure (block derivatives, a stage-wise solver)
        keeps it; the default ignores it."""
        return None

    @abstractmethod
    def solve(self, options: Mapping[str, Any], warm_start: Mapping[str, Any] | None = None
              ) -> BackendResult:
        """Solve; ``warm_start`` may hold ``x``, ``lam_x``, ``lam_g`` in declaration order."""

    def lagrangian(self, x: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray) -> float:
        """f(x) + lam_g^T (g(x) - b_g) + lam_x^T (x - b_x) of the NLP as declared, at a point
        in declaration order (x, lam_x, lam_g as ``solve`` returns them, lam > 0 on an upper
        bound); b is the bound each multiplier's sign makes active (ignored where it is
        infinite). The envelope function of :mod:`climbopt.runs.sensitivity`: its derivative in
        a parameter, at a fixed optimum, is the optimum's. Raise ValueError for vectors of
        another size; the default raises NotImplementedError (no sensitivities)."""
        raise NotImplementedError(f"backend {self.name!r} does not evaluate its Lagrangian")

    def kkt_parts(self, x: np.ndarray, lam_g: np.ndarray, expr: Any = None,
                  second: bool = True) -> dict[str, Any]:
        """The NLP's KKT parts at a point, for the solution's parametric sensitivity dx*/dp
        (:mod:`climbopt.runs.kkt`): ``grad_lag`` (the gradient in x of f + lam_g^T g),
        ``g``, the bounds ``lbx``, ``ubx``, ``lbg``, ``ubg`` (numpy, declaration order);
        with ``second`` the Lagrangian's Hessian ``H`` and g's Jacobian ``J`` (scipy
        sparse); with ``expr`` (an expression of this backend's NLP) its value ``expr`` and
        gradient ``grad_expr``. The default raises NotImplementedError."""
        raise NotImplementedError(f"backend {self.name!r} does not give its KKT parts")

    @abstractmethod
    def set_initial(self, var: Any, value: Any) -> None:
        """Set the initial value of a variable (used by initial-guess strategies)."""
