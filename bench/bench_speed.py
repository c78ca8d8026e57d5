"""Speed benchmark: prints Markdown tables (not a test; docs/speed.md has the latest figures).

    .venv/bin/python bench/bench_speed.py [--only nominal,growth,sweep,sweep1000,pairs,
        multistart]
        [--repeat 5] [--segments 10,20,40,80] [--jobs N] [--set KEY=VALUE ...]

`--set` overrides every part's spec: `--set accuracy.mesh=paper --set
initial_guess.strategy=default` times the paper's reading, as README and docs/speed.md quote.

- nominal: `climbopt run runs/paper/nominal.toml` (the printed reading) process wall time
  (tracked into a scratch sqlite store, and --no-track), then in-process: build (symbolic
  model + NLP), solver construction (nlpsol: derivative generation; cold and with the
  in-process derivative cache), solve, IPOPT iterations, seconds per iteration, the share of
  solve time in function evaluations (IPOPT's own t_wall_nlp_* over the solve's wall time).
  Medians with min and max.
- growth: segments per phase -> variables, iterations, seconds per iteration, KKT
  factorisations (those with the wrong inertia), MUMPS's factor size, solves, ms per
  factorisation and per solve, ratios (e.g. `--set backend.name=pyomo`,
  `--set backend.options.perturb_dec_fact=0.8`).
- sweep: 16 feasible jump heights (40..66 mm, dt = 0.14 s) serial and on all cores, with and
  without continuation; parallel efficiency; points whose CoT differs between continuation and
  cold starts; non-optimal points timed apart; the 1000-point estimate.
- sweep1000: `climbopt sweep bench/sweep_1000.toml` (dy x dt x r, 1000 points), tracked into
  a scratch store: wall time, statuses, iterations.
- pairs: bench/bench_pairs.py (every transcription x backend pair, ratios).
- multistart: every named guess on the nominal problem, in parallel (climbopt.studies.multistart).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SPEC = str(ROOT / "runs" / "paper" / "nominal.toml")  # the printed reading
SETS: list[str] = []  # ``--set`` overrides, applied to the spec of every part
EVAL_KEYS = ("t_wall_nlp_f", "t_wall_nlp_g", "t_wall_nlp_grad_f", "t_wall_nlp_jac_g",
             "t_wall_nlp_hess_l")


def cli_sets() -> list[str]:
    return [a for s in SETS for a in ("--set", s)]


def machine() -> str:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import casadi

    return (f"machine: nproc {os.cpu_count()}, CPU {cpu}, Python {platform.python_version()}, "
            f"CasADi {casadi.__version__}")


def mmm(v: list[float], fmt: str = "{:.3f}") -> str:
    if not v:
        return "-"
    return (f"{fmt.format(statistics.median(v))} ({fmt.format(min(v))} - "
            f"{fmt.format(max(v))})")


def table(head: list[str], rows: list[list]) -> None:
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        print("| " + " | ".join(str(c) for c in r) + " |")
    print()


def _solve(spec, fresh_derivatives: bool = True):
    """Build and solve in this process; ``fresh_derivatives`` forgets every derivative function
    derived earlier in the process (block templates and the expanded-NLP cache)."""
    from climbopt_plugins.backends import blocks, casadi_backend

    from climbopt.runs.problem import Problem

    if fresh_derivatives:
        casadi_backend.clear_derivative_cache()
        blocks.TEMPLATES.clear()
    pr = Problem(spec)
    r = pr.backend.solve({"print_level": 0})
    return pr, r


def compile_blocks(spec_path: str = SPEC, overrides=()) -> float:
    """Compile the spec's repeated blocks into the (benchmark's) cache; seconds taken."""
    from climbopt.problem.resolve import load_spec

    os.environ["CLIMBOPT_CODEGEN"] = "wait"
    try:
        t0 = time.perf_counter()
        _solve(load_spec(spec_path, [*SETS, *overrides, "backend.options.max_iter=1"]))
        return time.perf_counter() - t0
    finally:
        del os.environ["CLIMBOPT_CODEGEN"]


def eval_share(r) -> float:
    """Wall time in IPOPT's function evaluations (t_wall_nlp_*) over the solve's wall time
    (CasADi 3.8 reports no t_proc_total with print_time off)."""
    if not any(k in r.stats for k in EVAL_KEYS):
        return float("nan")  # the backend does not report them (pyomo)
    tot = r.stats.get("t_wall_total") or r.solve_seconds
    return sum(r.stats.get(k, 0.0) for k in EVAL_KEYS) / tot if tot else float("nan")


# ----------------------------------------------------------------------------------------------
def bench_nominal(repeat: int) -> None:
    from climbopt.problem.resolve import load_spec

    print("## Nominal (casadi / collocation)\n")
    exe = str(Path(sys.executable).with_name("climbopt"))
    wall = {"tracked": [], "no-track": [], "tracked, empty cache": []}
    sets = cli_sets()
    codes = set()
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{tmp}/mlflow.db"}
        subprocess.run([exe, "run", SPEC, *sets, "--out", f"{tmp}/warm"], env=env, cwd=tmp,
                       capture_output=True)  # creates the store (and starts compiling)
        compile_blocks()
        for i in range(repeat):
            for mode in ("tracked", "no-track"):
                cmd = [exe, "run", SPEC, *sets, "--out", f"{tmp}/{mode}-{i}"]
                if mode == "no-track":
                    cmd.append("--no-track")
                t0 = time.perf_counter()
                codes.add(subprocess.run(cmd, env=env, cwd=tmp, capture_output=True).returncode)
                wall[mode].append(time.perf_counter() - t0)
        for i in range(repeat):  # model derived, blocks on the VM, gcc started in the background
            cache = Path(tmp) / f"empty-{i}"
            cmd = [exe, "run", SPEC, *sets, "--out", f"{tmp}/empty-run-{i}"]
            t0 = time.perf_counter()
            codes.add(subprocess.run(cmd, env={**env, "CLIMBOPT_CACHE_DIR": str(cache)},
                                     cwd=tmp, capture_output=True).returncode)
            wall["tracked, empty cache"].append(time.perf_counter() - t0)
            deadline = time.time() + 300  # let that compile finish before the next run
            while time.time() < deadline and list(cache.glob("codegen/*.lock")):
                time.sleep(0.5)
    rows = [[f"`climbopt run` process wall s ({k})", mmm(v, "{:.2f}"), "", "", "", ""]
            for k, v in wall.items()]
    print("Process wall time (the cache holds the model and the compiled blocks unless "
          "'empty cache'; an empty cache starts the compiler in the background):\n")
    table(["figure", f"median (min - max), {repeat} runs"], [r[:2] for r in rows])
    if codes != {0}:  # 3: a run ended infeasible (or failed): its time is not a solve's
        print(f"Exit codes of the runs: {sorted(codes)} (0: optimal; 3: not optimal).\n")
    variants = [("blocks, compiled (default)", []), ("blocks, virtual machine",
                                                     ["backend.codegen=off"]),
                ("expanded (CasADi default)", ["backend.derivatives=expanded"])]
    out = []
    for label, over in variants:
        spec = load_spec(SPEC, [*SETS, *over])
        build, nlpsol, nlpsol_hit, solve, iters, spi, share = [], [], [], [], [], [], []
        for _ in range(repeat):
            pr, r = _solve(spec, fresh_derivatives=True)
            build.append(pr.build_seconds)
            nlpsol.append(r.stats["nlpsol_seconds"])
            solve.append(r.solve_seconds)
            iters.append(r.iterations)
            spi.append(r.solve_seconds / max(r.iterations, 1))
            share.append(100 * eval_share(r))
            _, r2 = _solve(spec, fresh_derivatives=False)
            nlpsol_hit.append(r2.stats["nlpsol_seconds"])
        out.append([label, mmm(build), mmm(nlpsol), mmm(nlpsol_hit), mmm(solve),
                    mmm(iters, "{:.0f}"), mmm(spi, "{:.4f}"), mmm(share, "{:.1f}")])
    print(f"In-process figures, median (min - max) of {repeat} runs; solver construction "
          "'fresh' derives every derivative function, 'again' is a second problem of the same "
          "structure in the same process:\n")
    table(["derivatives", "build s (model + NLP)", "solver construction s, fresh",
           "solver construction s, again", "solve s (IPOPT)", "iterations", "s/iteration",
           "function evaluations % of solve"], out)
    bench_model_cache(repeat)


def bench_model_cache(repeat: int) -> None:
    code = ("import time,sys;t=time.perf_counter();from climbopt.mechanics import derive as m;"
            "from climbopt.plugin.registry import registry;"
            "mo=registry().get('morphology','tail')();"
            "t1=time.perf_counter();sm=m.symbolic_model(mo);t2=time.perf_counter();"
            "print(t2-t1, m.DERIVATIONS)")
    res = {"derived (cache off)": [], "loaded from disk": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat + 1):
            for label, val in (("derived (cache off)", "off"), ("loaded from disk", tmp)):
                out = subprocess.run([sys.executable, "-c", code], capture_output=True,
                                     text=True, env={**os.environ, "CLIMBOPT_CACHE_DIR": val})
                sec, n = out.stdout.split()
                if i > 0:  # the first round writes the cache file
                    res[label].append(float(sec) * 1000)
                    assert (n == "1") == (label != "loaded from disk"), (label, n)
    print("Symbolic model (tail), per process:\n")
    table(["model", "ms, median (min - max)"], [[k, mmm(v, "{:.1f}")] for k, v in res.items()])


# ----------------------------------------------------------------------------------------------
def bench_growth(segments: list[int]) -> None:
    from climbopt.problem.resolve import load_spec
    from climbopt.runs.problem import Problem

    what = ", ".join(SETS) if SETS else "casadi / collocation, compiled blocks"
    print(f"## Cost growth with the mesh (nominal, {what})\n")
    rows, prev = [], None
    for n in segments:
        over = [f"phases.segments={n}", *SETS]
        if load_spec(SPEC, over).backend.name == "casadi":
            compile_blocks(SPEC, over[:1])  # normally nothing left to compile
        spec = load_spec(SPEC, over)
        with tempfile.TemporaryDirectory() as tmp:
            log = Path(tmp) / "ipopt.log"
            pr = Problem(spec)
            r = pr.backend.solve({"print_level": 0, "output_file": str(log),
                                  "file_print_level": 7, "print_timing_statistics": "yes"})
            text = log.read_text()
        # IPOPT factorises the KKT matrix once per iteration plus once per inertia correction
        nfac = text.count("Calling MUMPS-2")
        nsol = text.count("Calling MUMPS-3")
        wrong = text.count("but numberOfNegEVals")  # factorisations with the wrong inertia
        fill = sorted(int(v) for v in re.findall(r"INFO\(9\)\) = (\d+)", text))
        pd, bs = (_timing(text, k) for k in ("PDSystemSolverTotal", "LinearSystemBackSolve"))
        spi = r.solve_seconds / max(r.iterations, 1)
        spf = (pd - bs) / max(nfac, 1)
        sps = bs / max(nsol, 1)
        if prev is None:
            ratio = "-"
        elif nfac:
            ratio = (f"{spi / prev[0]:.2f} / {spf / prev[1]:.2f} / {sps / prev[3]:.2f} "
                     f"(segments x{n / prev[2]:.0f})")
        else:
            ratio = f"{spi / prev[0]:.2f} (segments x{n / prev[2]:.0f})"
        build = r.stats.get("nlpsol_seconds", r.stats.get("nl_build_seconds", float("nan")))
        la = ([nfac, f"{nfac / max(r.iterations, 1):.2f}", wrong,
               f"{fill[len(fill) // 2] / r.n_variables:.0f}" if fill else "-",
               f"{nsol / max(nfac, 1):.2f}", f"{spf * 1000:.1f}", f"{sps * 1000:.2f}"]
              if nfac else ["-"] * 7)  # the counts read MUMPS's log lines
        rows.append([n, r.n_variables, r.status, r.iterations, f"{build:.2f}",
                     f"{r.solve_seconds:.2f}", f"{spi:.4f}", *la, ratio, _pct(eval_share(r))])
        prev = (spi, spf, n, sps)
    table(["segments/phase", "variables", "status", "iterations",
           "solver construction s (nlpsol / NL file)", "solve s", "s/iteration",
           "KKT factorisations", "per iteration", "with wrong inertia",
           "factor doubles per variable (MUMPS INFO(9))", "solves per factorisation",
           "ms per factorisation", "ms per solve",
           "ratio s/iteration / ms per factorisation / ms per solve", "eval %"], rows)


def _pct(share: float) -> str:
    return "-" if share != share else f"{100 * share:.1f}"


def _timing(text: str, key: str) -> float:
    """Wall seconds of one entry of IPOPT's timing statistics."""
    m = re.search(key + r"\.*:\s+\S+ \(sys:\s+\S+ wall:\s+(\S+)\)", text)
    return float(m.group(1)) if m else float("nan")


# ----------------------------------------------------------------------------------------------
def _sweep(jobs: int, continuation: bool, out: Path, chains: int | None = None):
    from climbopt.problem.spec import apply_overrides, read_toml
    from climbopt.studies.sweep import run_sweep
    from climbopt.studies.sweep_plan import plan

    data = apply_overrides(read_toml(SPEC), SETS)
    dys = [round(0.040 + i * (0.066 - 0.040) / 15, 6) for i in range(16)]
    data["task"]["stride_time"] = 0.14
    data["sweep"] = {"task.jump_height": dys, "continuation": continuation}
    if chains is not None:
        data["sweep"]["chains"] = chains
    pl = plan(data, workers=jobs)
    t0 = time.perf_counter()
    import contextlib
    import io

    with contextlib.redirect_stderr(io.StringIO()):
        rows, _ = run_sweep(pl, out, jobs=jobs, track=False)
    return time.perf_counter() - t0, rows


def bench_sweep(jobs: int) -> None:
    print(f"## 16-point jump-height sweep (dy 40 -> 66 mm, dt = 0.14 s), {jobs} cores\n")
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        for cont in (False, True):
            for j in (1, jobs):
                # serial and parallel with the same chain layout (jobs chains), so that the
                # efficiency compares the same work; one chain serially is reported apart
                res[(cont, j)] = _sweep(j, cont, Path(tmp) / f"s-{int(cont)}-{j}",
                                        chains=jobs if cont else None)
        one = _sweep(1, True, Path(tmp) / "s-one-chain", chains=1)
    rows = []
    for (cont, j), (sec, rs) in res.items():
        ok = [r for r in rs if r["status"] == "optimal"]
        bad = [r for r in rs if r["status"] != "optimal"]
        it = sum(int(r["iterations"] or 0) for r in rs)
        eff = "-" if j == 1 else f"{100 * res[(cont, 1)][0] / (j * sec):.0f} %"
        rows.append([f"warm (continuation, {jobs} chains)" if cont else "cold", j, f"{sec:.1f}", it,
                     f"{sum(float(r['solve_seconds'] or 0) for r in ok):.1f}", eff,
                     f"{len(bad)} ({sum(float(r['solve_seconds'] or 0) for r in bad):.1f} s)"])
    rows.append(["warm, one chain", 1, f"{one[0]:.1f}", sum(int(r["iterations"] or 0)
                                                            for r in one[1]), "", "-", ""])
    table(["starts", "jobs", "total wall s", "total iterations", "solve s (optimal points)",
           "parallel efficiency", "non-optimal points (solve s)"], rows)
    cold, warm = res[(False, jobs)][1], res[(True, jobs)][1]
    it_c = sum(int(r["iterations"] or 0) for r in cold)
    it_w = sum(int(r["iterations"] or 0) for r in warm)
    diffs = []
    for a, b in zip(cold, warm):
        if a["status"] == b["status"] == "optimal":
            ca_, cb = float(a["cot"]), float(b["cot"])
            if abs(ca_ - cb) > 1e-4 * max(abs(ca_), 1e-12):
                diffs.append((a["task.jump_height"], ca_, cb))
    print(f"Continuation / cold iterations: {it_w} / {it_c} = {it_w / max(it_c, 1):.2f}.")
    print(f"Points where continuation and cold starts reach a different CoT (rel. > 1e-4): "
          f"{len(diffs)} of 16" + ("" if not diffs else ": " + "; ".join(
              f"dy {dy * 1000:.1f} mm cold {c:.4g} warm {w:.4g} ({100 * (w - c) / c:+.1f} %)"
              for dy, c, w in diffs)))
    per_point = res[(True, jobs)][0] / 16
    print(f"Estimated 1000-point sweep on {jobs} cores at this rate (continuation): "
          f"{1000 * per_point / 60:.1f} min ({per_point:.2f} s a point).\n")


# ----------------------------------------------------------------------------------------------
def bench_sweep1000(jobs: int) -> None:
    """``climbopt sweep bench/sweep_1000.toml --jobs N``, tracked into a scratch sqlite store:
    the process's wall time and the statuses and iterations of sweep.csv."""
    import csv
    from collections import Counter

    print(f"## 1000-point sweep (bench/sweep_1000.toml: dy x dt x r, 10 x 10 x 10), "
          f"{jobs} cores\n")
    exe = str(Path(sys.executable).with_name("climbopt"))
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{tmp}/mlflow.db"}
        cmd = [exe, "sweep", str(ROOT / "bench" / "sweep_1000.toml"), "--jobs", str(jobs),
               *cli_sets(), "--out", f"{tmp}/sweep"]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=env, cwd=tmp, capture_output=True, text=True)
        sec = time.perf_counter() - t0
        rows = list(csv.DictReader(open(f"{tmp}/sweep/sweep.csv")))
    st = Counter(r["status"] for r in rows)
    it = sum(int(r["iterations"] or 0) for r in rows)
    solve = sum(float(r["solve_seconds"] or 0) for r in rows)
    table(["points", "exit code", "statuses", "total wall s", "wall s per point",
           "total iterations", "solve s (sum)"],
          [[len(rows), p.returncode, ", ".join(f"{k} {v}" for k, v in sorted(st.items())),
            f"{sec:.0f} ({sec / 60:.1f} min)", f"{sec / max(len(rows), 1):.2f}", it,
            f"{solve:.0f}"]])


def bench_pairs(repeat: int) -> None:
    print("## Transcription x backend pairs (bench/bench_pairs.py --small)\n")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_pairs

    print("```")
    try:
        bench_pairs.main(["--spec", SPEC, "--small", "--repeat", str(repeat),
                          *cli_sets()])
    except Exception as exc:  # noqa: BLE001 - e.g. pyomo not set up
        print(f"pairs failed: {type(exc).__name__}: {exc}")
    print("```\n")


def bench_multistart(jobs: int) -> None:
    from climbopt.nlp.guess import STRATEGIES
    from climbopt.problem.resolve import load_spec
    from climbopt.studies.multistart import multistart

    print("## Multi-start on the nominal problem (every named guess, in parallel)\n")
    guesses = list(STRATEGIES)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        rows, best = multistart(load_spec(SPEC, SETS), guesses, Path(tmp), jobs=jobs)
        sec = time.perf_counter() - t0
    table(["guess", "status", "CoT", "iterations", "solve s", "best"],
          [[r["guess"], r["status"], f"{float(r['cot']):.4g}" if r["cot"] != "" else "-",
            r["iterations"], f"{float(r['solve_seconds'] or 0):.2f}",
            "yes" if r["best"] else ""] for r in rows])
    print(f"{len(guesses)} guesses on {jobs} workers: {sec:.1f} s wall.\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="nominal,growth,sweep,pairs,multistart")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--segments", default="10,20,40,80")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="spec override for every part (repeatable)")
    a = ap.parse_args(argv)
    os.chdir(ROOT)
    SETS[:] = a.set
    parts = a.only.split(",")
    print(f"# climbopt speed benchmark\n\n{machine()}; load average at start "
          f"{os.getloadavg()[0]:.2f}\n")
    if "nominal" in parts:
        bench_nominal(a.repeat)
    if "growth" in parts:
        bench_growth([int(s) for s in a.segments.split(",")])
    if "sweep" in parts:
        bench_sweep(a.jobs)
    if "sweep1000" in parts:
        bench_sweep1000(a.jobs)
    if "pairs" in parts:
        bench_pairs(min(a.repeat, 3))
    if "multistart" in parts:
        bench_multistart(a.jobs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
