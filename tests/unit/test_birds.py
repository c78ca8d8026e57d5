"""Bird kinematics (climbopt.birds): synthetic tracks with known answers, the track format's
validation and the video stabilisation on a synthetic drift (``climbopt birds`` end to end:
tests/cli/test_birds_cli.py)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from synthetic_birds import drift_frames as _drift_frames
from synthetic_birds import gait as _gait
from synthetic_birds import track as _track

from climbopt.birds.dataset import REPORTED, TABLE_I, G, species_info
from climbopt.birds.forces import body_model, inverse_dynamics
from climbopt.birds.kinematics import analyse, average_gait, ballistic_limit
from climbopt.birds.tracks import convert_two_point, load_track, load_tracks, write_track
from climbopt.errors import SpecError


def test_table_i_and_aggregates():
    assert len(TABLE_I) == 8  # 8 individual birds
    numbered = []
    for r in TABLE_I:
        a, _, b = r.numbers.partition("-")
        numbered += list(range(int(a), int(b or a) + 1))
    assert numbered == list(range(1, 14))  # 13 jumps by the numbering column
    assert sum(r.n_jumps for r in TABLE_I) == 14  # as printed (row 6 says 2): documented
    assert species_info("pileated-woodpecker").length_m == (0.40, 0.49)
    assert species_info("treecreeper").mass_kg == (0.009, 0.009)
    assert species_info("Dodo") is None
    assert REPORTED["flight_start_fraction_mean"] == 0.52
    assert REPORTED["flight_end_fraction_mean"] == 0.81


def test_pixel_scale_round_trips_to_metres(tmp_path):
    # 200 px bill tip to tail tip, 0.18-0.22 m: 1 mm per px nominal; trunk on the right
    n = 11
    y_px = 700.0 - np.linspace(0, 100, n)  # 100 px up the image (y down)
    x_px = 500.0 + np.linspace(0, 10, n)  # 10 px to the right: towards a right-hand trunk
    phi = np.full(n, -80.0)  # long axis 10 deg clockwise from head-up: towards the trunk
    p = write_track(tmp_path / "r.csv", np.arange(n) + 7, x_px, y_px, phi, np.ones(n, int),
                    np.ones(n, int), {"species": "Spotted woodpecker", "fps": 50.0,
                                      "length_px": 200.0, "length_m": [0.18, 0.22],
                                      "trunk_side": "right"})
    j = analyse(load_track(p))
    assert j.scale == pytest.approx(1e-3)
    assert j.dy == pytest.approx(0.100, rel=1e-9)
    assert (j.dy_min, j.dy_max) == (pytest.approx(0.090), pytest.approx(0.110))
    assert j.x[-1] == pytest.approx(-0.010, rel=1e-9)  # towards the trunk is -x
    assert np.degrees(j.phi) == pytest.approx(np.full(n, 10.0))
    assert j.dt == pytest.approx(10 / 50.0) and j.dt_err == pytest.approx(0.02)
    # mirrored: trunk on the left, the same motion reads as away from it
    meta = json.loads(p.with_suffix(".json").read_text())
    p.with_suffix(".json").write_text(json.dumps({**meta, "trunk_side": "left"}))
    jl = analyse(load_track(p))
    assert jl.x[-1] == pytest.approx(0.010) and np.degrees(jl.phi[0]) == pytest.approx(-10.0)


def test_ballistic_parabola_net_force_and_limit(tmp_path):
    dt, fps = 0.2, 200.0
    t = np.arange(int(dt * fps) + 1) / fps
    y = G * dt * t - 0.5 * G * t ** 2  # from v0 = g dt to rest at the apex: eq. 1-2
    p = _track(tmp_path, "ballistic", y, fps=fps, length_px=300.0, length_m=(0.22, 0.23),
               first_frame=40)
    j = analyse(load_track(p))
    assert j.dt == pytest.approx(dt)
    assert j.limit == pytest.approx(0.5 * G * dt ** 2)
    assert j.dy / j.limit == pytest.approx(1.0, abs=1e-6)
    assert j.under_limit
    f = inverse_dynamics(j)
    m = body_model(j).mass
    assert m == pytest.approx(0.080)  # Table I mid-range, 70-90 g
    np.testing.assert_allclose(f.f_net[:, 1], -m * G, rtol=1e-4)
    np.testing.assert_allclose(f.f_net[:, 0], 0.0, atol=1e-6)
    np.testing.assert_allclose(f.f_surface, 0.0, atol=1e-4 * m * G)
    np.testing.assert_allclose(f.torque_net, 0.0, atol=1e-12)
    # a slower jump of the same height is under the limit, a faster one over it
    assert not analyse(load_track(_track(tmp_path, "fast", y, fps=fps * 1.1))).under_limit
    assert ballistic_limit(0.14) == pytest.approx(0.0961, abs=1e-4)  # docs/paper.md: 96.1 mm


def test_shifted_scaled_copies_average_back_to_the_gait(tmp_path):
    copies = [  # fps, frames, dy, length_px, trunk side, first frame
        (400.0, 121, 0.08, 300.0, "left", 0), (30.0, 97, 0.40, 90.0, "right", 1234),
        (80.0, 150, 0.066, 150.0, "left", 17), (50.0, 64, 0.02, 400.0, "right", 5)]
    paths = []
    for i, (fps, n, dy, lpx, side, f0) in enumerate(copies):
        u = np.linspace(0, 1, n)
        x, y, ph = _gait(u)
        foot = np.where((u >= 0.5) & (u < 0.8), 0, 1)
        paths.append(_track(tmp_path, f"copy{i}", dy * y, dy * x, ph, fps=fps, length_px=lpx,
                            side=side, first_frame=f0, foot=foot))
    jumps = [analyse(t) for t in load_tracks(paths)]
    assert [j.dy for j in jumps] == pytest.approx([c[2] for c in copies], rel=1e-6)
    g = average_gait(jumps, n=51)
    x, y, ph = _gait(g.t_rel)
    np.testing.assert_allclose(g.mean["x_n"], x, atol=2e-3)
    np.testing.assert_allclose(g.mean["y_n"], y, atol=2e-3)
    np.testing.assert_allclose(g.mean["phi_deg"], ph, atol=0.05)
    assert g.std["y_n"].max() < 2e-3 and g.peak_pitch_deg == pytest.approx(15.0, abs=0.05)
    assert g.flight_start == pytest.approx(0.5, abs=0.02)
    assert g.flight_end == pytest.approx(0.8, abs=0.02)


@pytest.mark.parametrize("case, field", [
    ("no_sidecar", "n.json"), ("missing_column", "phi_deg"), ("not_numeric", "y_px"),
    ("fps", "fps"), ("species", "species"), ("contact", "foot_contact"),
    ("trunk_side", "trunk_side"), ("length_m", "length_m"), ("frames", "frame")])
def test_bad_track_names_file_and_field(tmp_path, case, field):
    p = _track(tmp_path, "n", np.linspace(0, 0.05, 8))
    meta = json.loads(p.with_suffix(".json").read_text())
    rows = list(csv.reader(p.open()))
    if case == "no_sidecar":
        p.with_suffix(".json").unlink()
    elif case in ("fps", "species", "trunk_side", "length_m"):
        bad = {"fps": 0, "species": "Dodo", "trunk_side": "up", "length_m": [0.3, 0.2]}
        p.with_suffix(".json").write_text(json.dumps({**meta, case: bad[case]}))
    else:
        if case == "missing_column":
            rows = [r[:3] + r[4:] for r in rows]
        elif case == "not_numeric":
            rows[3][2] = "n/a"
        elif case == "contact":
            rows[2][4] = "2"
        elif case == "frames":
            rows[3][0] = rows[2][0]
        with p.open("w", newline="") as fh:
            csv.writer(fh).writerows(rows)
    with pytest.raises(SpecError) as e:
        load_track(p)
    assert "n." in str(e.value) and field in e.value.field


def test_gaps_are_filled_and_converter(tmp_path):
    p = _track(tmp_path, "g", np.linspace(0, 0.05, 9))
    rows = list(csv.reader(p.open()))
    with p.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows[:4] + rows[5:])  # frame 3 missing
    t = load_track(p)
    assert t.n_filled == 1 and list(t.frame) == list(range(9))
    assert analyse(t).dy == pytest.approx(0.05)
    # a DLTdv-style two-point export (y up from the image bottom, height 480 px)
    src = tmp_path / "xypts.csv"
    with src.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["pt1_cam1_X", "pt1_cam1_Y", "pt2_cam1_X", "pt2_cam1_Y"])
        for k in range(8):  # head 40 px above the tail end, both rising 5 px a frame
            w.writerow([100, 240 + 5 * k, 100, 200 + 5 * k] if k != 2 else ["NaN"] * 4)
    out = convert_two_point(src, tmp_path / "conv.csv", {
        "species": "Brown creeper", "fps": 50, "length_px": 60, "trunk_side": "left"},
        image_height_px=480, foot_airborne=(4, 6))
    j = analyse(load_track(out))
    assert j.track.n_filled == 1 and list(j.track.foot_contact) == [1, 1, 1, 0, 0, 1, 1, 1]
    assert j.dy == pytest.approx(35 * 0.13 / 60) and np.degrees(j.phi) == pytest.approx(0.0)


def test_stabilise_recovers_known_drift(tmp_path):
    import cv2

    from climbopt.birds.stabilise import estimate_transforms, stabilise_video

    frames, maps = _drift_frames()
    grid = np.array([[x, y, 1.0] for x in (8, 32, 56) for y in (8, 32, 56)]).T
    errs = [np.abs(m @ grid - e @ grid).max()
            for (_, m), e in zip(estimate_transforms(frames, roi=(0, 0, 40, 64)), maps)]
    assert len(errs) == 30 and max(errs) < 0.6  # against 10.3 px of drift by frame 29
    src = tmp_path / "drift.avi"
    w = cv2.VideoWriter(str(src), cv2.VideoWriter_fourcc(*"MJPG"), 30, (64, 64))
    assert w.isOpened()
    for f in frames:
        w.write(f)
    w.release()
    info = stabilise_video(src, tmp_path / "stab.mp4", roi=(0, 0, 40, 64))
    assert info["n_frames"] == 30 and info["max_shift_px"] == pytest.approx(11.5, abs=1.5)
    cap = cv2.VideoCapture(str(tmp_path / "stab.mp4"))
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        out.append(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY).astype(float))
    assert len(out) == 30 and out[0].shape == (64, 64)
    g = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY).astype(float) for f in frames]
    raw = np.abs(g[-1] - g[0])[16:48, 4:36].mean()
    fixed = np.abs(out[-1] - out[0])[16:48, 4:36].mean()
    assert fixed < 0.3 * raw
    assert (tmp_path / "stab_transforms.csv").read_text().count("\n") == 31
