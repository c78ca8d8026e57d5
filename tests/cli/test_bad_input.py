"""Bad specs and command lines, table-driven: each exits 2 with a message naming the field, and
leaves no run folder and no MLflow run behind. Specs are data: never evaluated."""

from __future__ import annotations

import pytest

from climbopt.cli import main

NOMINAL = "runs/nominal.toml"

# (id, spec file text or None for runs/nominal.toml, extra arguments, text the error must name)
CASES = [
    ("malformed-toml", "[task\njump_height = 0.05\n", [], "malformed TOML"),
    ("unknown-key", "[task]\njump_heigth = 0.05\n", [], "task.jump_heigth"),
    ("unknown-section", "[tsak]\njump_height = 0.05\n", [], "tsak"),
    ("wrong-type", '[task]\njump_height = "high"\n', [], "task.jump_height"),
    ("nan", None, ["--set", "task.jump_height=nan"], "task.jump_height"),
    ("infinite", None, ["--set", "task.stride_time=inf"], "task.stride_time"),
    ("negative-height", None, ["--set", "task.jump_height=-0.066"], "task.jump_height"),
    ("zero-time", None, ["--set", "task.stride_time=0"], "task.stride_time"),
    ("zero-mass", None, ["--set", "morphology.params.m_body=0"], "morphology.params.m_body"),
    ("negative-length", None, ["--set", "morphology.params.l_tail=-0.04"],
     "morphology.params.l_tail"),
    ("absurd-segments", None, ["--set", "phases.segments=100000"], "phases.segments"),
    ("unknown-morphology", None, ["--set", "morphology.name=snake"], "morphology.name"),
    ("unknown-backend", None, ["--set", "backend.name=gurobi"], "backend.name"),
    ("unsupported-pair",
     '[transcription]\nname = "multiple_shooting"\nintegrator = "casadi"\n'
     '[backend]\nname = "pyomo"\n', [], "backend.name"),
    ("code-is-not-evaluated", '[experiment]\nname = "x"\n[task]\njump_height = '
     '"__import__(\'os\').system(\'touch /tmp/pwned\')"\n', [], "task.jump_height"),
    ("blasfeo-without-fatrop", None, ["--set", "backend.blasfeo=avx2"], "backend.blasfeo"),
    ("unknown-blasfeo", None, ["--set", "backend.solver=fatrop", "--set", "backend.blasfeo=mkl"],
     "backend.blasfeo"),
    ("bad-override", None, ["--set", "task.jump_height"], "--set"),
    ("unknown-flag", None, ["--frobnicate"], "frobnicate"),
]


@pytest.fixture
def store(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    return tmp_path / "mlflow.db"


def _call(args):
    try:
        return main(args)
    except SystemExit as exc:  # argparse
        return exc.code


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_run_input_exits_2_and_leaves_nothing(case, tmp_path, store, capsys):
    _, text, extra, names = case
    spec = NOMINAL
    if text is not None:
        spec = tmp_path / "spec.toml"
        spec.write_text(text)
    out = tmp_path / "run"
    assert _call(["run", str(spec), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert names in err, err
    assert not out.exists()
    assert not store.exists()  # nothing touched the MLflow store


def test_output_path_that_is_a_file(tmp_path, store, capsys):
    f = tmp_path / "file"
    f.write_text("not a folder")
    assert _call(["run", NOMINAL, "--out", str(f)]) == 2
    assert "--out" in capsys.readouterr().err
    assert f.read_text() == "not a folder" and not store.exists()


@pytest.mark.parametrize("cmd", ["sweep", "report"])
def test_output_path_that_is_a_file_for_many_point_commands(cmd, tmp_path, store):
    f = tmp_path / "file"
    f.write_text("x")
    args = [cmd, "runs/jump_height.toml", "--out", str(f)] if cmd == "sweep" else [
        cmd, "--out", str(f)]
    assert _call(args) == 2
    assert f.read_text() == "x"


def test_solution_files_are_read_without_pickle(tmp_path):
    import numpy as np

    from climbopt.runs.solution import Solution

    np.savez(tmp_path / "solution.npz", schema_version=np.array(1),
             q=np.array([object()], dtype=object))
    (tmp_path / "summary.json").write_text("{}")
    with pytest.raises(ValueError, match="pickle"):
        Solution.load(tmp_path)
