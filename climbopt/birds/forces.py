"""Ellipsoid mass model and inverse dynamics of the bird's body (paper Sec. II-A-3).

The body is a homogeneous ellipsoid with semi-axes a (towards the trunk) and b (along the body)
centred on the tracked ellipse, so the ellipse centre is the centre of mass and the planar
moment of inertia is I = m (a^2 + b^2) / 5 (the same formula as Table II's body). The mass m is
the mid-point of the species' range (Table I, or the sidecar's ``mass_kg``); the range is kept
for the band. Head, wings, legs and tail are lumped into the ellipsoid.

Newton-Euler in the wall frame (x away from the trunk, y up, g = 9.81 m s^-2 downwards):

    F_net = m a_com                       (every external force, gravity included)
    tau_net = I phi_ddot                  (about the centre of mass; gravity gives none)
    F_surface = F_net - m g_vec = m (a_x, a_y + g)   (what the trunk must supply)

``F_surface`` is the sum of the foot and tail contact forces. With the feet as the only contact
(both feet as one, Sec. II-A-3) it is the foot force; with feet and tail in contact only the sum
is known; in flight it should be zero, so its size there measures the tracking noise. A ballistic
body has F_net = (0, -m g) and F_surface = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from climbopt.birds.dataset import G
from climbopt.birds.kinematics import Jump


@dataclass(frozen=True)
class BodyModel:
    """Homogeneous ellipsoid body (SI)."""

    mass: float
    mass_min: float
    mass_max: float
    a: float  # semi-axis across the body (m)
    b: float  # semi-axis along the body (m)

    @property
    def inertia(self) -> float:
        """Planar moment of inertia about the centre, m (a^2 + b^2) / 5 (kg m^2)."""
        return self.mass * (self.a ** 2 + self.b ** 2) / 5.0


def body_model(jump: Jump, mass_kg: float | None = None) -> BodyModel:
    """The ellipsoid of a jump: mass mid-range (or ``mass_kg``), semi-axes from the sidecar
    or the treecreeper's proportions (``Jump.semi_axes_m``)."""
    lo, hi = jump.track.mass_kg
    a, b = jump.semi_axes_m
    return BodyModel(mass=0.5 * (lo + hi) if mass_kg is None else mass_kg, mass_min=lo,
                     mass_max=hi, a=min(a, b), b=max(a, b))


@dataclass
class NetForces:
    """Net force and torque series of one jump (SI)."""

    t: np.ndarray
    f_net: np.ndarray  # (n, 2) N, m a_com
    torque_net: np.ndarray  # (n,) N m, I phi_ddot
    f_surface: np.ndarray  # (n, 2) N, m (a - g_vec): the contact forces' sum
    body: BodyModel
    contact: np.ndarray  # (n,) 0 flight, 1 feet only, 2 feet and tail, 3 tail only

    def summary(self) -> dict[str, float]:
        """Peak values, in N, N m and in units of the body weight m g."""
        mg = self.body.mass * G
        fs = np.linalg.norm(self.f_surface, axis=1)
        fl = self.contact == 0
        return {
            "mass_kg": self.body.mass,
            "inertia_kg_m2": self.body.inertia,
            "peak_surface_force_N": float(fs.max()),
            "peak_surface_force_bw": float(fs.max() / mg),
            "peak_abs_torque_N_m": float(np.abs(self.torque_net).max()),
            "flight_surface_force_rms_bw": (float(np.sqrt(np.mean(fs[fl] ** 2)) / mg)
                                            if fl.any() else float("nan")),
        }

    def table(self) -> dict[str, np.ndarray]:
        return {"t_s": self.t, "Fx_net_N": self.f_net[:, 0], "Fy_net_N": self.f_net[:, 1],
                "torque_net_N_m": self.torque_net, "Fx_surface_N": self.f_surface[:, 0],
                "Fy_surface_N": self.f_surface[:, 1], "contact": self.contact}


def inverse_dynamics(jump: Jump, body: BodyModel | None = None) -> NetForces:
    """Net force and torque on the body from the Savitzky-Golay accelerations of ``jump``."""
    body = body or body_model(jump)
    acc = jump.a[:, :2]
    f_net = body.mass * acc
    f_surface = f_net - body.mass * np.array([0.0, -G])
    torque = body.inertia * jump.a[:, 2]
    foot, tail = jump.track.foot_contact, jump.track.tail_contact
    contact = np.where(foot & tail, 2, np.where(foot, 1, np.where(tail, 3, 0)))
    return NetForces(t=jump.t, f_net=f_net, torque_net=torque, f_surface=f_surface, body=body,
                     contact=contact.astype(int))
