"""``climbopt scale`` on a small task: under dynamic similarity the scaled problem is the same
problem in other units (CoT invariant, stride time ~ s^0.5); under a muscle law it is not; the
files, the birds beside the model, and --resume."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from climbopt.cli import main

ROOT = Path(__file__).resolve().parents[2]
SMALL = ['accuracy.mesh="paper"', 'initial_guess.strategy="default"', "phases.segments=3",
         "task.jump_height=0.04", "task.stride_time=0.14", "backend.options.print_level=0",
         "backend.options.tol=1e-10"]


def _study(tmp_path: Path, law: str) -> Path:
    f = tmp_path / f"{law}.toml"
    ref = ROOT / "runs" / "paper" / "nominal.toml"
    f.write_text(f'version = 1\nspec = "{ref}"\nlaw = "{law}"\n'
                 f"set = {json.dumps(SMALL)}\nstride_time_range = [0.8, 1.25]\n"
                 "[species]\nsmall = 0.0091\nbig = 0.0728\n")
    return f


def _rows(out: Path) -> dict[str, dict[str, str]]:
    with open(out / "scaling.csv", newline="") as fh:
        return {r["species"]: r for r in csv.DictReader(fh)}


def test_dynamic_similarity_leaves_the_cot_invariant(tmp_path):
    out = tmp_path / "dyn"
    assert main(["scale", str(_study(tmp_path, "dynamic")), "--out", str(out),
                 "--no-track", "--jobs", "1"]) == 0
    r = _rows(out)
    assert r["small"]["status"] == r["big"]["status"] == "optimal"
    assert float(r["big"]["scale"]) == pytest.approx(2.0)
    assert float(r["big"]["cot"]) == pytest.approx(float(r["small"]["cot"]), rel=1e-8)
    assert float(r["big"]["stride_time"]) / float(r["small"]["stride_time"]) == pytest.approx(
        math.sqrt(2.0), rel=1e-6)
    assert float(r["big"]["jump_height"]) == pytest.approx(0.08)
    assert (out / "scaling.png").stat().st_size > 0
    # --resume: every size ended with a status, nothing is solved again
    mtimes = {p: p.stat().st_mtime for p in out.glob("point-*/summary.json")}
    assert main(["scale", str(_study(tmp_path, "dynamic")), "--out", str(out),
                 "--no-track", "--jobs", "1", "--resume"]) == 0
    assert {p: p.stat().st_mtime for p in out.glob("point-*/summary.json")} == mtimes


def test_a_muscle_law_changes_the_cot_and_the_birds_are_plotted(tmp_path):
    birds = tmp_path / "jumps.csv"
    birds.write_text("track,species,synthetic,mass_kg,mean_velocity_m_s\n"
                     "a,Brown creeper,1,0.0075,0.3\n")
    out = tmp_path / "hill"
    assert main(["scale", str(_study(tmp_path, "dynamic")), "--law", "muscle_stress",
                 "--out", str(out), "--no-track", "--jobs", "1", "--birds", str(birds)]) == 0
    r = _rows(out)
    assert r["small"]["status"] == "optimal"
    # torque ~ s^3 and power ~ s^2, weaker than dynamic similarity's s^4 and s^3.5
    assert float(r["big"]["power_max"]) == pytest.approx(0.5 * 4.0)
    assert float(r["big"]["torque_max"]) == pytest.approx(0.23 * 8.0)
    if r["big"]["status"] == "optimal":
        assert abs(float(r["big"]["cot"]) / float(r["small"]["cot"]) - 1) > 1e-3


def test_bad_input_writes_nothing(tmp_path):
    out = tmp_path / "bad"
    assert main(["scale", str(_study(tmp_path, "dynamic")), "--out", str(out), "--no-track",
                 "--birds", str(tmp_path / "missing.csv")]) == 2
    assert not out.exists()
