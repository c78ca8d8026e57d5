"""From a track in pixels to the stride in SI units (paper Sec. II-A-2, II-A-5, III-A).

Coordinates (the model's, docs/paper.md): x is the distance gained away from the trunk, y points
up, both relative to the first frame, so the stride starts at (0, 0); phi is the pitch of the
body's long axis from the vertical, positive when the head turns towards the trunk
(counterclockwise with the trunk on the left, as the paper's Fig. 3 b3 and the model's phi).

Steps:
1. scale s = L / length_px (m/px) with L the mid-point of the bill-tip-to-tail range
   [L_min, L_max] (Table I); s_min and s_max carry the range as an uncertainty band;
2. jump height dy = y(end) - y(start), jump time dt = (frame_end - frame_start) / fps, with the
   uncertainties dy * [L_min, L_max] / L and +-1 frame (1 / fps) (Fig. 4's error bars);
   mean velocity dy / dt;
3. ballistic limit (eq. 1-2): from rest, the highest rise in dt is reached with v0 = g dt,
   y_max = g dt^2 / 2, so dy <= g dt^2 / 2 (a jump on the limit, to 1 ppm, counts as under);
4. normalisation (Sec. II-A-2): x / dy, y / dy against the relative time t / dt; phi relative
   to its first frame;
5. resampling to a common number of samples by linear interpolation, contacts by the previous
   frame's flag; mean and standard deviation over the jumps (Fig. 3);
6. velocities and accelerations by Savitzky-Golay differentiation (scipy.signal.savgol_filter,
   window ``window_s`` seconds rounded to an odd number of frames, at least ``order + 2``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter

from climbopt.birds.dataset import SEMI_AXES_PER_LENGTH, G
from climbopt.birds.tracks import Track
from climbopt.errors import SpecError

ON_LIMIT_RTOL = 1e-6


def ballistic_limit(dt: float | np.ndarray) -> float | np.ndarray:
    """Highest jump from rest in time dt (eq. 1-2): y_max = g dt^2 / 2 (m)."""
    return 0.5 * G * np.asarray(dt) ** 2


def scale_m_per_px(length_px: float, length_m: tuple[float, float]) -> tuple[float, float, float]:
    """(nominal, min, max) image scale in m/px from the bill-tip-to-tail length."""
    lo, hi = length_m
    return 0.5 * (lo + hi) / length_px, lo / length_px, hi / length_px


def to_wall_frame(track: Track, scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x (away from the trunk), y (up) in m relative to the first frame, and the pitch phi (rad)
    from the image's y-down pixel coordinates and long-axis angle."""
    side = 1.0 if track.trunk_side == "left" else -1.0
    x = side * (track.x_px - track.x_px[0]) * scale
    y = -(track.y_px - track.y_px[0]) * scale
    p = np.radians(track.phi_deg) * track.phi_sign  # clockwise on screen = math angle, y down
    theta = np.arctan2(-np.sin(p), side * np.cos(p))  # long axis in the wall frame, y up
    pitch = np.mod(theta, np.pi) - 0.5 * np.pi  # theta - pi/2, wrapped: the axis is undirected
    pitch = 0.5 * np.unwrap(2.0 * pitch)
    return x, y, pitch


def savgol_derivatives(v: np.ndarray, fps: float, window_s: float = 0.03,
                       order: int = 2) -> tuple[np.ndarray, np.ndarray, int]:
    """First and second time derivatives of a uniformly sampled series by Savitzky-Golay
    differentiation (local least-squares polynomials of degree ``order``; exact for polynomials
    up to that degree, edges included, ``mode="interp"``). Returns (d/dt, d2/dt2, window)."""
    n = len(v)
    w = max(int(round(window_s * fps)), order + 2)
    w += 1 - w % 2
    if w > n:
        w = n if n % 2 else n - 1
    if w <= order:
        raise SpecError("savgol", f"{n} frames are too few for a degree-{order} window")
    d1 = savgol_filter(v, w, order, deriv=1, delta=1.0 / fps, mode="interp")
    d2 = savgol_filter(v, w, order, deriv=2, delta=1.0 / fps, mode="interp")
    return d1, d2, w


def _first(mask: np.ndarray, start: int = 0) -> int | None:
    idx = np.flatnonzero(mask[start:])
    return int(idx[0]) + start if len(idx) else None


@dataclass
class Jump:
    """One stride in SI units with its aggregates (see the module docstring)."""

    track: Track
    t: np.ndarray  # s, from the first frame
    x: np.ndarray  # m, away from the trunk, relative to the start
    y: np.ndarray  # m, up, relative to the start
    phi: np.ndarray  # rad, pitch from vertical, + head towards the trunk
    v: np.ndarray  # (n, 3): x_dot, y_dot (m/s), phi_dot (rad/s)
    a: np.ndarray  # (n, 3): x_ddot, y_ddot (m/s^2), phi_ddot (rad/s^2)
    sg_window: int
    scale: float
    scale_min: float
    scale_max: float
    dy: float
    dt: float

    @property
    def name(self) -> str:
        return self.track.name

    @property
    def dy_min(self) -> float:
        return self.dy * self.scale_min / self.scale

    @property
    def dy_max(self) -> float:
        return self.dy * self.scale_max / self.scale

    @property
    def dt_err(self) -> float:
        return 1.0 / self.track.fps

    @property
    def mean_velocity(self) -> float:
        return self.dy / self.dt

    @property
    def limit(self) -> float:
        return float(ballistic_limit(self.dt))

    @property
    def under_limit(self) -> bool:
        return self.dy <= self.limit * (1.0 + ON_LIMIT_RTOL)

    @property
    def t_rel(self) -> np.ndarray:
        return self.t / self.dt

    @property
    def semi_axes_m(self) -> tuple[float, float]:
        """Body ellipse semi-axes (a <= b, m): the sidecar's, or the treecreeper's proportions."""
        if self.track.semi_axes_px is not None:
            a, b = self.track.semi_axes_px
            return a * self.scale, b * self.scale
        L = self.track.length_px * self.scale
        return SEMI_AXES_PER_LENGTH[0] * L, SEMI_AXES_PER_LENGTH[1] * L

    def fraction(self, which: str, event: str) -> float:
        """Relative time of the first frame without contact (``event="off"``) or of the first
        frame with contact again after it (``"on"``), for ``which`` = foot or tail; NaN if the
        stride has no such event."""
        c = getattr(self.track, f"{which}_contact")
        off = _first(c == 0)
        if off is None:
            return float("nan")
        if event == "off":
            return float(self.t_rel[off])
        on = _first(c == 1, off)
        return float("nan") if on is None else float(self.t_rel[on])

    @property
    def peak_pitch_deg(self) -> float:
        """Largest pitch towards the trunk relative to the first frame (deg)."""
        return float(np.degrees(np.max(self.phi - self.phi[0])))

    def normalised(self) -> dict[str, np.ndarray]:
        """Positions over dy and the pitch change (deg) against the relative time t / dt."""
        return {"t_rel": self.t_rel, "x_n": self.x / self.dy, "y_n": self.y / self.dy,
                "phi_deg": np.degrees(self.phi - self.phi[0])}

    def resampled(self, n: int = 101) -> dict[str, np.ndarray]:
        """The normalised stride on ``n`` evenly spaced relative times in [0, 1]: positions by
        linear interpolation, contacts by the previous frame's flag."""
        u = np.linspace(0.0, 1.0, n)
        d = self.normalised()
        out = {"t_rel": u}
        for k in ("x_n", "y_n", "phi_deg"):
            out[k] = np.interp(u, d["t_rel"], d[k])
        k = np.searchsorted(d["t_rel"], u + 1e-12, side="right") - 1
        k = np.clip(k, 0, len(d["t_rel"]) - 1)
        out["foot_contact"] = self.track.foot_contact[k].astype(float)
        out["tail_contact"] = self.track.tail_contact[k].astype(float)
        return out


def analyse(track: Track, window_s: float = 0.03, order: int = 2) -> Jump:
    """Scale a validated track to SI and derive the stride's aggregates and derivatives."""
    s, s_lo, s_hi = scale_m_per_px(track.length_px, track.length_m)
    x, y, phi = to_wall_frame(track, s)
    t = (track.frame - track.frame[0]) / track.fps
    dy = float(y[-1] - y[0])
    if dy <= 0:
        raise SpecError(f"{track.path}:y_px", f"the last frame is not above the first "
                        f"(dy = {dy:.4g} m; image y points down): not a climbing stride")
    pos = np.column_stack([x, y, phi])
    d = [savgol_derivatives(pos[:, i], track.fps, window_s, order) for i in range(3)]
    v = np.column_stack([di[0] for di in d])
    a = np.column_stack([di[1] for di in d])
    return Jump(track=track, t=t, x=x, y=y, phi=phi, v=v, a=a, sg_window=d[0][2], scale=s,
                scale_min=s_lo, scale_max=s_hi, dy=dy, dt=float(t[-1]))


@dataclass
class Gait:
    """The average gait over jumps on a common relative time (Fig. 3)."""

    t_rel: np.ndarray
    mean: dict[str, np.ndarray]
    std: dict[str, np.ndarray]
    n_jumps: int
    flight_start: float  # mean relative time of the feet leaving (NaN-ignoring)
    flight_end: float  # mean relative time of the feet touching down again
    tail_off: float  # mean relative time of the tail leaving

    @property
    def peak_pitch_deg(self) -> float:
        return float(np.max(self.mean["phi_deg"]))


def average_gait(jumps: list[Jump], n: int = 101) -> Gait:
    """Mean and standard deviation (ddof 0) of the resampled, normalised strides."""
    rs = [j.resampled(n) for j in jumps]
    keys = ("x_n", "y_n", "phi_deg", "foot_contact", "tail_contact")
    stack = {k: np.vstack([r[k] for r in rs]) for k in keys}

    def nanmean(vals):
        vals = [v for v in vals if np.isfinite(v)]
        return float(np.mean(vals)) if vals else float("nan")

    return Gait(t_rel=rs[0]["t_rel"], mean={k: s.mean(axis=0) for k, s in stack.items()},
                std={k: s.std(axis=0) for k, s in stack.items()}, n_jumps=len(jumps),
                flight_start=nanmean([j.fraction("foot", "off") for j in jumps]),
                flight_end=nanmean([j.fraction("foot", "on") for j in jumps]),
                tail_off=nanmean([j.fraction("tail", "off") for j in jumps]))
