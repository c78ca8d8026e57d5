"""Block-structured derivatives and their compiled cache (casadi backend): the same Jacobian and
Hessian as CasADi's own on the expanded NLP, for every segment transcription; the same solve;
compiled and virtual-machine evaluations agree; the compiled files are found by a later run."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from climbopt.plugin.registry import registry
from climbopt.problem.resolve import load_spec, validate
from climbopt.problem.spec import apply_overrides, read_toml
from climbopt.runs.problem import Problem
from climbopt.studies.compare import pair_data
from climbopt.testing.fixtures import PAPER_SETS

NOMINAL = str(Path(__file__).resolve().parents[2] / "runs" / "paper" / "nominal.toml")
SMALL = ["phases.segments=3", "task.jump_height=0.04", "task.stride_time=0.14", *PAPER_SETS]
NAMES = {"grad_f": "nlp_grad_f", "jac_g": "nlp_jac_g", "hess_lag": "nlp_hess_l"}
SEGMENTWISE = [n for n in registry().names("transcription")
               if n in ("collocation", "multiple_shooting")]


def _nlp(overrides, transcription="collocation"):
    data = pair_data(apply_overrides(read_toml(NOMINAL), SMALL + overrides), transcription,
                     "casadi")
    pr = Problem(validate(data, Path(NOMINAL).parent))
    return pr, pr.backend.nlp()


def _compare(fns, ref, nx, ng, pval, seed=0):
    rng = np.random.default_rng(seed)
    X, LG = rng.normal(size=nx), rng.normal(size=ng)
    for k in ("grad_f", "jac_g"):
        for a, b in zip(fns[k](X, pval), ref[k](X, pval)):
            assert a.sparsity() == b.sparsity()
            np.testing.assert_allclose(np.asarray(ca.densify(a)), np.asarray(ca.densify(b)),
                                       rtol=1e-12, atol=1e-11)
    a, b = fns["hess_lag"](X, pval, 0.7, LG), ref["hess_lag"](X, pval, 0.7, LG)
    assert a.sparsity() == b.sparsity()
    np.testing.assert_allclose(np.asarray(ca.densify(a)), np.asarray(ca.densify(b)),
                               rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("transcription", SEGMENTWISE)
def test_block_derivatives_equal_expanded(transcription):
    from climbopt_plugins.backends import blocks

    pr, nlp = _nlp([], transcription)
    x, p, g, f = nlp.x, nlp.p, nlp.g, nlp.f
    gs = blocks.groups(x, p, g, blocks.row_blocks(pr.structure))
    assert sum(gr.rows.size for gr in gs) == g.numel()
    assert max(gr.members for gr in gs) >= 2  # the repeated segments were found
    fns = blocks.assemble(x, p, f, blocks.resolve(gs))
    s = ca.nlpsol("s", "ipopt", {"x": x, "p": p, "f": f, "g": g}, {"print_time": False})
    ref = {k: s.get_function(v) for k, v in NAMES.items()}
    _compare(fns, ref, x.numel(), g.numel(), nlp.pval)


def test_block_solve_matches_expanded():
    a = Problem(load_spec(NOMINAL, SMALL)).backend.solve({"print_level": 0})
    b = Problem(load_spec(NOMINAL, SMALL + ["backend.derivatives=expanded"])).backend.solve(
        {"print_level": 0})
    assert a.stats["derivatives"] == "blocks" and b.stats["derivatives"] == "expanded"
    assert a.status == b.status == "optimal"
    assert abs(a.objective - b.objective) < 1e-8 * abs(b.objective)
    np.testing.assert_allclose(a.x, b.x, atol=1e-6)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler on this machine")
def test_codegen_wait_then_found(tmp_path, monkeypatch):
    """wait: compiles the repeated blocks into the cache; the compiled functions give the
    virtual machine's values; a second problem loads them and solves to the same optimum."""
    from climbopt_plugins.backends import blocks, codegen

    monkeypatch.setenv("CLIMBOPT_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CLIMBOPT_CODEGEN", "wait")
    pr, nlp = _nlp([])
    x, p, g, f = nlp.x, nlp.p, nlp.g, nlp.f
    gs = blocks.groups(x, p, g, blocks.row_blocks(pr.structure))
    compiled, info = codegen.lower(gs, "wait")
    assert info["blocks_compiled"] == sum(gr.members >= 2 for gr in gs) > 0
    assert len(list((tmp_path / "codegen").glob("*.so"))) == info["blocks_compiled"]
    assert not list((tmp_path / "codegen").glob("*.lock"))
    assert not list((tmp_path / "codegen").glob("*.c"))
    vm = blocks.assemble(x, p, f, blocks.resolve(gs))
    _compare(blocks.assemble(x, p, f, compiled), vm, x.numel(), g.numel(), nlp.pval, seed=1)
    r_vm = Problem(load_spec(NOMINAL, SMALL + ["backend.codegen=off"])).backend.solve(
        {"print_level": 0})
    monkeypatch.setenv("CLIMBOPT_CODEGEN", "background")  # found: nothing to start
    r_cc = Problem(load_spec(NOMINAL, SMALL)).backend.solve({"print_level": 0})
    assert r_cc.stats["blocks_compiled"] == info["blocks_compiled"]
    assert r_cc.stats["compiling"] == 0
    assert r_cc.iterations == r_vm.iterations
    assert abs(r_cc.objective - r_vm.objective) < 1e-9 * abs(r_vm.objective)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler on this machine")
def test_codegen_background_does_not_wait(tmp_path, monkeypatch):
    """background: the solve uses the virtual machine at once, the compiler runs detached, and
    a later solve finds its libraries."""
    monkeypatch.setenv("CLIMBOPT_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CLIMBOPT_CODEGEN", "background")
    spec = load_spec(NOMINAL, ["phases.segments=2"] + SMALL[1:])
    first = Problem(spec).backend.solve({"print_level": 0})
    assert first.stats["blocks_compiled"] == 0 and first.stats["compiling"] > 0
    folder = tmp_path / "codegen"
    deadline = time.time() + 300
    while time.time() < deadline and (list(folder.glob("*.lock"))
                                      or len(list(folder.glob("*.so")))
                                      < first.stats["compiling"]):
        time.sleep(0.5)
    later = Problem(spec).backend.solve({"print_level": 0})
    assert later.stats["blocks_compiled"] == first.stats["compiling"]
    assert later.iterations == first.iterations
    assert abs(later.objective - first.objective) < 1e-9 * abs(first.objective)


def test_codegen_mode_is_checked(monkeypatch, tmp_path):
    """A bad $CLIMBOPT_CODEGEN is bad input: exit 2 with the allowed modes, nothing written."""
    from climbopt_plugins.backends import codegen

    monkeypatch.setenv("CLIMBOPT_CODEGEN", "sometimes")
    with pytest.raises(ValueError, match="background, wait, off"):
        codegen.mode("background")
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "climbopt.cli", "run", NOMINAL, "--out", str(out),
                        "--no-track"], capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert "CLIMBOPT_CODEGEN" in p.stderr and "background, wait, off" in p.stderr
    assert not out.exists()
