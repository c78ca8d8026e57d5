"""For the person at the keyboard: why a run is not optimal, progress, the multistart table,
``validate`` as TOML, ``export`` and ``animate``, compare without an installed backend. All on
the small fixture (3 segments per phase; each solve well under a second)."""

from __future__ import annotations

import csv
import json
import tomllib

import numpy as np
import pytest

from climbopt.cli import main
from climbopt.testing.fixtures import PAPER_SETS, cli_sets

NOMINAL = "runs/paper/nominal.toml"
SMALL = ["--set", "phases.segments=3", "--set", "task.jump_height=0.04",
         "--set", "task.stride_time=0.14", *cli_sets(PAPER_SETS)]


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("keyboard") / "run"
    assert main(["run", NOMINAL, "--no-track", "--out", str(out), *SMALL]) == 0
    return out


def test_progress_line_and_quiet(tmp_path, capsys):
    assert main(["run", NOMINAL, "--no-track", "--no-figures", "--out", str(tmp_path / "a"),
                 *SMALL]) == 0
    err = capsys.readouterr().err
    assert "iteration" in err and "objective" in err and "infeasibility" in err
    assert main(["run", NOMINAL, "--no-track", "--no-figures", "--quiet",
                 "--out", str(tmp_path / "b"), *SMALL]) == 0
    assert "iteration" not in capsys.readouterr().err


@pytest.mark.parametrize("backend", ["casadi", "pyomo"])
def test_verbose_prints_ipopt(tmp_path, capfd, backend):
    assert main(["run", NOMINAL, "--no-track", "--no-figures", "--verbose",
                 "--out", str(tmp_path / "v"), *SMALL, "--set", f"backend.name={backend}"]) == 0
    out = capfd.readouterr().out
    assert "iter    objective" in out and "EXIT: Optimal Solution Found" in out


def test_infeasible_says_why(tmp_path, capsys):
    code = main(["run", NOMINAL, "--no-track", "--no-figures", "--quiet",
                 "--out", str(tmp_path / "x"), *SMALL, "--set", "task.jump_height=0.12"])
    assert code == 3
    out = capsys.readouterr().out
    assert "why           Infeasible_Problem_Detected" in out


def test_failure_names_its_traceback(tmp_path, capsys):
    from climbopt.console import print_summary as _print_summary

    folder = tmp_path / "f"
    folder.mkdir()
    (folder / "traceback.txt").write_text("Traceback ...")
    _print_summary({"status": "failed", "return_status": "", "message":
                    "ValueError: boom"}, folder)
    out = capsys.readouterr().out
    assert "why           ValueError: boom" in out
    assert f"traceback     {folder / 'traceback.txt'}" in out


def test_validate_prints_toml_with_parameter_values(capsys):
    assert main(["validate", NOMINAL]) == 0
    d = tomllib.loads(capsys.readouterr().out)
    assert d["morphology"]["params"]["g"] == 9.81
    assert d["morphology"]["params"]["r"] == pytest.approx(1e-4)
    assert main(["validate", "runs/jump_height.toml"]) == 0
    d = tomllib.loads(capsys.readouterr().out)
    pts = d["sweep"]["points"]
    assert len(pts) == 16 and pts[0]["task.jump_height"] == pytest.approx(0.04)


def test_int_or_list_message(capsys):
    assert main(["validate", NOMINAL, "--set", "phases.segments=2.5"]) == 2
    assert "an integer or a list of integers" in capsys.readouterr().err


def test_morphology_without_g_names_the_plugin(tmp_path, capsys, monkeypatch):
    (tmp_path / "nog.py").write_text(
        "from climbopt import hookimpl\n"
        "from climbopt_plugins.morphologies.tail import Tail\n"
        "class NoG(Tail):\n"
        "    name = 'no-g'\n"
        "    params = {k: v for k, v in Tail.params.items() if k != 'g'}\n"
        "@hookimpl\n"
        "def climbopt_morphologies():\n"
        "    return [NoG]\n")
    from climbopt.plugin.registry import DIR_VARIABLE, reset_registry

    monkeypatch.setenv("CLIMBOPT_PLUGINS", "all")
    monkeypatch.setenv(DIR_VARIABLE, "")  # restored afterwards, with the registry
    try:
        code = main(["--plugins-dir", str(tmp_path), "validate", NOMINAL,
                     "--set", "morphology.name=no-g"])
    finally:
        monkeypatch.undo()
        reset_registry()
    err = capsys.readouterr().err
    assert code == 2
    assert "morphology plugin 'no-g'" in err and "'g'" in err


@pytest.mark.parametrize("fmt", ["csv", "json", "parquet"])
def test_export(small_run, tmp_path, fmt):
    out = tmp_path / f"t.{fmt}"
    assert main(["export", str(small_run), "--out", str(out)]) == 0
    n = len(np.load(small_run / "solution.npz")["t"])
    if fmt == "csv":
        rows = list(csv.reader(out.open()))
        assert rows[0][:4] == ["t (s)", "phase", "source", "q.x (m)"]
        assert "tau.alpha_A (N m)" in rows[0] and "foot.x (m)" in rows[0]
        assert len(rows) == n + 1
    elif fmt == "json":
        d = json.loads(out.read_text())
        units = {c["name"]: c["unit"] for c in d["columns"]}
        assert units["qd.alpha_A"] == "rad/s" and units["lam.tail_x"] == "N"
        assert len(d["data"]["t"]) == n
    else:
        pq = pytest.importorskip("pyarrow.parquet")
        tbl = pq.read_table(out)
        assert tbl.num_rows == n
        assert tbl.schema.field("q.y").metadata[b"unit"] == b"m"


def test_export_dense(small_run, tmp_path):
    out = tmp_path / "d.csv"
    assert main(["export", str(small_run), "--dense", "6", "--out", str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 6 * 9 and {r["source"] for r in rows} == {"resimulated"}
    t = [float(r["t (s)"]) for r in rows]
    assert t == sorted(t) and t[-1] == pytest.approx(0.14)


def test_export_not_a_run(tmp_path, capsys):
    assert main(["export", str(tmp_path)]) == 2
    assert "solution.npz" in capsys.readouterr().err


def test_animate_gif_and_mp4_without_ffmpeg(small_run, tmp_path, monkeypatch, capsys):
    out = tmp_path / "climb.gif"
    assert main(["animate", str(small_run), "--out", str(out), "--fps", "10",
                 "--slow", "5"]) == 0
    from PIL import Image

    with Image.open(out) as im:
        assert im.n_frames >= 5
    import shutil

    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert main(["animate", str(small_run), "--out", str(tmp_path / "c.mp4")]) == 2
    assert "ffmpeg" in capsys.readouterr().err
    assert not (tmp_path / "c.mp4").exists()


def test_compare_skips_a_backend_that_is_not_installed(tmp_path, monkeypatch, capsys):
    from climbopt_plugins.backends.pyomo_backend import INSTALL, PyomoBackend

    monkeypatch.setattr(PyomoBackend, "unavailable", classmethod(lambda cls, o=None: INSTALL))
    out = tmp_path / "cmp"
    code = main(["compare", NOMINAL, "--no-track", "--out", str(out),
                 "--transcriptions", "collocation", *SMALL])
    printed = capsys.readouterr().out
    assert code == 0
    assert "skipped       backend 'pyomo' is not installed" in printed
    assert "install       apt-get install" in printed
    for f in ("compare.csv", "cross_check.csv", "trajectories.png"):
        assert (out / f).is_file(), f
    rows = {r["backend"]: r for r in csv.DictReader((out / "compare.csv").open())}
    assert rows["pyomo"]["status"] == "skipped" and rows["pyomo"]["cot"] == ""
    x = list(csv.DictReader((out / "cross_check.csv").open()))
    assert x and x[0]["status"] == "not run"


def test_multistart_prints_the_per_guess_table(tmp_path, capsys):
    code = main(["run", NOMINAL, "--no-track", "--no-figures", "--quiet",
                 "--out", str(tmp_path / "ms"), "--multistart", "default,hold", *SMALL])
    out = capsys.readouterr().out
    assert code == 0
    assert "multistart" in out and "* best" in out
    lines = [ln for ln in out.splitlines() if ln.strip().startswith(("default", "hold"))]
    assert len(lines) == 2


def test_run_name_says_what_differs():
    from climbopt.runs.progress import run_name

    assert run_name("nominal", ["phases.segments=20"]) == "nominal: segments=20"
    assert run_name("nominal", []) == "nominal"


def test_tracked_run_is_named_by_its_overrides(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    from climbopt.tracking.store import client

    assert main(["run", NOMINAL, "--no-figures", "--quiet", "--out", str(tmp_path / "t"),
                 *SMALL]) == 0
    c = client(uri)
    runs = c.search_runs([c.get_experiment_by_name("nominal-printed").experiment_id])
    # named by the spec file's stem (runs/paper/nominal.toml), filed under its experiment
    assert runs[0].info.run_name == ("nominal: segments=3, jump_height=0.04, "
                                     "stride_time=0.14, mesh=paper, strategy=default")
    assert runs[0].data.tags["climbopt.folder"] == str(tmp_path / "t")


def test_closed_output_pipe_ends_quietly():
    """``climbopt validate SPEC | head -1``: the reader leaves early; no traceback."""
    import os
    import subprocess
    import sys

    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first line
    p = subprocess.run([sys.executable, "-m", "climbopt.cli", "validate", NOMINAL], stdout=w,
                       stderr=subprocess.PIPE, text=True, timeout=120)
    os.close(w)
    assert "Traceback" not in p.stderr and "Error" not in p.stderr, p.stderr
    assert p.returncode == 141
