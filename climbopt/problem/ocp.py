"""The optimal-control problem a spec describes, independent of transcription and backend.

Phases come from the phase sequence; transitions follow from the change of contacts:
constraints released at the end of a phase lift off (their forces vanish, computed from the end
state and the last segment's torque, docs/paper.md), constraints added at the start of a phase land
with a plastic impact (eq. 14) at their value in the final pose. Boundary: rest in the start pose;
rest in the start pose raised by the jump height.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from climbopt.mechanics.model import Model
from climbopt.problem.spec import Spec
from climbopt.units import UnitSystem


@dataclass(frozen=True)
class PhaseOCP:
    name: str
    contacts: tuple[str, ...]  # constraint names held during the phase
    groups: tuple[str, ...]
    segments: int
    added: tuple[str, ...]  # constraints that land (impact) at the phase's start
    released: tuple[str, ...]  # constraints that lift off at the phase's end
    free_wall_points: tuple[str, ...]  # wall points not in contact: x >= 0
    clearance: tuple[str, ...] = ()  # what the NLP keeps at x >= 0 (limits.wall)
    #: how the released contacts lift off at the phase's end (PhaseDef.liftoff): "zero", every
    #: contact force zero there; "free", the forces there only within their bounds
    liftoff: str = "zero"
    #: the phase's duration held fixed (s, ``phases.durations``); None: the optimiser's choice
    duration: float | None = None


@dataclass
class OCP:
    spec: Spec
    model: Model
    phases: list[PhaseOCP]
    units: UnitSystem = field(default_factory=UnitSystem)

    def __post_init__(self):
        m, u = self.model, self.units
        self.p = m.param_vector(u)
        self.coord_units = m.coordinate_units()
        self.rate_units = [f"{c}/s" for c in self.coord_units]
        self.momentum_units = ["N s" if c == "m" else "N m s" for c in self.coord_units]
        self.q_scale = np.array([u.factor(c) for c in self.coord_units])
        self.qd_scale = np.array([u.factor(c) for c in self.rate_units])
        self.q_start = start_pose(self.spec, m)
        self.q_end = self.q_start.copy()
        self.q_end[1] += self.spec.task.jump_height
        lim = self.spec.limits
        self.force_min = dict(m.morph.force_min) if lim.force_min is None else dict(lim.force_min)
        self.force_max = dict(m.morph.force_max) if lim.force_max is None else dict(lim.force_max)
        #: friction cones: (mu, normal contact, tangential contact) by contact point
        self.friction = {pt: (mu, *m.friction_contacts(pt))
                         for pt, mu in (lim.friction or {}).items()}

    def cones(self, contacts: tuple[str, ...]) -> list[tuple[float, int, int]]:
        """The friction cones a phase holding ``contacts`` imposes: (mu, index of the normal
        and of the tangential force in the phase's lam)."""
        return [(mu, contacts.index(nc), contacts.index(tc))
                for mu, nc, tc in self.friction.values() if nc in contacts and tc in contacts]

    # unit helpers ------------------------------------------------------------------------------
    def f(self, unit: str) -> float:
        return self.units.factor(unit)

    def qi(self, q_si) -> np.ndarray:
        return np.asarray(q_si, float) / self.q_scale

    def qdi(self, qd_si) -> np.ndarray:
        return np.asarray(qd_si, float) / self.qd_scale

    def contact_units(self, constraints, what: str) -> list[str]:
        """Units of a contact row: value ('m'/'rad'), rate, force ('N'/'N m') or impulse."""
        out = []
        for c in constraints:
            ang = self.model.sym.contact_kind[c] == "angle"
            out.append({"value": "rad" if ang else "m", "rate": "rad/s" if ang else "m/s",
                        "force": "N m" if ang else "N", "impulse": "N m s" if ang else "N s"}
                       [what])
        return out

    @property
    def dt(self) -> float:
        """Stride time, internal units."""
        return self.spec.task.stride_time / self.f("s")

    @property
    def dt_bounds(self) -> tuple[float, float]:
        """The stride time's bounds, internal units: (dt, dt) unless it is free."""
        t = self.spec.task
        if not t.free_time:
            return self.dt, self.dt
        return t.stride_time_min / self.f("s"), t.stride_time_max / self.f("s")

    def step_guess(self, ph: PhaseOCP) -> float:
        """A phase's step h, internal units, before any solve: its held duration over its
        segments, else the stride time the held phases leave shared equally over the
        others' segments (dt / all segments when none is held)."""
        if ph.duration is not None:
            return ph.duration / ph.segments / self.f("s")
        held = sum(p.duration for p in self.phases if p.duration is not None)
        free = sum(p.segments for p in self.phases if p.duration is None)
        return (self.dt - held / self.f("s")) / free

    @property
    def m0(self) -> float:
        return self.model.total_mass

    def rest_projector(self) -> np.ndarray:
        """Null-space basis N (n x n-k) of the last phase's J at the final pose, internal units.

        The end condition N^T (q - q_end) = 0, N^T qd = 0 completes the contact constraints
        that the landing already holds, without redundant equalities."""
        last = self.phases[-1]
        if not last.contacts:
            return np.eye(self.model.n)
        J = np.asarray(self.model.sym.functions["J"](self.qi(self.q_end), self.p))
        J = J[self.model.sym.rows(last.contacts), :]
        return scipy.linalg.null_space(J)


def resolve_contacts(model: Model, groups: tuple[str, ...]) -> tuple[tuple[str, ...], tuple]:
    names = tuple(model.contact_groups) if "all" in groups else tuple(groups)
    cons: list[str] = []
    for g in names:
        for c in model.contact_groups[g]:
            if c not in cons:
                cons.append(c)
    return tuple(cons), names


def start_pose(spec: Spec, model: Model) -> np.ndarray:
    """q at the start (SI): ``morphology.pose`` as coordinates, or the morphology's pose solved
    with its pose parameters."""
    pose = spec.morphology.pose
    return np.asarray(pose if isinstance(pose, tuple) else model.default_pose(pose), float)


def build_ocp(spec: Spec, model: Model, phase_defs) -> OCP:
    segs = spec.segments_per_phase(len(phase_defs))
    q0 = start_pose(spec, model)
    resolved = [resolve_contacts(model, tuple(pd.contacts)) for pd in phase_defs]
    phases = []
    for i, pd in enumerate(phase_defs):
        cons, groups = resolved[i]
        prev = resolved[i - 1][0] if i > 0 else cons
        nxt = resolved[i + 1][0] if i + 1 < len(resolved) else cons
        held_points = {model.sym.decl.contacts[model.contacts.index(c)].target
                       for c in cons if model.sym.contact_kind[c] == "x"}
        phases.append(PhaseOCP(
            name=pd.name, contacts=cons, groups=groups, segments=segs[i],
            added=tuple(c for c in cons if c not in prev),
            released=tuple(c for c in cons if c not in nxt),
            free_wall_points=tuple(w for w in model.wall_points if w not in held_points),
            clearance=clearance(spec, model, held_points, cons, q0),
            liftoff=getattr(pd, "liftoff", "zero"),
            duration=(spec.phases.durations or {}).get(pd.name)))
    return OCP(spec, model, phases, UnitSystem.for_mass(model.total_mass))


def clearance(spec: Spec, model: Model, held: set[str], contacts: tuple[str, ...] = (),
              q0: np.ndarray | None = None) -> tuple[str, ...]:
    """The shapes a phase keeps at x >= 0: the free contact points, and with
    ``limits.wall = "shapes"`` every declared shape not held on the wall and not fixed in x by
    the phase's ``contacts``. A shape on a held segment (the ankle model's toe, while the foot's
    angle is held) has x constant through the phase: its x >= 0 would be a row that depends
    linearly on the contact rows, always active, and IPOPT's multipliers run away on it (dual
    infeasibility 1e15-1e20). Fixed means: at the start pose ``q0``, d x / dq lies in the row
    space of the contacts' d c / dq."""
    free = [w for w in model.wall_points if w not in held]
    if spec.limits.wall == "shapes":
        extra = tuple(s for s in model.sym.shapes if s not in held and s not in free)
        free += [s for s in extra if not (contacts and q0 is not None)
                 or s not in fixed_shapes(model, contacts, extra, q0)]
    return tuple(free)


def fixed_shapes(model: Model, contacts: tuple[str, ...], shapes: tuple[str, ...],
                 q0: np.ndarray) -> set[str]:
    """The ``shapes`` whose x the ``contacts`` hold fixed (see :func:`clearance`)."""
    if not shapes:
        return set()
    Jc, Jx = (np.asarray(a) for a in
              model.sym.clearance_jacobians(tuple(contacts), tuple(shapes))(q0, model._p))
    P = np.linalg.pinv(Jc) @ Jc  # projector onto the row space of Jc
    fixed = set()
    for s, g in zip(shapes, Jx):
        if np.linalg.norm(g - g @ P) <= 1e-9 * max(np.linalg.norm(g), 1e-300):
            fixed.add(s)
    return fixed
