"""The start pose solved from declared targets (climbopt.mechanics.declare.Pose).

A morphology declares where its points are in the start pose (the foot at (0, -5) mm, the tail
tip on the wall x = 0, the body centre at x = 15 mm, the body upright, ...). The core solves

    r(q, p) = [t_k(q, p) - v_k(p)]_k = 0

for q, with t_k the targeted point coordinate (world frame, m) or body angle (rad) as derived
from the declaration (climbopt.mechanics.derive) and v_k the declared values (numbers, or
expressions of the parameters and of the morphology's pose parameters, ``pose_params``: the
body's distance from the wall, its pitch, the foot's height, ... set by the spec). The iteration is
Newton's method with minimum-norm least-squares steps dq = -J^+ r (J = dr/dq by CasADi AD; this
is Gauss-Newton when r has more rows than q, and keeps the step small when it has fewer) and a
backtracking line search on |r|, from a deterministic seed. A declared ``sign`` hint chooses
the branch (e.g. the knee bent down): a solution of the wrong sign is discarded and the
iteration restarts from the seed with that coordinate's sign flipped. Targets that no q reaches
(a foot beyond the leg's reach) stall the iteration at |r| > 0: a ValueError then names the
morphology and the target missed by the most.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import casadi as ca
import numpy as np

from climbopt.errors import SpecError
from climbopt.mechanics.declare import Pose

TOL = 1e-12  # largest accepted residual (m or rad)
MAX_ITER = 100
MAX_TURN = 0.5  # rad: the largest change of an angle in one Newton step


def _residual_function(sm) -> ca.Function:
    """r(q, p) and J = dr/dq of the declared targets (cached on the symbolic model)."""
    if "pose" in sm._fn:
        return sm._fn["pose"]
    pose: Pose = sm.decl.pose
    rows = []
    for t in pose.targets:
        if t.kind in ("x", "y"):
            if t.target not in sm.point_names:
                raise ValueError(f"morphology {sm.name!r}: pose target {t.kind} of unknown point "
                                 f"{t.target!r}; points: {', '.join(sm.point_names)}")
            rows.append(sm.points[0 if t.kind == "x" else 1, sm.point_names.index(t.target)])
        elif t.kind == "angle":
            if t.target not in sm.frames:
                raise ValueError(f"morphology {sm.name!r}: pose target angle of unknown body "
                                 f"{t.target!r}; bodies: {', '.join(sm.frames)}")
            rows.append(sm.frames[t.target][1])
        else:
            raise ValueError(f"morphology {sm.name!r}: pose target kind must be x, y or angle; "
                             f"got {t.kind!r}")
        rows[-1] = rows[-1] - t.value
    for name, table in (("seed", pose.seed), ("sign", pose.sign)):
        for c in table:
            if c not in sm.coordinates:
                raise ValueError(f"morphology {sm.name!r}: pose {name} of unknown coordinate "
                                 f"{c!r}; q = {', '.join(sm.coordinates)}")
    for c, s in pose.sign.items():
        if s not in (-1, 1):
            raise ValueError(f"morphology {sm.name!r}: pose sign of {c!r} must be +1 or -1; "
                             f"got {s!r}")
    r = ca.vertcat(*rows)
    sm._fn["pose"] = ca.Function("pose", [sm.q, sm.p, sm.pose_p], [r, ca.jacobian(r, sm.q)])
    return sm._fn["pose"]


def _seeds(sm, pose: Pose) -> list[np.ndarray]:
    """The declared seed with each sign-hinted coordinate given its sign (1 rad where the seed
    is 0), then with the hinted coordinates at 0.5 and 2 rad of their sign, then the raw seed."""
    base = np.zeros(sm.n)
    for c, v in pose.seed.items():
        base[sm.coordinates.index(c)] = float(v)
    out: list[np.ndarray] = []
    for mag in (None, 0.5, 2.0, "raw"):
        q = base.copy()
        for c, s in pose.sign.items():
            i = sm.coordinates.index(c)
            if mag != "raw":
                q[i] = s * (mag if mag is not None else (abs(q[i]) or 1.0))
        if not any(np.array_equal(q, o) for o in out):
            out.append(q)
    return out


def _wrap(q: np.ndarray) -> np.ndarray:
    """The angles (phi and every joint, q[2:]) wrapped to (-pi, pi]: the same pose."""
    q = q.copy()
    q[2:] = np.pi - np.mod(np.pi - q[2:], 2 * np.pi)
    return q


def _newton(fn: ca.Function, q: np.ndarray, p: np.ndarray,
            v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Damped minimum-norm Newton iteration on r(q) = 0; returns (q, r) where it stopped.

    Each step changes no angle by more than MAX_TURN (so that it stays on the seed's branch);
    a backtracking line search then asks for a decrease of |r|."""
    r, J = (np.asarray(a, float) for a in fn(q, p, v))
    r = r.ravel()
    for _ in range(MAX_ITER):
        nr = np.linalg.norm(r)
        if nr < 1e-16:
            break
        dq = np.linalg.lstsq(J, -r, rcond=None)[0]
        turn = np.abs(dq[2:]).max(initial=0.0)
        t = min(1.0, MAX_TURN / turn) if turn > 0 else 1.0
        while t > 1e-8:
            qn = q + t * dq
            rn, Jn = (np.asarray(a, float) for a in fn(qn, p, v))
            rn = rn.ravel()
            if np.linalg.norm(rn) < (1 - 1e-4 * t) * nr:
                break
            t *= 0.5
        else:
            break  # no descent: converged to round-off, or stalled at a least-squares minimum
        q, r, J = qn, rn, Jn
    return _wrap(q), r


def pose_values(morph, given: Mapping[str, float] | None = None,
                field: str = "morphology.pose",
                params: Mapping[str, float] | None = None) -> dict[str, float]:
    """The pose parameters' values: the declared defaults (``Morphology.pose_params``) with
    ``given`` applied; an unknown name or a value outside its declared range (at the
    morphology's parameter values ``params``, where the range depends on them) is a SpecError
    naming ``field.<name>``, the range and the parameter's meaning."""
    declared = getattr(morph, "pose_params", {}) or {}
    values = {k: float(v.value) for k, v in declared.items()}
    for k, v in (given or {}).items():
        if k not in declared:
            known = ", ".join(declared) or "none (give q as a list instead)"
            raise SpecError(f"{field}.{k}", f"morphology {morph.name!r} has no pose parameter "
                            f"{k!r}; its pose parameters: {known}")
        par = declared[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise SpecError(f"{field}.{k}", f"must be a finite number ({par.unit}); got {v!r}")
        lower, upper = par.range(params)
        low_ok = v > lower if par.strict else v >= lower
        if not (low_ok and v <= upper):
            lo = "(" if par.strict else "["
            at = "" if par.bounds is None or params is None else " at these parameters"
            raise SpecError(f"{field}.{k}", f"must be within {lo}{lower:g}, {upper:g}] "
                            f"{par.unit}{at} ({par.doc}); got {v!r}")
        values[k] = float(v)
    return values


def solve_pose(morph, params: Mapping[str, float],
               pose: Mapping[str, float] | None = None) -> np.ndarray:
    """q (SI) reaching every target of ``morph``'s declared ``pose`` at numeric ``params`` and
    pose parameters ``pose`` (name -> value; the others at their declared defaults)."""
    from climbopt.mechanics.derive import symbolic_model

    sm = symbolic_model(morph)
    values = pose_values(morph, pose, params=params)
    pose = sm.decl.pose
    if pose is None:
        raise NotImplementedError(f"morphology {sm.name!r} ({type(morph).__module__}) declares "
                                  "no start pose: give Declaration(pose=Pose(targets=...)) or "
                                  "override default_pose(params)")
    fn = _residual_function(sm)
    p = np.array([float(params[k]) for k in sm.param_names])
    v = np.array([values[k] for k in sm.pose_names])
    best: tuple[float, np.ndarray, str] | None = None
    for q0 in _seeds(sm, pose):
        q, r = _newton(fn, q0, p, v)
        err = float(np.abs(r).max(initial=0.0))
        wrong = [c for c, s in pose.sign.items() if not s * q[sm.coordinates.index(c)] > 0]
        if err <= TOL and not wrong:
            # round-off below 1e-15 (m or rad) is set to zero: a coordinate pinned at 0 (the
            # body's height and pitch in the built-in poses) is exactly 0, as when written by hand
            return np.where(np.abs(q) < 1e-15, 0.0, q)
        why = (f"the solution has the wrong sign of {', '.join(wrong)}" if err <= TOL else
               f"{_worst(pose, r)}")
        if best is None or err < best[0]:
            best = (err, q, why)
    assert best is not None
    raise ValueError(f"morphology {sm.name!r} cannot reach the targets of its start pose "
                     f"(Declaration.pose) at these parameters: {best[2]}")


def _worst(pose: Pose, r: np.ndarray) -> str:
    """The targets missed, worst first: 'x of 'foot' off by 1.2 mm, ...'."""
    out = []
    for k in np.argsort(-np.abs(r)):
        if abs(r[k]) <= TOL:
            break
        t = pose.targets[k]
        unit, scale = ("mm", 1e3) if t.kind in ("x", "y") else ("rad", 1.0)
        out.append(f"{t.kind} of {t.target!r} off by {abs(r[k]) * scale:.4g} {unit}")
    return "the closest pose found misses " + ", ".join(out) + " (out of reach?)"
