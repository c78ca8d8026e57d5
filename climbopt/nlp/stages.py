"""The stage structure: the typed record of the NLP that the multiphase assembly declares.

The assembly (:mod:`climbopt.nlp.assembly`) declares the NLP through the backend verbs and
records, as it goes, what every variable block and constraint block *is*. Every consumer reads
this record instead of tag strings or a backend's private state: the result extraction, the
initial guesses and warm starts, the active-constraint report, a backend's block derivatives and
a stage-wise solver's lowering.

Vocabulary:

- A **node** is a segment boundary (q, qd). Every phase lists its own first and last node, so
  the impact instant appears twice (pre-impact, post-impact).
- A **stage** is the piece of NLP between two consecutive nodes: a ``segment`` (one constant
  torque tau over one step h of a phase, with the transcription's interior variables) or an
  ``impact`` (the plastic impact between two phases, eq. 12-14, zero duration).
- A segment's end node follows from its start node either **explicitly** (continuity rows
  ``x_end - F(x_start, ...) = 0`` in flight) or through a **projection** (stance: the end node is
  held on the contact manifold by a residual that also involves the end node itself).
- **Boundary conditions** (the stride time, the final pose at rest) and **transitions** (lift-off
  at a phase's end, the impact and touchdown at a phase's start) are constraints of their own
  kinds; the start pose at rest is the first node's variable bounds.

Everything is in the OCP's internal units; every constraint carries its rows' SI units.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from climbopt.problem.ocp import OCP


def bound_rows(v, n: int) -> np.ndarray:
    """A bound (a scalar, or one value per row) as a fresh float vector of ``n`` values; for
    the assembly, the stage records and the backends. A scalar goes through np.full, not
    np.broadcast_to: that took 7 % of the main job's run (6 s of 81 s profiled, 286 000
    calls, most of them in the sensitivities' rebuilds)."""
    if not np.ndim(v):
        return np.full(n, float(v))
    a = np.array(v, float).ravel()  # a copy
    return a if a.size == n else np.broadcast_to(a, (n,)).copy()

#: Constraint kinds. ``torque`` and per-actuator ``power`` are variable bounds, recorded so that
#: they are checked and reported like the imposed rows (``rows`` is None for them).
KINDS = ("dynamics", "continuity", "slack", "power", "torque", "force", "wall", "liftoff",
         "impact", "touchdown", "stride_time", "final_pose", "final_rest", "start_pose",
         "design")
#: Kinds that belong to a phase change or to the whole stride rather than to one segment.
TRANSITION_KINDS = ("liftoff", "impact", "touchdown")
BOUNDARY_KINDS = ("stride_time", "final_pose", "final_rest")
#: Kinds only a design question adds (climbopt.nlp.design): the start pose's residual rows at
#: the first node and the fixed total mass; like the boundary kinds, of the whole stride.
DESIGN_KINDS = ("start_pose", "design")


@dataclass(frozen=True)
class Var:
    """One variable block declared on the backend.

    ``role`` says what it holds: ``q``, ``qd`` (nodes and interior states), ``h`` (a phase's
    step), ``tau``, ``lam`` (contact forces), ``s+``/``s-`` (the power slacks of eq. 17),
    ``mu``/``nu`` (projection multipliers), ``impulse``, ``qdd``/``liftoff_lam`` (the lift-off's
    accelerations and forces) or another word a transcription chooses. ``phase``
    and ``frac`` (0..1 within the phase) place it in time; ``stage`` is the stage that owns it
    (None for a phase's step h, which every segment of the phase shares).
    """

    name: str
    handle: Any
    size: int
    offset: int
    role: str
    phase: int
    frac: float
    stage: int | None

    @property
    def index(self) -> range:
        """Its entries in the NLP's x (declaration order)."""
        return range(self.offset, self.offset + self.size)


@dataclass(frozen=True)
class Constraint:
    """One constraint block: expression rows with bounds and the SI unit of each row.

    ``rows`` is its range in the NLP's g (declaration order), or None for a bound on variables
    that is only checked. ``stage`` is the stage that owns it, None for boundary conditions.
    """

    tag: str
    kind: str
    phase: str
    expr: Any
    lb: np.ndarray
    ub: np.ndarray
    units: tuple[str, ...]
    rows: range | None
    stage: int | None

    @property
    def size(self) -> int:
        return int(self.lb.size)


@dataclass(frozen=True)
class Node:
    """A segment boundary: phase index, segment index k (0..M) and the backend's q, qd."""

    phase: int
    seg: int
    q: Any
    qd: Any


@dataclass(frozen=True)
class QuadPoint:
    """A quadrature point of the work integral (eq. 16): internal time weight ``w`` = h B_j,
    the state, the segment's torque and the slacks of eq. 17."""

    stage: int
    phase: int
    seg: int
    w: Any
    q: Any
    qd: Any
    tau: Any
    s_plus: Any
    s_minus: Any


@dataclass
class Stage:
    """One stage. For a segment: its torque, step h (the phase's), start and end node, how the
    end follows (``continuity``), its resolution (what the transcription puts inside one
    constant-torque piece) and its interior quadrature points. For an impact: the pre-impact
    node as ``start``, the post-impact node as ``end``."""

    index: int
    kind: Literal["segment", "impact"]
    phase: int
    seg: int | None
    start: Node
    end: Node | None = None
    h: Any = None
    tau: Any = None
    continuity: Literal["explicit", "projected", "impact"] = "explicit"
    resolution: dict[str, Any] = field(default_factory=dict)
    #: the rows that tie the end node to the stage: explicit continuity (``end - F = 0``), the
    #: projection residual, or nothing for an impact (its end node is qd+ at the same q)
    closing: list[Constraint] = field(default_factory=list)
    variables: list[Var] = field(default_factory=list)
    constraints: list[Constraint] = field(default_factory=list)
    quad: list[QuadPoint] = field(default_factory=list)


@dataclass
class PhaseBlock:
    """A phase of the NLP: its OCP phase, step variable h, nodes, torques and stage indices."""

    index: int
    ocp: Any  # climbopt.problem.ocp.PhaseOCP
    h: Var
    nodes: list[Node] = field(default_factory=list)
    tau: list[Any] = field(default_factory=list)
    stages: list[int] = field(default_factory=list)


@dataclass
class StageStructure:
    """The NLP as the assembly declared it, typed.

    ``variables`` and ``constraints`` list every block in declaration order, so that
    ``Var.offset`` and ``Constraint.rows`` index the NLP's x and g as every backend holds them.
    ``objective_of(stages)``, set by the run once the objective is known, returns the
    objective's share over the given stages (the objective evaluated on the quadrature points of
    those stages only), or is None when the objective is not a sum over stages.
    """

    ocp: OCP
    phases: list[PhaseBlock] = field(default_factory=list)
    stages: list[Stage] = field(default_factory=list)
    variables: list[Var] = field(default_factory=list)
    constraints: list[Constraint] = field(default_factory=list)
    n_variables: int = 0
    n_constraints: int = 0
    objective_of: Callable[[Sequence[int]], Any] | None = None
    #: the NLP's parameter vector p (backend expression) and its design variables
    #: (climbopt.nlp.design.DesignVars; None without a [design] question)
    p: Any = None
    design: Any = None

    # -- recording (the assembly) ---------------------------------------------------------------
    def add_variable(self, name: str, handle: Any, size: int, role: str, phase: int,
                     frac: float, stage: int | None) -> Var:
        v = Var(name, handle, int(size), self.n_variables, role, phase, float(frac), stage)
        self.variables.append(v)
        self.n_variables += v.size
        if stage is not None:
            self.stages[stage].variables.append(v)
        return v

    def add_constraint(self, tag: str, kind: str, phase: str, expr: Any, lb, ub,
                       units: Sequence[str], imposed: bool, stage: int | None) -> Constraint:
        if kind not in KINDS:
            raise ValueError(f"unknown constraint kind {kind!r}; kinds: {', '.join(KINDS)}")
        n = len(units)
        lb, ub = bound_rows(lb, n), bound_rows(ub, n)
        rows = range(self.n_constraints, self.n_constraints + n) if imposed else None
        c = Constraint(tag, kind, phase, expr, lb, ub, tuple(units), rows, stage)
        self.constraints.append(c)
        if imposed:
            self.n_constraints += n
        if stage is not None:
            self.stages[stage].constraints.append(c)
        return c

    # -- reading ------------------------------------------------------------------------------
    @property
    def quad(self) -> list[QuadPoint]:
        """Every quadrature point, stage by stage."""
        return [qp for st in self.stages for qp in st.quad]

    def segments(self) -> Iterator[Stage]:
        return (st for st in self.stages if st.kind == "segment")

    def of_kind(self, *kinds: str) -> list[Constraint]:
        return [c for c in self.constraints if c.kind in kinds]

    def imposed(self) -> list[Constraint]:
        """The constraint blocks that are rows of g, in row order."""
        return [c for c in self.constraints if c.rows is not None]

    def total_segments(self) -> int:
        return sum(len(ph.tau) for ph in self.phases)
