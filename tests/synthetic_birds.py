"""Synthetic bird tracks and videos with known answers, shared by tests/unit/test_birds.py and
tests/cli/test_birds_cli.py (imported by name: pytest puts tests/, the folder of conftest.py,
on sys.path)."""

from __future__ import annotations

import numpy as np

from climbopt.birds.tracks import write_track


def track(folder, name, y_m, x_m=None, pitch_deg=None, fps=100.0, length_px=200.0,
          length_m=(0.2, 0.2), side="left", first_frame=0, foot=None, tail=None, **extra):
    """Write a track from wall-frame metres (y up, x away from the trunk) and pitch (deg, +
    head towards the trunk) into image pixels, y down, at the scale mean(length_m)/length_px."""
    n = len(y_m)
    x_m = np.zeros(n) if x_m is None else np.asarray(x_m)
    pitch = np.zeros(n) if pitch_deg is None else np.asarray(pitch_deg)
    s = 0.5 * (length_m[0] + length_m[1]) / length_px
    sgn = 1.0 if side == "left" else -1.0
    x_px = 500.0 + sgn * x_m / s
    y_px = 700.0 - np.asarray(y_m) / s
    # head up is -90 deg in y-down image angles; a pitch towards a left trunk turns it further
    # negative (counterclockwise on the screen), towards a right trunk less negative
    phi_img = -90.0 - sgn * pitch
    ones = np.ones(n, dtype=int)
    sidecar = {"species": "Spotted woodpecker", "fps": fps, "length_px": length_px,
               "length_m": list(length_m), "trunk_side": side, "synthetic": True, **extra}
    return write_track(folder / f"{name}.csv", np.arange(n) + first_frame, x_px, y_px, phi_img,
                       ones if foot is None else foot, ones if tail is None else tail, sidecar)


def gait(u):
    return (-0.15 * np.sin(np.pi * u) ** 2 * (1 - u), u ** 2 * (3 - 2 * u),
            15.0 * np.sin(np.pi * u) ** 3)


def drift_frames(n=30, size=64, seed=0):
    import cv2

    rng = np.random.default_rng(seed)
    big = size + 32
    base = cv2.GaussianBlur((rng.random((big, big)) * 255).astype(np.uint8), (0, 0), 1.5)
    base = cv2.normalize(base, None, 0, 255, cv2.NORM_MINMAX)
    frames, maps = [], []
    shift = np.array([[1, 0, -16], [0, 1, -16], [0, 0, 1.0]])
    for i in range(n):  # camera drift: 0.4, -0.25 px and 0.1 deg a frame
        a = cv2.getRotationMatrix2D((big / 2, big / 2), 0.1 * i, 1.0)
        a[:, 2] += (0.4 * i, -0.25 * i)
        f = cv2.cvtColor(cv2.warpAffine(base, a, (big, big), borderMode=cv2.BORDER_REFLECT),
                         cv2.COLOR_GRAY2BGR)[16:16 + size, 16:16 + size].copy()
        f[20 + i // 2:30 + i // 2, 44:54] = 255  # the "bird", outside the background region
        frames.append(f)
        full = shift @ np.vstack([a, [0, 0, 1]]) @ np.linalg.inv(shift)
        maps.append(np.linalg.inv(full)[:2])  # frame i -> first frame
    return frames, maps


def fake_run(folder):
    from climbopt.runs.solution import SCHEMA_VERSION, Solution

    t = np.linspace(0, 0.1375, 31)
    u = t / t[-1]
    q = np.zeros((31, 6))
    q[:, 0] = 0.015 - 0.002 * np.sin(np.pi * u)
    q[:, 1] = 0.066 * u ** 2 * (3 - 2 * u)
    q[:, 2] = 0.2 * np.sin(np.pi * u)
    Solution({"schema_version": np.array(SCHEMA_VERSION), "t": t, "q": q}, {
        "spec": {"task": {"jump_height": 0.066, "stride_time": 0.1375}},
        "phases": [{"name": "push", "contacts": ["foot_x"], "duration": 0.05},
                   {"name": "flight", "contacts": [], "duration": 0.05}]}).save(folder)
    return folder
