"""A morphology bound to parameter values: numeric functions of numpy arrays, in SI.

``climbopt.morphology(name, **overrides)`` returns one. Sign convention: M qdd = f_cg + u + J^T lam.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from climbopt.errors import SpecError
from climbopt.mechanics.derive import SymbolicModel, symbolic_model
from climbopt.mechanics.morphology import Morphology
from climbopt.units import SI, UnitSystem


def resolve_params(morph: Morphology, overrides: Mapping[str, float],
                   field: str = "morphology.params") -> dict[str, float]:
    """Defaults with overrides applied, each checked: known, finite, above its lower bound."""
    values = {k: float(v.value) for k, v in morph.params.items()}
    for k, v in overrides.items():
        if k not in morph.params:
            raise SpecError(f"{field}.{k}", f"unknown parameter of morphology {morph.name!r}; "
                            f"known: {', '.join(morph.params)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SpecError(f"{field}.{k}", f"must be a number ({morph.params[k].unit}), "
                            f"got {v!r}")
        values[k] = float(v)
    for k, v in values.items():
        par = morph.params[k]
        if not math.isfinite(v):
            raise SpecError(f"{field}.{k}", f"must be finite, got {v!r}")
        if (par.strict and v <= par.lower) or (not par.strict and v < par.lower):
            rel = ">" if par.strict else ">="
            raise SpecError(f"{field}.{k}", f"must be {rel} {par.lower:g} {par.unit} "
                            f"({par.doc or k}), got {v!r}")
    return values


class Model:
    """Numeric view of a derived morphology at fixed parameters (SI)."""

    def __init__(self, morph: Morphology, overrides: Mapping[str, float] | None = None,
                 damped: Sequence[str] | None = None):
        """``damped``: the joints that keep their declared damping (None: all, as declared)."""
        self.morph = morph
        self.sym: SymbolicModel = symbolic_model(morph, None if damped is None
                                                 else tuple(damped))
        self.params = resolve_params(morph, overrides or {})
        self.name = morph.name
        self.coordinates = self.sym.coordinates
        self.joint_labels = dict(morph.joint_labels)  # coordinate -> words (may be partial)
        self.actuated = self.sym.actuated
        self.contact_groups = dict(self.sym.groups)
        self.contacts = self.sym.contact_names
        self.wall_points = self.sym.wall_points
        self.n = self.sym.n
        self._p = np.array([self.params[k] for k in self.sym.param_names])
        fn = self.sym.functions
        masses = np.asarray(fn["body_mass"](self._p)).ravel()
        inertias = np.asarray(fn["body_inertia"](self._p)).ravel()
        for b, m, j in zip(self.sym.bodies, masses, inertias):
            if not (m > 0 and j > 0):
                raise SpecError("morphology.params", f"body {b.name!r} has mass {m:g} kg and "
                                f"inertia {j:g} kg m^2; both must be > 0")
        self.total_mass = float(fn["mass"](self._p))

    def with_params(self, values: Mapping[str, float]) -> Model:
        """This model (the same derived functions) with the parameters ``values`` (SI) set:
        e.g. a design question's optimum (climbopt.problem.design)."""
        import copy

        out = copy.copy(self)
        out.params = resolve_params(self.morph, {**self.params, **values})
        out._p = np.array([out.params[k] for k in self.sym.param_names])
        out.total_mass = float(self.sym.functions["mass"](out._p))
        return out

    # -- parameters in a unit system -------------------------------------------------------
    def param_vector(self, units: UnitSystem = SI) -> np.ndarray:
        """Parameter values in ``units`` (in the order of the symbolic model's p)."""
        return np.array([units.to_internal(self.params[k], self.morph.params[k].unit)
                         for k in self.sym.param_names])

    def coordinate_units(self) -> list[str]:
        """'m' for the base position, 'rad' for the angles."""
        return ["m", "m"] + ["rad"] * (self.n - 2)

    def lam_unit(self, constraint: str) -> str:
        return "N m" if self.sym.contact_kind[constraint] == "angle" else "N"

    # -- the public numeric API -------------------------------------------------------------
    def default_pose(self, pose: Mapping[str, float] | None = None) -> np.ndarray:
        """q of the morphology's start pose: its own, or solved from its declared targets with
        the pose parameters ``pose`` (name -> value; the others at their defaults)."""
        q = self.morph.default_pose(self.params) if not pose else None
        if q is None:
            from climbopt.mechanics.pose import solve_pose

            q = solve_pose(self.morph, self.params, pose)
        return np.asarray(q, dtype=float)

    def _f(self, name, *args):
        return np.asarray(self.sym.functions[name](*args, self._p))

    def mass_matrix(self, q) -> np.ndarray:
        """M(q), eq. A.6."""
        return self._f("M", q)

    def f_cg(self, q, qd) -> np.ndarray:
        """Coriolis, centrifugal and gravity forces, eq. A.7."""
        return self._f("f_cg", q, qd).ravel()

    def generalized_forces(self, qd, tau) -> np.ndarray:
        """u of eq. 4: actuator torques minus joint damping."""
        return self._f("u", qd, tau).ravel()

    def point(self, name: str, q) -> np.ndarray:
        if name not in self.sym.point_names:
            raise KeyError(f"unknown point {name!r}; known: {', '.join(self.sym.point_names)}")
        return self._f("points", q)[:, self.sym.point_names.index(name)]

    def points(self, q) -> dict[str, np.ndarray]:
        P = self._f("points", q)
        return {nm: P[:, i] for i, nm in enumerate(self.sym.point_names)}

    def _rows(self, constraints: Sequence[str]) -> list[int]:
        for c in constraints:
            if c not in self.contacts:
                raise KeyError(f"unknown contact constraint {c!r}; known: "
                               f"{', '.join(self.contacts)}")
        return self.sym.rows(tuple(constraints))

    def friction_contacts(self, point: str) -> tuple[str, str]:
        """The (normal, tangent) contact constraints of a friction cone at ``point``: its x and
        its y contact (``limits.friction``); a ValueError when it lacks one."""
        decl = self.sym.decl.contacts
        by_kind = {c.kind: c.name for c in decl if c.target == point}
        if "x" not in by_kind or "y" not in by_kind:
            both = sorted({c.target for c in decl if c.kind == "x"
                           and any(d.target == c.target and d.kind == "y" for d in decl)})
            raise ValueError(f"morphology {self.name!r} holds no point {point!r} in both x and "
                             f"y (a cone needs a normal and a tangential contact); points it "
                             f"holds so: {', '.join(both) or 'none'}")
        return by_kind["x"], by_kind["y"]

    def constraint_values(self, q, constraints: Sequence[str]) -> np.ndarray:
        return self._f("c", q).ravel()[self._rows(constraints)]

    def contact_jacobian(self, q, constraints: Sequence[str]) -> np.ndarray:
        """Rows of J = dc/dq (eq. 8) for the named constraints."""
        return self._f("J", q)[self._rows(constraints), :]

    def jdot_qd(self, q, qd, constraints: Sequence[str]) -> np.ndarray:
        return self._f("Jdqd", q, qd).ravel()[self._rows(constraints)]

    def forward_dynamics(self, q, qd, tau, constraints: Sequence[str] = ()):
        """qdd and lam with the named constraints held (eq. 6 + 9, i.e. eq. 10)."""
        M = self.mass_matrix(q)
        rhs = self.f_cg(q, qd) + self.generalized_forces(qd, tau)
        k = len(constraints)
        if k == 0:
            return np.linalg.solve(M, rhs), np.zeros(0)
        J = self.contact_jacobian(q, constraints)
        K = np.block([[M, -J.T], [J, np.zeros((k, k))]])
        sol = np.linalg.solve(K, np.concatenate([rhs, -self.jdot_qd(q, qd, constraints)]))
        return sol[: self.n], sol[self.n:]

    def contact_forces(self, q, qd, tau, constraints: Sequence[str]) -> np.ndarray:
        """lam = (J M^-1 J^T)^-1 (-J M^-1 (f_cg + u) - Jdot qd), eq. 10."""
        return self.forward_dynamics(q, qd, tau, constraints)[1]

    def impact(self, q, qd_minus, constraints: Sequence[str]) -> np.ndarray:
        """qd+ = (I - M^-1 J^T (J M^-1 J^T)^-1 J) qd-, eq. 14 (corrected in docs/paper.md)."""
        M = self.mass_matrix(q)
        J = self.contact_jacobian(q, constraints)
        MiJt = np.linalg.solve(M, J.T)
        Lam = -np.linalg.solve(J @ MiJt, J @ np.asarray(qd_minus, float))
        return np.asarray(qd_minus, float) + MiJt @ Lam

    def ellipses(self) -> list[tuple[str, float, float]]:
        """Drawable ellipses (body, semi-axis across, semi-axis along), numeric (m)."""
        import casadi as ca

        out = []
        for body, a, b in self.sym.decl.ellipses:
            f = ca.Function("e", [self.sym.p], [ca.SX(a), ca.SX(b)])
            ea, eb = f(self._p)
            out.append((body, float(ea), float(eb)))
        return out

    def kinetic_energy(self, q, qd) -> float:
        return float(self._f("T", q, qd).item())

    def potential_energy(self, q) -> float:
        return float(self._f("V", q).item())
