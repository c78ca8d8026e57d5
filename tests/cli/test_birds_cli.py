"""``climbopt birds`` end to end on synthetic tracks and a synthetic drifting video, and bad input
that writes nothing (tests/unit/test_birds.py has the kinematics underneath)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from synthetic_birds import drift_frames as _drift_frames
from synthetic_birds import fake_run as _fake_run
from synthetic_birds import gait as _gait
from synthetic_birds import track as _track

from climbopt.birds.dataset import G


def test_cli_end_to_end(tmp_path, monkeypatch):
    from mlflow.tracking import MlflowClient

    from climbopt.cli import main

    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlflow.db")
    monkeypatch.chdir(tmp_path)
    dt = 0.2
    t = np.arange(41) / 200.0
    a = _track(tmp_path, "ballistic", G * dt * t - 0.5 * G * t ** 2, fps=200.0)
    u = np.linspace(0, 1, 31)
    x, y, ph = _gait(u)
    b = _track(tmp_path, "gait", 0.05 * y, 0.05 * x, ph, fps=100.0, side="right",
               foot=np.where((u >= 0.5) & (u < 0.8), 0, 1))
    import cv2

    video = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (64, 64))
    for f in _drift_frames(n=10)[0]:
        w.write(f)
    w.release()
    out = tmp_path / "out"
    rc = main(["birds", str(a), str(b), "--out", str(out), "--overlay",
               str(_fake_run(tmp_path / "run")), "--stabilise", str(video),
               "--roi", "0", "0", "40", "64"])
    assert rc == 0
    rows = list(csv.DictReader((out / "jumps.csv").open()))
    assert [r["track"] for r in rows] == ["ballistic", "gait"]
    need = ["track", "species", "jump_height_m", "jump_height_min_m", "jump_height_max_m",
            "jump_time_s", "mean_velocity_m_s", "ballistic_limit_m", "under_ballistic_limit"]
    assert all(k in rows[0] for k in need)
    assert float(rows[0]["jump_height_m"]) == pytest.approx(0.5 * G * dt ** 2, rel=1e-5)
    assert float(rows[0]["ballistic_limit_m"]) == pytest.approx(0.5 * G * dt ** 2, rel=1e-5)
    assert rows[0]["under_ballistic_limit"] == "1"
    assert float(rows[1]["mean_velocity_m_s"]) == pytest.approx(0.05 / 0.3, rel=1e-5)
    for f in ("gait.png", "jump_height_time.png", "net_forces.png", "overlay.png",
              "gait_average.csv", "summary.json", "stabilised.mp4",
              "tracks/ballistic_kinematics.csv", "tracks/gait_kinematics.csv"):
        assert (out / f).is_file(), f
    k = list(csv.DictReader((out / "tracks/ballistic_kinematics.csv").open()))
    assert float(k[5]["Fy_net_N"]) == pytest.approx(-0.08 * G, rel=1e-4)
    c = MlflowClient(tracking_uri=f"sqlite:///{tmp_path}/mlflow.db")
    runs = c.search_runs([c.get_experiment_by_name("birds").experiment_id])
    assert len(runs) == 1 and runs[0].data.metrics["jump_height_m.gait"] == pytest.approx(0.05)
    assert runs[0].data.metrics["all_under_ballistic_limit"] == 1.0


def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, monkeypatch, capsys):
    from climbopt.cli import main

    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlflow.db")
    good = _track(tmp_path, "good", np.linspace(0, 0.05, 8))
    bad = _track(tmp_path, "bad", np.linspace(0, 0.05, 8))
    bad.with_suffix(".json").write_text(json.dumps({"species": "Brown creeper", "fps": -30,
                                                    "length_px": 100, "trunk_side": "left"}))
    out = tmp_path / "out"
    assert main(["birds", str(good), str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "bad.json:fps" in err
    assert not out.exists() and not (tmp_path / "mlflow.db").exists()
    assert main(["birds", str(good), "--out", str(out), "--overlay", str(tmp_path)]) == 2
    assert not out.exists()
