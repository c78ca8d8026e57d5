"""The NLP building blocks derived from a symbolic model, as CasADi Functions.

Implicit dynamics with contacts (eq. 6 + 9), explicit dynamics (eq. 10), plastic impact
(eq. 11-12), lift-off (eq. 6 + 9 with explicit unknowns), stance node projection onto the contact
manifold, constraint values (eq. 8) and wall-point coordinates. Every backend replays them
through ``Backend.apply``; each is built once per contact set and kept in ``self._fn``.

``Residuals`` is a mixin of :class:`climbopt.mechanics.derive.SymbolicModel`, so call sites read
``model.sym.dynamics_residual(contacts)``.
"""

from __future__ import annotations

from typing import Any

import casadi as ca


class Residuals:
    """NLP building blocks of a derived model (mixin; the attributes are the model's)."""

    n: int
    q: ca.SX
    qd: ca.SX
    p: ca.SX
    tau: ca.SX
    M: ca.SX
    f_cg: ca.SX
    u: ca.SX
    c: ca.SX
    J: ca.SX
    Jdqd: ca.SX
    points: ca.SX
    contact_names: tuple[str, ...]
    point_names: tuple[str, ...]
    _fn: dict[Any, ca.Function]

    def rows(self, constraints: tuple[str, ...]) -> list[int]:
        """Row indices of the named constraints in c, J and Jdot qd."""
        return [self.contact_names.index(c) for c in constraints]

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

    def link_power(self) -> ca.Function:
        """The power each actuator delivers to its link, (tau_i - r_i qd_i) qd_i: u's actuated
        rows (eq. 4-5, after the joint's damping) times the joint rates (``limits.power_at =
        "link"``; at the motor it is tau_i qd_i)."""
        if "link_power" not in self._fn:
            B = self.B  # type: ignore[attr-defined]
            pw = (B.T @ self.u) * (B.T @ self.qd)
            self._fn["link_power"] = ca.Function("link_power", [self.qd, self.tau, self.p], [pw])
        return self._fn["link_power"]

    def constraint_values(self, constraints: tuple[str, ...]) -> ca.Function:
        """c(q) of the named constraints (eq. 8): where a landing puts them."""
        key = ("cvals", constraints)
        if key not in self._fn:
            self._fn[key] = ca.Function("cvals", [self.q, self.p],
                                        [self.c[self.rows(constraints)]])
        return self._fn[key]

    def clearance_jacobians(self, constraints: tuple[str, ...],
                            shapes: tuple[str, ...]) -> ca.Function:
        """(q, p) -> (d c/dq of the named constraints, d clearance/dq of ``shapes``): which
        shapes the held contacts fix in x (:func:`climbopt.problem.ocp.clearance`)."""
        key = ("clearjac", constraints, shapes)
        if key not in self._fn:
            c = self.c[self.rows(constraints)]
            x = self.clearance(shapes)(self.q, self.p)
            self._fn[key] = ca.Function("clearjac", [self.q, self.p],
                                        [ca.jacobian(c, self.q), ca.jacobian(x, self.q)])
        return self._fn[key]

    def point_x(self, names: tuple[str, ...]) -> ca.Function:
        """The x coordinates (m) of the named points: wall clearance x >= 0."""
        key = ("px", names)
        if key not in self._fn:
            idx = [self.point_names.index(nm) for nm in names]
            self._fn[key] = ca.Function("px", [self.q, self.p], [self.points[0, idx].T])
        return self._fn[key]

    def clearance(self, shapes: tuple[str, ...]) -> ca.Function:
        """The distance (m) of each shape from the wall, x >= 0 to be out of it: a point's x,
        or for ``"ellipse:<body>"`` the ellipse's leftmost x,
        o_x - sqrt((a cos theta)^2 + (b sin theta)^2) with o its centre and theta its angle."""
        if not any(s.startswith("ellipse:") for s in shapes):
            return self.point_x(shapes)
        key = ("clear", shapes)
        if key not in self._fn:
            axes = {b: (a_, b_) for b, a_, b_ in self.decl.ellipses}
            rows = []
            for s in shapes:
                if s.startswith("ellipse:"):
                    body = s.partition(":")[2]
                    (ox, _), th = self.frames[body]
                    a_, b_ = axes[body]
                    rows.append(ox - ca.sqrt((a_ * ca.cos(th)) ** 2 + (b_ * ca.sin(th)) ** 2))
                else:
                    rows.append(self.points[0, self.point_names.index(s)])
            self._fn[key] = ca.Function("clear", [self.q, self.p], [ca.vertcat(*rows)])
        return self._fn[key]
