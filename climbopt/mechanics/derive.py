"""Derived dynamics: one symbolic source of truth per morphology.

From a declaration (climbopt.mechanics.declare) the core derives once, in CasADi SX, with the
physical parameters p as a symbolic input:

- kinetic and potential energy T(q, qd, p), V(q, p) (eq. A.1-A.2);
- the mass matrix M(q) = d^2 L / d qd^2 (eq. A.6);
- f_cg(q, qd) = dL/dq - d/dq (dL/dqd) qd (eq. A.7), so that M qdd = f_cg + u + J^T lam (eq. 6-7);
- u(qd, tau) = B tau - d qd (eq. 4-5);
- the contact constraint values c(q), Jacobian J = dc/dq (eq. 8) and Jdot qd (eq. 9).

The NLP building blocks (implicit dynamics with contacts, eq. 6 + 9; plastic impact, eq. 12-14;
lift-off) are CasADi Functions of these, replayed by every backend through ``apply``.

The derived expressions (T, V, total mass, M, f_cg, J, Jdot qd) are cached on disk as one
serialised CasADi Function of (q, qd, p), keyed by a hash of the morphology's declaration, the
climbopt version and the CasADi version, in ``$CLIMBOPT_CACHE_DIR`` (default
``~/.cache/climbopt``; ``off`` disables it). A hit rebuilds the same attributes by calling the
loaded Function on fresh symbols; ``DERIVATIONS`` counts the derivations done in this process.
"""

from __future__ import annotations

import hashlib
import os
from functools import cached_property
from pathlib import Path
from typing import Any

import casadi as ca

from climbopt.mechanics.morphology import Morphology

_CACHE: dict[tuple, SymbolicModel] = {}
DERIVATIONS = 0  # symbolic derivations done in this process (disk-cache hits do not count)
_DERIVED = ("T", "V", "total_mass", "M", "f_cg", "J", "Jdqd")


def cache_dir() -> Path | None:
    """The disk cache folder (``$CLIMBOPT_CACHE_DIR``, default ``~/.cache/climbopt``), or None
    when the variable is ``off``."""
    v = os.environ.get("CLIMBOPT_CACHE_DIR", "")
    if v.lower() in ("off", "0", "false", "no"):
        return None
    return Path(v) if v else Path.home() / ".cache" / "climbopt"


def _declaration_key(morph: Morphology, decl) -> str:
    from climbopt import __version__

    text = "|".join([morph.name, type(morph).__module__, type(morph).__qualname__,
                     str(tuple(morph.coordinates)), str(tuple(morph.params)), repr(decl),
                     __version__, ca.__version__])
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _cache_file(sm: SymbolicModel) -> Path | None:
    d = cache_dir()
    return None if d is None else d / f"model-{sm.name}-{sm.declaration_key}.casadi"


def _cache_load(sm: SymbolicModel) -> dict[str, Any] | None:
    f = _cache_file(sm)
    if f is None or not f.is_file():
        return None
    try:
        fn = ca.Function.deserialize(f.read_text())
        out = fn(sm.q, sm.qd, sm.p)
    except Exception:  # a corrupt or foreign file: derive again (and overwrite it)
        return None
    return dict(zip(_DERIVED, out))


def _cache_store(sm: SymbolicModel) -> None:
    f = _cache_file(sm)
    if f is None:
        return
    try:
        fn = ca.Function("derived", [sm.q, sm.qd, sm.p], [getattr(sm, k) for k in _DERIVED],
                         ["q", "qd", "p"], list(_DERIVED))
        f.parent.mkdir(parents=True, exist_ok=True)
        tmp = f.with_name(f"{f.name}.{os.getpid()}.tmp")
        tmp.write_text(fn.serialize())
        os.replace(tmp, f)
    except OSError:  # a read-only cache folder only costs the next process a derivation
        pass


def _rot(a):
    c, s = ca.cos(a), ca.sin(a)
    return c, s


def _apply_frame(origin, angle, local):
    c, s = _rot(angle)
    return (origin[0] + c * local[0] - s * local[1], origin[1] + s * local[0] + c * local[1])


class SymbolicModel:
    """The derived model of one morphology class, independent of parameter values."""

    def __init__(self, morph: Morphology):
        self.morph = morph
        self.name = morph.name
        self.param_names: tuple[str, ...] = tuple(morph.params)
        self.p = ca.SX.sym("p", len(self.param_names))
        pd = {n: self.p[i] for i, n in enumerate(self.param_names)}
        decl = morph.declare(pd)
        self.decl = decl
        self.coordinates: tuple[str, ...] = tuple(morph.coordinates)
        n = len(self.coordinates)
        if n != 3 + len(decl.joints):
            raise ValueError(f"morphology {morph.name!r}: {n} coordinates but "
                             f"{len(decl.joints)} joints (expected 3 + joints)")
        for i, j in enumerate(decl.joints):
            if self.coordinates[3 + i] != j.name:
                raise ValueError(f"morphology {morph.name!r}: coordinate {3 + i} is "
                                 f"{self.coordinates[3 + i]!r} but joint {i} is {j.name!r}")
        self.n = n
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
        self.declaration_key = _declaration_key(morph, decl)
        derived = _cache_load(self)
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
            _cache_store(self)
        else:
            self.J, self.Jdqd = derived["J"], derived["Jdqd"]
        self.contact_kind = {c.name: c.kind for c in decl.contacts}
        self.groups = {g_: tuple(cs) for g_, cs in decl.groups.items()}
        for gname, cs in self.groups.items():
            for cname in cs:
                if cname not in self.contact_names:
                    raise ValueError(f"group {gname!r}: unknown contact {cname!r}")
        self.wall_points = tuple(decl.wall_points)
        self._fn: dict[Any, ca.Function] = {}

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

    def rows(self, constraints: tuple[str, ...]) -> list[int]:
        return [self.contact_names.index(c) for c in constraints]

    # -- NLP building blocks (cached per contact set) --------------------------------------
    def dynamics_residual(self, constraints: tuple[str, ...]) -> ca.Function:
        """Implicit dynamics on one collocation/integration point, scaled by the step h.

        r = [dq - h qd;  M dqd - h (f_cg + u + J^T lam);  J dqd + h Jdot qd]   (eq. 6, 9)
        where dq, dqd approximate h * d/dt (q, qd). With no contacts lam is empty (eq. 7).
        """
        key = ("dyn", constraints)
        if key not in self._fn:
            q, qd, p, tau = self.q, self.qd, self.p, self.tau
            n, k = self.n, len(constraints)
            dq, dqd = ca.SX.sym("dq", n), ca.SX.sym("dqd", n)
            h, lam = ca.SX.sym("h"), ca.SX.sym("lam", k)
            rhs = self.f_cg + self.u
            res = [dq - h * qd]
            if k:
                Js = self.J[self.rows(constraints), :]
                res += [self.M @ dqd - h * (rhs + Js.T @ lam),
                        Js @ dqd + h * self.Jdqd[self.rows(constraints)]]
            else:
                res += [self.M @ dqd - h * rhs]
            self._fn[key] = ca.Function("dyn", [q, qd, dq, dqd, h, tau, lam, p],
                                        [ca.vertcat(*res)])
        return self._fn[key]

    def explicit_dynamics(self, constraints: tuple[str, ...]) -> ca.Function:
        """xdot = [qd; qdd] with qdd, lam from the KKT system of eq. 6 + 9 (eq. 10)."""
        key = ("xdot", constraints)
        if key not in self._fn:
            q, qd, p, tau = self.q, self.qd, self.p, self.tau
            k = len(constraints)
            rhs = self.f_cg + self.u
            if k:
                Js = self.J[self.rows(constraints), :]
                K = ca.blockcat([[self.M, -Js.T], [Js, ca.SX.zeros(k, k)]])
                sol = ca.solve(K, ca.vertcat(rhs, -self.Jdqd[self.rows(constraints)]))
                qdd, lam = sol[: self.n], sol[self.n:]
            else:
                qdd, lam = ca.solve(self.M, rhs), ca.SX.zeros(0)
            self._fn[key] = ca.Function("xdot", [q, qd, tau, p], [ca.vertcat(qd, qdd), lam])
        return self._fn[key]

    def impact_residual(self, constraints: tuple[str, ...]) -> ca.Function:
        """Plastic impact (eq. 12 and 11, corrected): [M (qd+ - qd-) - J^T Lam; J qd+]."""
        key = ("impact", constraints)
        if key not in self._fn:
            q, p = self.q, self.p
            k = len(constraints)
            qdm, qdp, Lam = ca.SX.sym("qdm", self.n), ca.SX.sym("qdp", self.n), ca.SX.sym("L", k)
            Js = self.J[self.rows(constraints), :]
            r = ca.vertcat(self.M @ (qdp - qdm) - Js.T @ Lam, Js @ qdp)
            self._fn[key] = ca.Function("impact", [q, qdm, qdp, Lam, p], [r])
        return self._fn[key]

    def liftoff_residual(self, constraints: tuple[str, ...]) -> ca.Function:
        """Contact dynamics at one state with explicit qdd, lam unknowns (eq. 6 + 9):
        [M qdd - f_cg - u - J^T lam;  J qdd + Jdot qd]. Bounding lam to zero imposes lift-off."""
        key = ("liftoff", constraints)
        if key not in self._fn:
            q, qd, p, tau = self.q, self.qd, self.p, self.tau
            k = len(constraints)
            qdd, lam = ca.SX.sym("qdd", self.n), ca.SX.sym("lam", k)
            Js = self.J[self.rows(constraints), :]
            r = ca.vertcat(self.M @ qdd - self.f_cg - self.u - Js.T @ lam,
                           Js @ qdd + self.Jdqd[self.rows(constraints)])
            self._fn[key] = ca.Function("liftoff", [q, qd, tau, qdd, lam, p], [r])
        return self._fn[key]

    def projection_residual(self, constraints: tuple[str, ...]) -> ca.Function:
        """Node continuity in a stance phase, projected onto the contact manifold.

        The transcribed dynamics hold the contacts at the acceleration level (eq. 9), so a
        segment's end state drifts off c(q) = const by the discretisation error. The next node is
        the segment's end state moved along J^T (multipliers mu, nu, one per constraint) so that
        the contacts hold at the position and velocity level at every node:
        [q+ - q_end - J(q+)^T mu;  qd+ - qd_end - J(q+)^T nu;  c(q+) - c(q0);  J(q+) qd+].
        mu and nu vanish as the mesh is refined (they are the drift, not a force).
        """
        key = ("proj", constraints)
        if key not in self._fn:
            n, k = self.n, len(constraints)
            rows = self.rows(constraints)
            q, qd, p = self.q, self.qd, self.p
            qe, qde, q0 = (ca.SX.sym(s, n) for s in ("q_end", "qd_end", "q0"))
            mu, nu = ca.SX.sym("mu", k), ca.SX.sym("nu", k)
            Js = self.J[rows, :]
            c0 = ca.substitute(self.c[rows], q, q0)
            r = ca.vertcat(q - qe - Js.T @ mu, qd - qde - Js.T @ nu, self.c[rows] - c0,
                           Js @ qd)
            self._fn[key] = ca.Function("proj", [q, qd, qe, qde, q0, mu, nu, p], [r])
        return self._fn[key]

    def constraint_values(self, constraints: tuple[str, ...]) -> ca.Function:
        key = ("cvals", constraints)
        if key not in self._fn:
            self._fn[key] = ca.Function("cvals", [self.q, self.p],
                                        [self.c[self.rows(constraints)]])
        return self._fn[key]

    def point_x(self, names: tuple[str, ...]) -> ca.Function:
        key = ("px", names)
        if key not in self._fn:
            idx = [self.point_names.index(nm) for nm in names]
            self._fn[key] = ca.Function("px", [self.q, self.p], [self.points[0, idx].T])
        return self._fn[key]


def declaration_hash(morph: Morphology) -> str:
    """A hash of what a morphology declares (used to key caches): its name, class, coordinates,
    parameter names and declaration (with symbolic parameters), the climbopt and CasADi
    versions. The same whether the model was derived or loaded from the disk cache."""
    return symbolic_model(morph).declaration_key[:16]


def symbolic_model(morph: Morphology) -> SymbolicModel:
    """The derived model of ``morph``'s class, derived once per process."""
    key = (type(morph).__module__, type(morph).__qualname__)
    if key not in _CACHE:
        _CACHE[key] = SymbolicModel(morph)
    return _CACHE[key]
