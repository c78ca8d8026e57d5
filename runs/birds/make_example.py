"""Write SYNTHETIC example tracks for ``climbopt birds`` (docs/birds.md).

    .venv/bin/python runs/birds/make_example.py        # writes runs/birds/synthetic_*.csv/.json
    climbopt birds runs/birds/*.csv --out runs/out/birds

These are not bird measurements. Each stride is built from a made-up profile that only has the
qualitative shape the paper describes (Sec. III-A): a push phase in which the body moves towards
the trunk, pitches head-to-trunk and accelerates up, the tail leaving before the feet; a
ballistic flight (y'' = -g, no horizontal force, constant pitch); a landing that brings the body
to rest. The species, frame rates and lengths are Table I's, so the scaling is realistic; the
jump heights, times and phase fractions are chosen, not observed. The sidecars say
``"synthetic": true``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from climbopt.birds.dataset import G
from climbopt.birds.tracks import write_track

HERE = Path(__file__).resolve().parent


def _ramp(s: np.ndarray) -> np.ndarray:
    """Smooth 0 -> 1 with zero slope at both ends: s - sin(2 pi s) / (2 pi)."""
    return s - np.sin(2 * np.pi * s) / (2 * np.pi)


def stride(t: np.ndarray, dy: float, dt: float, lift: float, land: float, dx: float,
           pitch_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x (away from the trunk), y (up) in m and pitch (rad) of a made-up stride: push on
    [0, lift dt], ballistic flight on [lift dt, land dt], landing on [land dt, dt]."""
    tp, tf, tl = lift * dt, (land - lift) * dt, (1 - land) * dt
    # push: y' rises smoothly 0 -> v1; flight: ballistic; landing: y' falls smoothly v2 -> 0
    v1 = (dy + G * tf ** 2 / 2 + G * tf * tl / 2) / (tp / 2 + tf + tl / 2)
    v2 = v1 - G * tf
    y1 = v1 * tp / 2
    y2 = y1 + v1 * tf - G * tf ** 2 / 2
    y = np.empty_like(t)
    x = np.empty_like(t)
    phi = np.empty_like(t)
    p = math.radians(pitch_deg)
    for i, ti in enumerate(t):
        if ti <= tp:
            s = ti / tp
            y[i] = v1 * tp * (s ** 2 / 2 + (np.cos(2 * np.pi * s) - 1) / (4 * np.pi ** 2))
            x[i], phi[i] = -dx * _ramp(s), p * _ramp(s)
        elif ti <= tp + tf:
            tau = ti - tp
            y[i], x[i], phi[i] = y1 + v1 * tau - G * tau ** 2 / 2, -dx, p
        else:
            s = min((ti - tp - tf) / tl, 1.0)
            y[i] = y2 + v2 * tl * (s - s ** 2 / 2 - (np.cos(2 * np.pi * s) - 1) / (4 * np.pi ** 2))
            x[i], phi[i] = -dx * (1 - _ramp(s)), p * (1 - _ramp(s))
    return x, y, phi


def to_pixels(x, y, phi, scale: float, trunk_side: str, origin=(320.0, 400.0)):
    """Wall-frame metres and pitch to image pixels (y down) and the long-axis angle (deg,
    positive clockwise on the screen) -- the inverse of kinematics.to_wall_frame."""
    side = 1.0 if trunk_side == "left" else -1.0
    theta = np.pi / 2 + phi
    phi_img = np.degrees(np.arctan2(-np.sin(theta), side * np.cos(theta)))
    return origin[0] + side * x / scale, origin[1] - y / scale, phi_img


EXAMPLES = [
    # name, species, fps, length range (Table I), length_px, trunk side, dy, dt, noise px
    ("synthetic_brown_creeper", "Brown creeper", 50.0, [0.12, 0.14], 260.0, "left",
     0.045, 0.20, 0.0),
    ("synthetic_spotted_woodpecker", "Spotted woodpecker", 400.0, [0.22, 0.23], 300.0, "right",
     0.090, 0.25, 0.2),
]


def main(folder: Path = HERE) -> list[Path]:
    rng = np.random.default_rng(1)
    paths = []
    for name, species, fps, length_m, length_px, side, dy, dt, noise in EXAMPLES:
        n = int(round(dt * fps))
        frames = np.arange(n + 1) + 100  # a clip starts anywhere in the video
        t = (frames - frames[0]) / fps
        x, y, phi = stride(t, dy, dt, lift=0.5, land=0.8, dx=0.12 * dy, pitch_deg=15.0)
        scale = 0.5 * sum(length_m) / length_px
        xp, yp, ph = to_pixels(x, y, phi, scale, side)
        xp, yp = xp + noise * rng.standard_normal(n + 1), yp + noise * rng.standard_normal(n + 1)
        foot = np.where((t >= 0.5 * dt - 1e-9) & (t < 0.8 * dt - 1e-9), 0, 1)
        tail = np.where((t >= 0.45 * dt - 1e-9) & (t < 0.8 * dt - 1e-9), 0, 1)
        semi = [round(0.06 * length_px, 1), round(0.13 * length_px, 1)]  # ellipse a, b (px)
        sidecar = {"species": species, "fps": fps, "length_px": length_px, "length_m": length_m,
                   "trunk_side": side, "semi_axes_px": semi,
                   "synthetic": True,
                   "note": "SYNTHETIC track from runs/birds/make_example.py, not a bird "
                           "measurement"}
        paths.append(write_track(folder / f"{name}.csv", frames, xp, yp, ph, foot, tail,
                                 sidecar))
    return paths


if __name__ == "__main__":
    for p in main():
        print(f"wrote {p} and {p.with_suffix('.json').name}")
