"""Derived dynamics: one symbolic source of truth per morphology.

From a declaration (climbopt.mechanics.declare) the core derives once, in CasADi SX, with the
physical parameters p as a symbolic input:

- the coordinates q: the base's ``x, y, phi``, then one per declared joint, in declaration order;
- kinetic and potential energy T(q, qd, p), V(q, p) (eq. A.1-A.2);
- the mass matrix M(q) = d^2 L / d qd^2 (eq. A.6);
- f_cg(q, qd) = dL/dq - d/dq (dL/dqd) qd (eq. A.7), so that M qdd = f_cg + u + J^T lam (eq. 6-7);
- u(qd, tau) = B tau - d qd (eq. 4-5);
- the contact constraint values c(q), Jacobian J = dc/dq (eq. 8) and Jdot qd (eq. 9).

The NLP building blocks built from these are in :mod:`climbopt.mechanics.residuals` (a mixin of
SymbolicModel); the disk cache of the derived expressions is :mod:`climbopt.mechanics.cache`.
``DERIVATIONS`` counts the derivations done in this process (disk-cache hits do not count).
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import casadi as ca

from climbopt.mechanics import cache
from climbopt.mechanics.morphology import Morphology
from climbopt.mechanics.residuals import Residuals

_CACHE: dict[tuple, SymbolicModel] = {}
DERIVATIONS = 0  # symbolic derivations done in this process (disk-cache hits do not count)
BASE_COORDINATES = ("x", "y", "phi")


def _rot(a):
    c, s = ca.cos(a), ca.sin(a)
    return c, s


def _apply_frame(origin, angle, local):
    c, s = _rot(angle)
    return (origin[0] + c * local[0] - s * local[1], origin[1] + s * local[0] + c * local[1])


def derive_coordinates(morph: Morphology, decl) -> tuple[str, ...]:
    """q of a declaration: ``x, y, phi``, then the joints' names in declaration order.

    A morphology's optional ``coordinates`` attribute must agree (a ValueError names the plugin).
    """
    names = [j.name for j in decl.joints]
    coords = BASE_COORDINATES + tuple(names)
    for nm in set(names):
        if names.count(nm) > 1 or nm in BASE_COORDINATES:
            raise ValueError(f"morphology {morph.name!r} ({type(morph).__module__}): joint name "
                             f"{nm!r} is used twice (the base coordinates are x, y, phi)")
    given = getattr(morph, "coordinates", None)
    if given is not None and tuple(given) != coords:
        raise ValueError(f"morphology {morph.name!r} ({type(morph).__module__}): its "
                         f"coordinates {tuple(given)} do not match the declaration, which derives "
                         f"{coords} (x, y, phi, then the joints in declaration order); drop the "
                         "attribute or fix the order")
    return coords


class SymbolicModel(Residuals):
    """The derived model of one morphology class (and options), independent of parameter
    values."""

    def __init__(self, morph: Morphology, damped: tuple[str, ...] | None = None):
        self.morph = morph
        self.name = morph.name
        self.param_names: tuple[str, ...] = tuple(morph.params)
        self.p = ca.SX.sym("p", len(self.param_names))
        pd = {n: self.p[i] for i, n in enumerate(self.param_names)}
        # the start pose's parameters: symbols of their own, used only by the pose targets
        self.pose_names: tuple[str, ...] = tuple(getattr(morph, "pose_params", {}) or {})
        clash = [n for n in self.pose_names if n in pd]
        if clash:
            raise ValueError(f"morphology {morph.name!r}: pose parameter {clash[0]!r} is also a "
                             "physical parameter; give them distinct names")
        self.pose_p = ca.SX.sym("pose", len(self.pose_names))
        pd.update({n: self.pose_p[i] for i, n in enumerate(self.pose_names)})
        decl = with_damping(morph, morph.declare(pd), damped)
        self.decl = decl
        self.damped = damped
        self.coordinates: tuple[str, ...] = derive_coordinates(morph, decl)
        n = self.n = len(self.coordinates)
        q = ca.SX.sym("q", n)
        qd = ca.SX.sym("qd", n)
        self.q, self.qd = q, qd
        # Frames: body name -> (origin, absolute angle)
        frames: dict[str, tuple[tuple[Any, Any], Any]] = {decl.base.name: ((q[0], q[1]), q[2])}
        self.bodies = [decl.base]
        for i, j in enumerate(decl.joints):
            if j.parent not in frames:
                raise ValueError(f"joint {j.name!r}: parent body {j.parent!r} is not declared "
                                 "before it")
            po, pa = frames[j.parent]
            frames[j.child.name] = (_apply_frame(po, pa, j.at), pa + q[3 + i])
            self.bodies.append(j.child)
        self.frames = frames
        self.declaration_key = cache.declaration_key(morph, self.coordinates, decl,
                                                     self.pose_names)
        derived = cache.load(self)
        self.from_disk_cache = derived is not None
        if derived is None:
            global DERIVATIONS
            DERIVATIONS += 1
            # Energies (eq. A.1-A.2); g is the parameter "g".
            g = pd["g"]
            T = 0
            V = 0
            mass = 0
            for b in self.bodies:
                o, a = frames[b.name]
                c = ca.vertcat(*_apply_frame(o, a, b.com))
                v = ca.jtimes(c, q, qd)
                w = ca.jtimes(a, q, qd)
                T += 0.5 * b.mass * ca.dot(v, v) + 0.5 * b.inertia * w**2
                V += b.mass * g * c[1]
                mass += b.mass
            self.T, self.V, self.total_mass = T, V, mass
            L = T - V
            dL_dqd = ca.gradient(L, qd)
            self.M = ca.jacobian(dL_dqd, qd)  # eq. A.6
            self.f_cg = ca.gradient(L, q) - ca.jacobian(dL_dqd, q) @ qd  # eq. A.7
        else:
            for k in ("T", "V", "total_mass", "M", "f_cg"):
                setattr(self, k, derived[k])
        # Actuation (eq. 4-5)
        self.actuated = tuple(j.name for j in decl.joints if j.actuated)
        self.act_index = tuple(self.coordinates.index(a) for a in self.actuated)
        tau = ca.SX.sym("tau", len(self.actuated))
        self.tau = tau
        B = ca.SX.zeros(n, len(self.actuated))
        for k, i in enumerate(self.act_index):
            B[i, k] = 1
        d = ca.SX.zeros(n)
        for i, j in enumerate(decl.joints):
            d[3 + i] = j.damping
        self.B = B
        self.u = B @ tau - d * qd
        # Points and contacts (eq. 8-9)
        self.point_names = tuple(decl.points)
        pts = []
        for name in self.point_names:
            pt = decl.points[name]
            if pt.body not in frames:
                raise ValueError(f"point {name!r}: unknown body {pt.body!r}")
            o, a = frames[pt.body]
            pts.append(ca.vertcat(*_apply_frame(o, a, pt.at)))
        self.points = ca.horzcat(*pts) if pts else ca.SX.zeros(2, 0)
        self.contact_names = tuple(c.name for c in decl.contacts)
        cvals = []
        for c in decl.contacts:
            if c.kind in ("x", "y"):
                if c.target not in decl.points:
                    raise ValueError(f"contact {c.name!r}: unknown point {c.target!r}")
                cvals.append(self.points[0 if c.kind == "x" else 1,
                                         self.point_names.index(c.target)])
            elif c.kind == "angle":
                if c.target not in frames:
                    raise ValueError(f"contact {c.name!r}: unknown body {c.target!r}")
                cvals.append(frames[c.target][1])
            else:
                raise ValueError(f"contact {c.name!r}: kind must be x, y or angle")
        self.c = ca.vertcat(*cvals)
        if derived is None:
            self.J = ca.jacobian(self.c, q)
            self.Jdqd = ca.jacobian(self.J @ qd, q) @ qd
            cache.store(self)
        else:
            self.J, self.Jdqd = derived["J"], derived["Jdqd"]
        self.contact_kind = {c.name: c.kind for c in decl.contacts}
        self.groups = {g_: tuple(cs) for g_, cs in decl.groups.items()}
        for gname, cs in self.groups.items():
            for cname in cs:
                if cname not in self.contact_names:
                    raise ValueError(f"group {gname!r}: unknown contact {cname!r}")
        self.wall_points = tuple(decl.wall_points)
        self.shapes = self._shapes(decl)
        self._fn: dict[Any, ca.Function] = {}

    def _shapes(self, decl) -> tuple[str, ...]:
        """The declared clearance shapes, or every linked point and drawn ellipse."""
        if decl.clearance is not None:
            shapes = tuple(decl.clearance)
        else:
            linked = [nm for pair in decl.links for nm in pair]
            shapes = tuple(dict.fromkeys(linked)) + tuple(f"ellipse:{b}"
                                                          for b, _, _ in decl.ellipses)
        drawn = {b for b, _, _ in decl.ellipses}
        for s in shapes:
            body = s.partition(":")[2] if s.startswith("ellipse:") else None
            if body is None and s not in decl.points:
                raise ValueError(f"clearance shape {s!r}: no such point; points: "
                                 f"{', '.join(decl.points)}")
            if body is not None and body not in drawn:
                raise ValueError(f"clearance shape {s!r}: body {body!r} has no ellipse")
        return shapes

    # -- plain functions -------------------------------------------------------------------
    @cached_property
    def functions(self) -> dict[str, ca.Function]:
        q, qd, p, tau = self.q, self.qd, self.p, self.tau
        f = {
            "M": ca.Function("M", [q, p], [self.M]),
            "f_cg": ca.Function("f_cg", [q, qd, p], [self.f_cg]),
            "u": ca.Function("u", [qd, tau, p], [self.u]),
            "points": ca.Function("points", [q, p], [self.points]),
            "c": ca.Function("c", [q, p], [self.c]),
            "J": ca.Function("J", [q, p], [self.J]),
            "Jdqd": ca.Function("Jdqd", [q, qd, p], [self.Jdqd]),
            "T": ca.Function("T", [q, qd, p], [self.T]),
            "V": ca.Function("V", [q, p], [self.V]),
            "mass": ca.Function("mass", [p], [self.total_mass]),
            "body_mass": ca.Function("body_mass", [p],
                                     [ca.vertcat(*[b.mass for b in self.bodies])]),
            "body_inertia": ca.Function("body_inertia", [p],
                                        [ca.vertcat(*[b.inertia for b in self.bodies])]),
            "rates": ca.Function("rates", [qd], [self.B.T @ qd]),
        }
        return f


def damped_joints(decl) -> tuple[str, ...]:
    """The joints a declaration damps (a damping that is not structurally zero)."""
    return tuple(j.name for j in decl.joints if not ca.SX(j.damping).is_zero())


def with_damping(morph: Morphology, decl, damped: tuple[str, ...] | None):
    """``decl`` with only the joints in ``damped`` keeping their declared damping (eq. 4-5); the
    others undamped. None: as declared. A name that is no damped joint is a ValueError."""
    if damped is None:
        return decl
    import dataclasses

    known = damped_joints(decl)
    for name in damped:
        if name not in known:
            raise ValueError(f"morphology {morph.name!r} damps no joint {name!r}; its damped "
                             f"joints: {', '.join(known) or 'none'}")
    joints = tuple(j if j.name in damped else dataclasses.replace(j, damping=0.0)
                   for j in decl.joints)
    return dataclasses.replace(decl, joints=joints)


def declaration_hash(morph: Morphology) -> str:
    """A hash of what a morphology declares (used to key caches): its name, class, options,
    coordinates, parameter names and declaration (with symbolic parameters), the climbopt and
    CasADi versions. The same whether the model was derived or loaded from the disk cache."""
    return symbolic_model(morph).declaration_key[:16]


def symbolic_model(morph: Morphology, damped: tuple[str, ...] | None = None) -> SymbolicModel:
    """The derived model of ``morph``'s class and options (with only the joints ``damped``
    damped, if given; ``[morphology] damped``), derived once per process."""
    key = (type(morph).__module__, type(morph).__qualname__,
           repr(getattr(morph, "options", None)),
           None if damped is None else tuple(sorted(set(damped))))
    if key not in _CACHE:
        _CACHE[key] = SymbolicModel(morph, None if damped is None else key[-1])
    return _CACHE[key]
