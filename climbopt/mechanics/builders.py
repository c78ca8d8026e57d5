"""Builders for the common shapes of a declaration (climbopt.mechanics.declare).

- :func:`rod`: a uniform rod hanging along its frame's -y (inertia m l^2 / 12 about its centre);
- :func:`body`, :func:`elliptic_body`: a body with named attachment points;
- :func:`chain`: a serial chain of rods hinged end to end, with the named points at each end;
- :func:`on_wall`: start-pose targets (climbopt.mechanics.declare.Target) for points on the wall;
- :func:`two_link_ik`: the analytic inverse kinematics of two rods (a helper for plugins that
  override ``default_pose``; the core solves declared targets itself, climbopt.mechanics.pose).

Every length, mass and damping may be a float or a CasADi SX expression of the parameters
(declarations are symbolic in the parameters, so one derivation serves every value).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from climbopt.mechanics.declare import Body, Joint, Point, Scalar, Target

Vec = tuple[Scalar, Scalar]


def rod(name: str, mass: Scalar, length: Scalar) -> Body:
    """A uniform rod of ``mass`` (kg) and ``length`` (m) hanging along its frame's -y from the
    frame origin: centre of mass at (0, -l/2), inertia m l^2 / 12 about it."""
    return Body(name, mass, mass * length**2 / 12, (0.0, -length / 2))


def body(name: str, mass: Scalar, inertia: Scalar, points: Mapping[str, Vec] | None = None,
         com: Vec = (0.0, 0.0)) -> tuple[Body, dict[str, Point]]:
    """A rigid body and its named attachment points (m, body frame)."""
    return Body(name, mass, inertia, com), {k: Point(name, v) for k, v in (points or {}).items()}


def elliptic_body(name: str, mass: Scalar, a: Scalar, b: Scalar,
                  points: Mapping[str, Vec] | None = None) -> tuple[Body, dict[str, Point]]:
    """An elliptic body of semi-axes ``a`` (across, body x) and ``b`` (along, body y), m, with
    the inertia 1/5 m (a^2 + b^2) about its centre (Table II) and named attachment points."""
    return body(name, mass, mass * (a**2 + b**2) / 5, points)


@dataclass(frozen=True)
class Chain:
    """The joints, named points and drawable links of a serial chain (see :func:`chain`)."""

    joints: tuple[Joint, ...]
    points: dict[str, Point]
    links: tuple[tuple[str, str], ...]
    bodies: tuple[str, ...]

    @property
    def tip(self) -> str:
        """The name of the point at the chain's free end."""
        return self.links[-1][1]


def _each(v: Scalar | Sequence, n: int, what: str) -> list:
    if isinstance(v, (list, tuple)):
        if len(v) != n:
            raise ValueError(f"chain: {what} must be one value or {n}; got {len(v)}")
        return list(v)
    return [v] * n


def chain(parent: str, at: Vec, joints: Sequence[str], lengths: Scalar | Sequence[Scalar],
          masses: Scalar | Sequence[Scalar], damping: Scalar | Sequence[Scalar] = 0.0,
          actuated: bool | Sequence[bool] = True, bodies: Sequence[str] | None = None,
          ends: Sequence[str] | None = None, root: str | None = None) -> Chain:
    """A serial chain of uniform rods (:func:`rod`) hinged end to end.

    Joint ``joints[0]`` sits at ``at`` in ``parent``'s frame; joint ``joints[i]`` at the far end
    ``(0, -l_{i-1})`` of segment i-1. Segment i is body ``bodies[i]`` (default: the joint's name
    with ``_link``) and its far end is the point ``ends[i]`` (default ``<body>_end``);
    ``root`` names the point at ``at`` (default: none). ``lengths``, ``masses``, ``damping``
    (r of eq. 5, N m s/rad) and ``actuated`` are one value for every segment or one each.
    The links (root or first end, ..., tip) are returned for the figures.
    """
    n = len(joints)
    if n == 0:
        raise ValueError("chain: needs at least one joint")
    ls, ms = _each(lengths, n, "lengths"), _each(masses, n, "masses")
    ds, acts = _each(damping, n, "damping"), _each(actuated, n, "actuated")
    names = list(bodies) if bodies is not None else [f"{j}_link" for j in joints]
    tips = list(ends) if ends is not None else [f"{b}_end" for b in names]
    if len(names) != n or len(tips) != n:
        raise ValueError(f"chain: bodies and ends need {n} names each")
    out, pts = [], {}
    if root is not None:
        pts[root] = Point(parent, at)
    prev, loc = parent, at
    for j, b, length, m, d, a, e in zip(joints, names, ls, ms, ds, acts, tips):
        out.append(Joint(j, prev, rod(b, m, length), loc, a, d))
        pts[e] = Point(b, (0.0, -length))
        prev, loc = b, (0.0, -length)
    seq = ([root] if root is not None else []) + tips
    return Chain(tuple(out), pts, tuple(zip(seq, seq[1:])), tuple(names))


def on_wall(point: str, y: Scalar | None = None) -> tuple[Target, ...]:
    """Start-pose targets putting ``point`` on the wall (x = 0), at height ``y`` (m) if given."""
    return (Target("x", point, 0.0),) + (() if y is None else (Target("y", point, y),))


def placed(point: str, x: Scalar, y: Scalar, angle_of: str | None = None,
           angle: Scalar = 0.0) -> tuple[Target, ...]:
    """Start-pose targets putting ``point`` at (x, y) (m) and, if named, body ``angle_of`` at
    ``angle`` (rad): e.g. ``placed("body", 0.015, 0.0, "body")`` for the base."""
    t = (Target("x", point, x), Target("y", point, y))
    return t + (() if angle_of is None else (Target("angle", angle_of, angle),))


def two_link_ik(hip: tuple[float, float], foot: tuple[float, float], l1: float,
                l2: float) -> tuple[float, float, tuple[float, float]]:
    """Absolute angles (from -y, CCW; rad) of two rods of lengths ``l1``, ``l2`` (m) from
    ``hip`` to ``foot`` (world, m) with the knee below the hip-foot line, and the knee.

    Law of cosines: the knee is at distance a = (l1^2 - l2^2 + d^2) / (2 d) along the hip-foot
    line and h = sqrt(l1^2 - a^2) across it. A ValueError when the foot is out of reach.
    """
    hx, hy = hip
    fx, fy = foot
    dx, dy = fx - hx, fy - hy
    d = math.hypot(dx, dy)
    if not abs(l1 - l2) < d < l1 + l2:
        raise ValueError(f"foot at {d * 1e3:.2f} mm from the hip is out of the legs' reach")
    a = (l1**2 - l2**2 + d**2) / (2 * d)
    hgt = math.sqrt(max(l1**2 - a**2, 0.0))
    mx, my = hx + a * dx / d, hy + a * dy / d
    knees = [(mx + hgt * dy / d, my - hgt * dx / d), (mx - hgt * dy / d, my + hgt * dx / d)]
    kx, ky = min(knees, key=lambda k: k[1])  # the knee below the hip-foot line

    def ang(v):  # angle theta with R(theta) (0, -1) = v/|v|, i.e. (sin t, -cos t)
        return math.atan2(v[0], -v[1])

    return ang((kx - hx, ky - hy)), ang((fx - kx, fy - ky)), (kx, ky)
