"""Bad specs and command lines, table-driven: each exits 2 with a message naming the field, and
leaves no run folder and no MLflow run behind. Specs are data: never evaluated."""

from __future__ import annotations

import pytest

from climbopt.cli import main

pytestmark = pytest.mark.faults  # the fault suite (.ci/run also runs its slow part)

NOMINAL = "runs/paper/nominal.toml"

# (id, spec file text or None for NOMINAL, extra arguments, text the error must name)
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
    # IPOPT options, checked against IPOPT's own list (and nlpsol's, fatrop's)
    ("ipopt-unknown-option", None, ["--set", "backend.options.bogus_option=1"],
     "backend.options.bogus_option"),
    ("ipopt-negative-max-iter", None, ["--set", "backend.options.max_iter=-5"],
     "backend.options.max_iter"),
    ("ipopt-max-iter-text", None, ["--set", 'backend.options.max_iter="many"'],
     "backend.options.max_iter"),
    ("ipopt-max-iter-fraction", None, ["--set", "backend.options.max_iter=2.5"],
     "backend.options.max_iter"),
    ("ipopt-tol-zero", None, ["--set", "backend.options.tol=0"], "backend.options.tol"),
    ("ipopt-unknown-value", None, ["--set", 'backend.options.mu_strategy="fast"'],
     "backend.options.mu_strategy"),
    ("ipopt-string-as-number", None, ["--set", "backend.options.linear_solver=3"],
     "backend.options.linear_solver"),
    ("ipopt-dotted-unknown", '[backend]\noptions = { "ipopt.bogus" = 1 }\n', [],
     "backend.options.ipopt.bogus"),
    ("nlpsol-unknown", '[backend]\noptions = { "nosuch.key" = 1 }\n', [],
     "backend.options.nosuch.key"),
    ("nlpsol-wrong-type", '[backend]\noptions = { "print_time.x" = 1 }\n', [],
     "backend.options.print_time.x"),
    ("fatrop-unknown", None, ["--set", 'backend.solver="fatrop"', "--set",
                              "backend.options.fatrop.bogus=1"], "backend.options.fatrop.bogus"),
    ("fatrop-typo", None, ["--set", 'backend.solver="fatrop"', "--set",
                           "backend.options.max_itr=3"], "backend.options.max_itr"),
    ("fatrop-tol-text", None, ["--set", 'backend.solver="fatrop"', "--set",
                               'backend.options.tol="small"'], "backend.options.tol"),
    # fatrop's stages cannot hold a bound on the node that ends a piece under that piece's torque
    ("fatrop-piece-ends", None, ["--set", "backend.solver=fatrop"], "limits.piece_ends"),
    # experiment names: a folder under runs/out and an MLflow experiment
    ("name-up", None, ["--set", 'experiment.name="../../../x"'], "experiment.name"),
    ("name-absolute", None, ["--set", 'experiment.name="/tmp/x"'], "experiment.name"),
    ("name-empty", None, ["--set", 'experiment.name=""'], "experiment.name"),
    ("name-blank", None, ["--set", 'experiment.name="   "'], "experiment.name"),
    ("name-nul", '[experiment]\nname = "a\\u0000b"\n', [], "experiment.name"),
    ("name-long", None, ["--set", f'experiment.name="{"x" * 300}"'], "experiment.name"),
    ("name-separator", None, ["--set", 'experiment.name="a/b"'], "experiment.name"),
    ("name-backslash", None, ["--set", 'experiment.name="a\\\\b"'], "experiment.name"),
    ("name-dotdot", None, ["--set", 'experiment.name="a..b"'], "experiment.name"),
    ("name-dot", None, ["--set", 'experiment.name="."'], "experiment.name"),
    ("name-hidden", None, ["--set", 'experiment.name=".x"'], "experiment.name"),
    ("name-newline", '[experiment]\nname = "a\\nb"\n', [], "experiment.name"),
    ("name-quote", None, ["--set", "experiment.name=\"it's\""], "experiment.name"),
    ("name-not-a-string", None, ["--set", "experiment.name=3"], "experiment.name"),
    ("unknown-flag", None, ["--frobnicate"], "frobnicate"),
    # the paper's open assumptions (docs/paper.md)
    ("power-at", None, ['--set', 'limits.power_at="shaft"'], "limits.power_at"),
    ("power-bound", None, ['--set', 'limits.power_bound="net"'], "limits.power_bound"),
    ("friction-negative", None, ["--set", "limits.friction={foot=-1}"], "limits.friction.foot"),
    ("friction-sliding-point", None, ["--set", "limits.friction={tail_tip=0.5}"],
     "limits.friction.tail_tip"),
    ("damped-unknown-joint", None, ['--set', 'morphology.damped=["alpha_Z"]'],
     "morphology.damped[0]"),
    ("pose-out-of-range", None, ["--set", "morphology.pose.body_x=0.05"],
     "morphology.pose.body_x"),
    ("pose-pitch-range", None, ["--set", "morphology.pose.pitch=-1"], "morphology.pose.pitch"),
    ("pose-unknown", None, ["--set", "morphology.pose.heel=0.01"], "morphology.pose.heel"),
    ("pose-out-of-reach", '[morphology]\npose = { body_x = 0.02, foot_below = 0.02 }\n', [],
     "morphology.pose"),
    ("liftoff", None, ['--set', 'phases.liftoff="early"'], "phases.liftoff"),
    ("work-counting", None, ['--set', 'objective.work="net"'], "objective.work"),
    ("force-min-nan", None, ["--set", "limits.force_min={ tail_x = nan }"],
     "limits.force_min.tail_x: must be finite"),
    ("pose-nan", None, ["--set", "morphology.pose=[nan, 0, 0, 0, 0]"], "morphology.pose[0]"),
    ("degree-zero", None, ["--set", "transcription.degree=0"],
     "transcription.degree: must be >= 1; got 0"),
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


SWEEP = '[experiment]\nname = "bad"\n[phases]\nsegments = 3\n[sweep]\n'


@pytest.mark.parametrize("text,names", [
    ('"task.jump_height" = { start = 0.03, stop = 0.05, step = 0.01, extra = ["a"] }\n',
     "sweep.task.jump_height.extra"),
    ('metric = "speed"\n"task.jump_height" = [0.03, 0.04]\n', "sweep.metric")],
    ids=["extra-not-a-number", "unknown-metric"])
def test_bad_sweep_exits_2_and_leaves_nothing(text, names, tmp_path, store, capsys):
    spec = tmp_path / "sweep.toml"
    spec.write_text(SWEEP + text)
    out = tmp_path / "sweep"
    assert _call(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert names in err and "Traceback" not in err, err
    assert not out.exists() and not store.exists()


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


# -- warm-start folders: checked before anything is built ------------------------------------
@pytest.fixture(scope="module")
def good_solution(tmp_path_factory):
    """The arrays and summary of one small solved run (the base of every bad folder)."""
    import numpy as np

    from climbopt.problem.resolve import load_spec
    from climbopt.runs.problem import Problem
    from climbopt.testing.fixtures import PAPER_SETS

    small = ["phases.segments=3", "task.jump_height=0.04", "task.stride_time=0.14", *PAPER_SETS]
    sol = Problem(load_spec(NOMINAL, small)).solve({"print_level": 0})
    folder = tmp_path_factory.mktemp("good")
    sol.save(folder)
    with np.load(folder / "solution.npz", allow_pickle=False) as z:
        return {k: z[k] for k in z.files}, folder


def _bad_folder(kind, arrays, folder, tmp_path):
    import shutil

    import numpy as np

    bad = tmp_path / f"warm-{kind}"
    shutil.copytree(folder, bad)
    npz = bad / "solution.npz"
    a = dict(arrays)
    if kind == "truncated":
        npz.write_bytes(npz.read_bytes()[:200])
    elif kind == "empty":
        npz.write_bytes(b"")
    elif kind == "text":
        npz.write_text("not a solution\n")
    elif kind == "no-arrays":
        np.savez(npz)
    elif kind == "object-array":
        a["q"] = np.array([object(), object()], dtype=object)
        np.savez(npz, **a)
    elif kind == "schema-version":
        a["schema_version"] = np.array(2)
        np.savez(npz, **a)
    elif kind == "no-schema-version":
        del a["schema_version"]
        np.savez(npz, **a)
    elif kind == "missing-array":
        del a["tau"]
        np.savez(npz, **a)
    elif kind == "nan":
        a["q"] = a["q"] * np.nan
        np.savez(npz, **a)
    elif kind == "shape":
        a["q"] = a["q"][:, :2]
        np.savez(npz, **a)
    elif kind == "phase-index":
        a["phase"] = a["phase"] + 7
        np.savez(npz, **a)
    elif kind == "other-morphology":
        a["coordinates"] = np.array([f"{c}_other" for c in a["coordinates"]])
        np.savez(npz, **a)
    elif kind == "other-actuators":
        a["actuated"] = a["actuated"][::-1].copy()
        np.savez(npz, **a)
    elif kind == "other-phases":
        a["phase_names"] = np.array(["hop"] * len(a["phase_names"]))
        np.savez(npz, **a)
    elif kind == "summary-garbage":
        (bad / "summary.json").write_text("{not json")
    elif kind == "summary-not-object":
        (bad / "summary.json").write_text("[1, 2]")
    elif kind == "summary-binary":
        (bad / "summary.json").write_bytes(b"\xff\xfe\x00")
    return bad


WARM = ["truncated", "empty", "text", "no-arrays", "object-array", "schema-version",
        "no-schema-version", "missing-array", "nan", "shape", "phase-index",
        "other-morphology", "other-actuators", "other-phases", "summary-garbage",
        "summary-not-object", "summary-binary"]


@pytest.mark.parametrize("kind", WARM)
def test_bad_warm_start_folder_exits_2_and_leaves_nothing(kind, good_solution, tmp_path,
                                                          store, capsys):
    arrays, folder = good_solution
    bad = _bad_folder(kind, arrays, folder, tmp_path)
    out = tmp_path / "run"
    code = _call(["run", NOMINAL, "--set", "phases.segments=3", "--set",
                  "task.jump_height=0.04", "--set", "task.stride_time=0.14", "--set",
                  f'initial_guess.from="{bad}"', "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "initial_guess.from" in err and "Traceback" not in err, err
    assert not out.exists() and not store.exists()


def test_good_warm_start_folder_is_accepted(good_solution):
    from climbopt.problem.resolve import load_spec

    _, folder = good_solution
    load_spec(NOMINAL, ["phases.segments=3", f'initial_guess.from="{folder}"'])
