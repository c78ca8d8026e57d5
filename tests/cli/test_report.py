"""The reproduction report end to end (slow: every variation and three sweeps, certified with
the paper's wall, tens of minutes on 2 cores). Run with ``pytest -m slow``."""

from __future__ import annotations

import csv

import pytest

from climbopt.cli import main


@pytest.mark.slow
def test_report_regenerates_figures_and_table(tmp_path, monkeypatch):
    """Certified runs with the paper's wall (kept out of the wall the nominal climb has no
    solution, docs/accuracy.md)."""
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    out = tmp_path / "report"
    assert main(["report", "--out", str(out), "--set", "limits.wall=contact_points"]) == 0
    page = (out / "report.md").read_text()
    assert "Table III" in page and "jump_height" in page
    for f in ("fig5_trajectory.png", "fig5_energy_work.png", "fig7_damping.png",
              "fig7_jump_height.png", "fig7_mesh.png", "table3.csv"):
        assert (out / f).is_file(), f
    with open(out / "table3.csv") as fh:
        rows = {r["variation"].split(" (")[0]: r for r in csv.DictReader(fh)}
    assert rows["tail, CoT"]["status"] == "optimal"
    assert rows["tail, CoT"]["certified"] == "True"
    tail40 = rows["tail, CoT, dy 40 mm, dt 0.14 s"]
    notail40 = rows["no tail, ankle D, dy 40 mm"]
    assert float(notail40["cot"]) > float(tail40["cot"])
    with open(out / "sweeps" / "jump_height" / "sweep.csv") as fh:
        jh = list(csv.DictReader(fh))
    assert {r["status"] for r in jh} <= {"optimal", "infeasible", "max_iterations"}
    assert any(r["status"] == "optimal" for r in jh)


def test_report_set_is_checked_before_anything_runs(tmp_path, capsys):
    """``climbopt report --set`` overrides every spec of the report (the paper's reading:
    ``--set accuracy.mesh=paper``); a bad value is bad input naming the field, nothing written."""
    out = tmp_path / "report"
    assert main(["report", "--out", str(out), "--no-track", "--set", "accuracy.mesh=bogus"]) == 2
    assert "accuracy.mesh" in capsys.readouterr().err
    assert not out.exists()
