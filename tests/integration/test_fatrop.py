"""fatrop (casadi backend, ``solver = "fatrop"``) on the stage-wise NLP (docs/fatrop.md).

No timing assertions. What is tested: the stage structure is accepted and holds the same NLP;
warm-started from IPOPT's optimum, fatrop converges (status optimal at its defaults, tol 1e-6
with the barrier stopped at mu = 1e-8) to the same CoT (1e-6); from the spec's cold guess it
solves the small fixture (docs/fatrop.md).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from climbopt_plugins.backends import fatrop_blasfeo as fb
from climbopt_plugins.backends import fatrop_options as fo
from climbopt_plugins.backends import fatrop_stages as fs
from climbopt_plugins.backends.fatrop_options import from_fatrop

from climbopt.errors import SpecError
from climbopt.problem.resolve import load_spec, validate
from climbopt.problem.spec import read_toml
from climbopt.runs.problem import Problem
from climbopt.testing.fixtures import PAPER_NOMINAL_SETS, PAPER_SETS, SMALL_SEGMENTS, SMALL_TASK

NOMINAL = "runs/paper/nominal.toml"
SMALL = [f"phases.segments={SMALL_SEGMENTS}", f"task.jump_height={SMALL_TASK['jump_height']}",
         f"task.stride_time={SMALL_TASK['stride_time']}", *PAPER_SETS]


def _pair(sets):
    pi = Problem(load_spec(NOMINAL, sets))
    pf = Problem(load_spec(NOMINAL, sets + ["backend.solver=fatrop"]))
    return pi, pf


@pytest.fixture(scope="module")
def small():
    pi, pf = _pair(SMALL)
    return pi, pf, pi.solve({"print_level": 0})


def test_stage_structure_of_small_fixture(small):
    pi, pf, _ = small
    sn = fs.lower(pf.backend.nlp(), pf.structure)
    segs = 3 * SMALL_SEGMENTS
    assert len(sn.nx) - 1 == segs + 1  # one stage per segment, one for the impact
    assert set(sn.nx) == {2 * pf.ocp.model.n + 2}  # (q, qd, h, t) at every stage
    assert sn.nu[-1] == 0
    assert sum(sn.nx) + sum(sn.nu) == sn.x.numel()
    assert sum(sn.ng) + sum(sn.nx) - sn.nx[0] == sn.g.numel()
    # every variable of the flat NLP is one entry of the stage-wise x; every flat row but the
    # stride time (rewritten as t_N = dt) is one row of its g
    flat = pf.backend.nlp()
    assert sorted(sn.x_of_flat) == sorted(set(sn.x_of_flat)) and (sn.x_of_flat >= 0).all()
    assert (sn.g_of_flat < 0).sum() == 1 and sn.g_of_flat[sn.stride_flat] < 0
    assert pf.structure.n_variables == flat.x.numel() == pi.structure.n_variables


def test_lowering_holds_the_same_nlp(small):
    """At any flat point (and its copies, accumulated time), the stage-wise objective and every
    constraint row equal the flat NLP's."""
    import casadi as ca

    _, pf, si = small
    flat, sn = pf.backend.nlp(), fs.lower(pf.backend.nlp(), pf.structure)
    rng = np.random.default_rng(0)
    x_opt = si.arrays["nlp_x"]
    for x in (x_opt, x_opt * (1 + 0.01 * rng.normal(size=x_opt.size))):
        z = np.asarray(ca.Function("s", [flat.x], [sn.source])(x)).ravel()
        np.testing.assert_allclose(z[sn.x_of_flat], x, rtol=0, atol=0)
        f_flat, g_flat = ca.Function("a", [flat.x, flat.p], [flat.f, flat.g])(x, flat.pval)
        f_st, g_st = ca.Function("b", [sn.x, flat.p], [sn.f, sn.g])(z, flat.pval)
        assert float(f_st) == pytest.approx(float(f_flat), rel=1e-12)
        g_flat, g_st = np.asarray(g_flat).ravel(), np.asarray(g_st).ravel()
        kept = sn.g_of_flat >= 0
        np.testing.assert_allclose(g_st[sn.g_of_flat[kept]], g_flat[kept], rtol=1e-10,
                                   atol=1e-12)


def test_fatrop_solves_small_fixture_warm_from_ipopt(small):
    pi, pf, si = small
    assert si.summary["status"] == "optimal"
    sf = pf.solve({"max_iter": 300}, warm_start={"x": si.arrays["nlp_x"]})
    assert sf.summary["status"] == "optimal", sf.summary["return_status"]
    assert sf.summary["max_violation"] < 1e-6
    assert sf.summary["cot"] == pytest.approx(si.summary["cot"], rel=1e-6)


def test_fatrop_solves_small_fixture_cold(small):
    """From the spec's own initial guess (no IPOPT point): fatrop's cold-start barrier
    (``COLD_FATROP``, mu_init = 1) ends optimal at IPOPT's CoT (measured 9e-7 apart; fatrop
    stops at tol 1e-6)."""
    pi, pf, si = small
    sf = pf.solve({})
    assert sf.summary["status"] == "optimal", sf.summary["return_status"]
    assert sf.summary["return_status"].startswith("fatrop:")
    assert sf.summary["max_violation"] < 1e-6
    assert sf.summary["cot"] == pytest.approx(si.summary["cot"], rel=1e-5)
    # and IPOPT, started from fatrop's end point with a small barrier, stays at that optimum
    x0 = sf.arrays["nlp_x"]  # fatrop's results are in the flat NLP's order
    sp = pi.solve({"print_level": 0, "mu_init": 1e-6, "bound_push": 1e-8, "bound_frac": 1e-8},
                  warm_start={"x": x0})
    assert sp.summary["status"] == "optimal"
    assert sp.summary["cot"] == pytest.approx(sf.summary["cot"], rel=1e-5)


def test_cold_and_warm_barrier_defaults():
    pf = Problem(load_spec(NOMINAL, SMALL + ["backend.solver=fatrop",
                                             "backend.options.max_iter=3"]))
    assert fo.barrier_start(pf.backend, {}, warm=False)["mu_init"] == fo.COLD_FATROP["mu_init"]
    assert fo.barrier_start(pf.backend, {}, warm=True)["mu_init"] == fo.WARM_FATROP["mu_init"]
    assert fo.barrier_start(pf.backend, {"mu_init": 0.5}, warm=False)["mu_init"] == 0.5


def test_nominal_warm_from_ipopt_same_cot():
    pi, pf = _pair(list(PAPER_NOMINAL_SETS))
    si = pi.solve({"print_level": 0})
    sf = pf.solve({"max_iter": 300}, warm_start={"x": si.arrays["nlp_x"]})
    assert sf.summary["status"] == "optimal", sf.summary["return_status"]
    assert sf.summary["max_violation"] < 1e-6
    assert sf.summary["cot"] == pytest.approx(si.summary["cot"], rel=1e-6)


def test_fatrop_rejected_where_it_cannot_take_the_nlp():
    with pytest.raises(SpecError) as e:
        load_spec(NOMINAL, ["backend.name=pyomo", "backend.solver=fatrop"])
    assert e.value.field == "backend.solver"
    data = read_toml(NOMINAL)
    data["transcription"] = {"name": "multiple_shooting"}
    data["backend"]["solver"] = "fatrop"
    with pytest.raises(SpecError) as e:
        validate(data)
    assert e.value.field == "backend.solver"


def test_status_mapping():
    assert from_fatrop("SOLVER_RET_SUCCESS", 0)[0] == "optimal"
    assert from_fatrop("SOLVER_RET_UNKNOWN", 1)[0] == "max_iterations"
    assert from_fatrop("SOLVER_RET_UNKNOWN", 3)[0] == "failed"


def test_output_file_holds_fatrop_log(small, tmp_path):
    """The runner's ``output_file`` (ipopt.log in a run folder) gets fatrop's own output."""
    _, pf, _ = small
    log = tmp_path / "solver.log"
    sf = pf.solve({"output_file": log, "max_iter": 3})
    text = log.read_text()
    assert "Fatrop" in text and "iter" in text.lower()
    assert "output_file" not in sf.summary.get("message", "")


def test_avx2_blasfeo_not_set_up_is_bad_input(monkeypatch, tmp_path):
    monkeypatch.setenv(fb.ENV, str(tmp_path))
    with pytest.raises(SpecError) as e:
        load_spec(NOMINAL, ["backend.solver=fatrop", "backend.blasfeo=avx2"])
    assert "backend.blasfeo" in str(e.value)
    assert (fb.SETUP if fb.cpu_ok() else "AVX2") in str(e.value)


AVX2_SOLVE = """
import json, sys
from climbopt.runs.problem import Problem
from climbopt.problem.resolve import load_spec
from climbopt_plugins.backends import fatrop_blasfeo as fb
pf = Problem(load_spec("runs/paper/nominal.toml", sys.argv[1:] + ["backend.solver=fatrop",
                                                          "backend.blasfeo=avx2"]))
res = pf.backend.solve({})
s = pf.extract(res).summary
try:
    fb.activate("bundled")
    other = ""
except RuntimeError as exc:
    other = str(exc)
print(json.dumps({"status": s["status"], "cot": s["cot"], "iterations": s["iterations"],
                  "blasfeo": res.stats["blasfeo"], "other": other}))
"""


@pytest.mark.skipif(not fb.cpu_ok(), reason="the AVX2 blasfeo needs a CPU with AVX2 and FMA")
def test_fatrop_on_avx2_blasfeo_reaches_the_same_optimum(small):
    """The small fixture solved cold on the AVX2 + FMA blasfeo (in a new process: a process
    loads one fatrop) ends where the bundled build ends; that process refuses the other build."""
    assert fb.problem("avx2") is None, f"set up the AVX2 blasfeo first: {fb.SETUP}"
    _, pf, _ = small
    sb = pf.solve({})
    out = subprocess.run([sys.executable, "-c", AVX2_SOLVE, *SMALL], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["blasfeo"].startswith(str(fb.folder()))
    assert r["status"] == sb.summary["status"] == "optimal"
    assert r["cot"] == pytest.approx(sb.summary["cot"], rel=1e-6)
    assert "other blasfeo" in r["other"]


def test_nlpsol_options_pass_through_and_others_are_listed():
    pf = Problem(load_spec(NOMINAL, SMALL + ["backend.solver=fatrop"]))
    opts, ignored = fo.fatrop_options(pf.backend, {"jit": True, "compiler": "shell",
                                                   "jit_options": {"flags": ["-O1"]},
                                                   "linear_solver": "ma57", "mu_init": 0.5})
    assert opts["jit"] is True and opts["compiler"] == "shell"
    assert opts["jit_options"] == {"flags": ["-O1"]}
    assert opts["fatrop"]["mu_init"] == 0.5
    assert ignored == ["linear_solver"]


def test_activate_without_proc_maps_reports_unknown(monkeypatch):
    """Where /proc/self/maps cannot be read (not Linux), the bundled fatrop still loads and the
    blasfeo in use is reported as unknown."""
    monkeypatch.setattr(fb, "loaded", lambda: [])
    assert fb.activate("bundled") == "unknown"
