"""fatrop beside IPOPT on the same climbs (docs/fatrop.md).

For each point: IPOPT cold (from the spec's guess), fatrop cold (same guess), fatrop warm-started
from IPOPT's optimum and IPOPT warm-started from fatrop's end point (both solvers return the
flat NLP's primal point; IPOPT with a small first barrier, POLISH); iterations, seconds (median
of --repeat), status, CoT against IPOPT cold and against the point each warm start began at.

    .venv/bin/python bench/bench_fatrop.py --small            # the test fixture (4 segments)
    .venv/bin/python bench/bench_fatrop.py                    # nominal
    .venv/bin/python bench/bench_fatrop.py --sweep 0.04,0.05,0.06   # jump heights (m)
    .venv/bin/python bench/bench_fatrop.py --probe            # the standalone structure probes
    .venv/bin/python bench/bench_fatrop.py --width            # fatrop's cost against stage width
    .venv/bin/python bench/bench_fatrop.py --stage-function [--compile]   # a condensed stage's cost

``--blasfeo avx2`` runs fatrop on the AVX2 + FMA blasfeo (fatrop_blasfeo; one per process).
``--set KEY=VALUE`` overrides the spec of every point: ``--set accuracy.mesh=paper`` solves the
paper's reading, as docs/fatrop.md quotes (without it the NLP keeps every shape out of the wall).

``--probe`` runs the small standalone findings: a double integrator and a two-phase toy with a
free time per phase carried as a state (zero dynamics), an accumulated-time state with a terminal
constraint, and a jump map as a stage transition, each on IPOPT and fatrop.
"""

from __future__ import annotations

import argparse
import re
import statistics
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
from bench_speed import EVAL_KEYS  # bench/ is on sys.path when this file runs as a script

SMALL = ["phases.segments=4", "task.jump_height=0.04", "task.stride_time=0.14"]


# -- standalone probes ---------------------------------------------------------------------
def _probe_two_phase(n1=10, n2=10):
    """x = (pos, vel, h, t); phase 2 has gravity; between them a stage whose control is the
    new h and whose gap halves the velocity (an explicit impact map)."""
    xs, lbx, ubx, x0, g, nx, nu, ng = [], [], [], [], [], [], [], []
    N = n1 + n2 + 1
    st = []
    for k in range(N + 1):
        x = ca.SX.sym(f"x{k}", 4)
        lo, hi = ([0, 0, 0.01, 0], [0, 0, 0.2, 0]) if k == 0 else ([-np.inf] * 4, [np.inf] * 4)
        xs.append(x)
        lbx += lo
        ubx += hi
        x0 += [0, 0, 0.05, 0.05 * k]
        u = None
        if k < N:
            u = ca.SX.sym(f"u{k}")
            xs.append(u)
            lbx += [0.01 if k == n1 else -1]
            ubx += [0.2 if k == n1 else 1]
            x0 += [0.05 if k == n1 else 0]
        st.append((x, u))
        nx.append(4)
        nu.append(0 if u is None else 1)
    f = 0
    for k in range(N):
        x, u = st[k]
        if k == n1:
            F = ca.vertcat(x[0], 0.5 * x[1], u, x[3])
        else:
            a = u if k < n1 else u - 0.5
            h = x[2]
            F = ca.vertcat(x[0] + h * x[1] + 0.5 * h**2 * a, x[1] + h * a, x[2], x[3] + h)
            f = f + h * u**2
        g.append(st[k + 1][0] - F)  # gap: x_{k+1} - F(x_k, u_k), coefficient exactly +1
        ng.append(0)
    g.append(ca.vertcat(st[N][0][0] - 1, st[N][0][1], st[N][0][3] - 2.0))  # terminal
    ng.append(3)
    nlp = {"x": ca.vertcat(*xs), "f": f, "g": ca.vertcat(*g)}
    args = dict(x0=x0, lbx=lbx, ubx=ubx, lbg=0, ubg=0)
    return nlp, args, {"N": N, "nx": nx, "nu": nu, "ng": ng}


def probe():
    nlp, args, dims = _probe_two_phase()
    for solver in ("ipopt", "fatrop"):
        opts = {"print_time": False}
        if solver == "fatrop":
            opts.update(structure_detection="manual", fatrop={"print_level": 0}, **dims)
        else:
            opts["ipopt"] = {"print_level": 0, "sb": "yes"}
        S = ca.nlpsol("probe", solver, nlp, opts)
        t0 = time.perf_counter()
        r = S(**args)
        dt = time.perf_counter() - t0
        st = S.stats()
        print(f"two-phase toy  {solver:6s} f={float(r['f']):.12f} iter={st['iter_count']} "
              f"{dt * 1e3:.1f} ms status={st['return_status']}")


WIDTHS = ((20, 0, 18), (40, 14, 18), (60, 30, 18), (94, 55, 30))  # (nu, neq, nin) per stage


def search_dir_seconds(log: str) -> float:
    """fatrop's "compute search dir" seconds from its timing table (nan if there is none)."""
    m = re.search(r"compute search dir\s+([\d.]+)", log)
    return float(m.group(1)) if m else float("nan")


def width(N=33, nx=16):
    """fatrop's search-direction time per iteration (its timing table) on a synthetic OCP with
    the climb's stage count and state size, against the controls nu and the equality (neq) and
    inequality (nin) path rows per stage: what a condensed stage (only tau and the power slacks
    left as controls) would cost against the collocation stages (nu 57-94)."""
    from climbopt_plugins.backends.fatrop_stages import _stdout_to

    rng = np.random.default_rng(0)
    print(f"| nu | equality rows | inequality rows | iterations | search direction per "
          f"iteration ({N} stages, nx = {nx}) |")
    print("|---|---|---|---|---|")
    for nu, neq, nin in WIDTHS:
        A = np.eye(nx) + 0.05 * rng.standard_normal((nx, nx))
        B = 0.1 * rng.standard_normal((nx, nu))
        E = rng.standard_normal((neq, nx + nu))
        w, g, lbg, ubg, f = [], [], [], [], 0
        X = [ca.SX.sym(f"x{k}", nx) for k in range(N + 1)]
        U = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
        for k in range(N):
            z = ca.vertcat(X[k], U[k])
            w += [X[k], U[k]]
            f += ca.sumsqr(X[k] - 1) + ca.sumsqr(U[k])
            g += [X[k + 1] - (A @ X[k] + B @ U[k] + 0.01 * ca.sin(X[k])),
                  E @ z + 0.01 * ca.cos(z[:neq]), U[k][:nin] * (1 + 0.1 * X[k][0])]
            lbg += [0] * (nx + neq) + [-1] * nin
            ubg += [0] * (nx + neq) + [1] * nin
        w.append(X[N])
        f += ca.sumsqr(X[N] - 1)
        g.append(X[N][:2])
        lbg += [0, 0]
        ubg += [0, 0]
        S = ca.nlpsol("width", "fatrop", {"x": ca.vertcat(*w), "f": f, "g": ca.vertcat(*g)},
                      {"structure_detection": "auto", "print_time": False,
                       "equality": [lo == hi for lo, hi in zip(lbg, ubg)],
                       "fatrop": {"print_level": 5, "max_iter": 50}})
        with tempfile.TemporaryDirectory() as tmp:
            log = Path(tmp) / "fatrop.log"
            with _stdout_to(str(log)):
                S(x0=0.1, lbg=lbg, ubg=ubg)
            sd = search_dir_seconds(log.read_text())
        it = S.stats()["iter_count"]
        print(f"| {nu} | {neq} | {nin} | {it} | {sd / it * 1e3:.2f} ms |")


def _time(fn, args, reps) -> float:
    fn(*args)
    t0 = time.perf_counter()
    for _ in range(reps):
        fn(*args)
    return (time.perf_counter() - t0) / reps


def stage_function(compile_: bool = False, reps: int = 50):
    """What a condensed stage costs to evaluate: one flight segment of the nominal climb
    (Legendre, d = 3) with its collocation states solved inside the stage (CasADi's
    ``fast_newton`` rootfinder, 8 Newton steps), so the stage function is x+ = F(x, tau, h).
    Times, per stage, F's Jacobian and the Hessian of lam' F (what fatrop asks of every stage
    at every iteration) in CasADi's virtual machine, and with ``compile_`` as C (gcc -O2)."""
    import subprocess

    from climbopt.problem.resolve import load_spec
    from climbopt.runs.problem import Problem

    pr = Problem(load_spec("runs/paper/nominal.toml", []))
    sym = pr.ocp.model.sym
    n, na, d = sym.n, len(sym.actuated), 3
    f = sym.explicit_dynamics(())
    C, D, _ = (np.asarray(v) for v in ca.collocation_coeff(ca.collocation_points(d, "legendre")))
    D = D.ravel()
    x0, u, h = ca.SX.sym("x0", 2 * n), ca.SX.sym("u", na), ca.SX.sym("h")
    p, K = ca.SX.sym("p", sym.p.numel()), ca.SX.sym("K", 2 * n, d)
    X = [x0] + [K[:, r] for r in range(d)]
    res = [sum(float(C[r, j]) * X[r] for r in range(d + 1)) - h * f(K[:n, j], K[n:, j], u, p)[0]
           for j in range(d)]
    G = ca.Function("G", [ca.vec(K), ca.vertcat(x0, u, h, p)], [ca.vertcat(*res)])
    rf = ca.rootfinder("rf", "fast_newton", G, {"abstol": 1e-12, "max_iter": 8})
    z, pm = ca.MX.sym("z", 2 * n + na + 1), ca.MX.sym("p", sym.p.numel())
    lam, Kg = ca.MX.sym("l", 2 * n), ca.MX.sym("Kg", 2 * n * d)
    Km = ca.reshape(rf(Kg, ca.vertcat(z, pm)), 2 * n, d)
    xe = float(D[0]) * z[:2 * n] + sum(float(D[r + 1]) * Km[:, r] for r in range(d))
    fns = {"stage_jac": ca.Function("stage_jac", [z, pm, Kg], [ca.jacobian(xe, z)]),
           "stage_hess": ca.Function("stage_hess", [z, pm, lam, Kg],
                                     [ca.hessian(ca.dot(lam, xe), z)[0]])}
    pval = pr.backend.nlp().pval
    zv = np.concatenate([np.full(n, 0.1), np.zeros(n + na), [0.5]])
    args = {"stage_jac": (zv, pval, np.tile(zv[:2 * n], d)),
            "stage_hess": (zv, pval, np.ones(2 * n), np.tile(zv[:2 * n], d))}
    print(f"condensed flight stage: nx = {2 * n}, nu = {na} (+ h), {2 * n * d} collocation "
          f"states inside")
    for name, fn in fns.items():
        print(f"{name}: {_time(fn, args[name], reps) * 1e3:.3f} ms per stage (virtual machine)")
    if compile_:
        with tempfile.TemporaryDirectory() as tmp:
            cg = ca.CodeGenerator("stage.c", {"with_header": False})
            for fn in fns.values():
                cg.add(fn)
            cg.generate(tmp + "/")
            t0 = time.perf_counter()
            subprocess.run(["gcc", "-O2", "-fPIC", "-shared", f"{tmp}/stage.c", "-o",
                            f"{tmp}/stage.so", "-lm"], check=True)
            print(f"gcc -O2: {time.perf_counter() - t0:.0f} s")
            for name, fn in fns.items():
                E = ca.external(name, f"{tmp}/stage.so")
                err = float(ca.norm_inf(E(*args[name]) - fn(*args[name])))
                print(f"{name}: {_time(E, args[name], reps * 4) * 1e3:.3f} ms per stage "
                      f"(compiled; max difference to the virtual machine {err:.1e})")


# -- the climb ---------------------------------------------------------------------------------
#: IPOPT started from fatrop's end point without multipliers: a small barrier and small bound
#: pushes keep it at that point's optimum (with IPOPT's own mu_init = 0.1 it left the 50 mm
#: optimum for another one).
POLISH = {"mu_init": 1e-6, "bound_push": 1e-8, "bound_frac": 1e-8}


def _ms(v: float) -> str:
    return "-" if v != v else f"{v * 1000:.1f} ms"


def _solve(problem, opts, ws=None):
    """One solve; for fatrop also its own search-direction time (from its timing table, which
    goes to ``output_file``), per iteration."""
    fatrop = problem.backend.options.solver == "fatrop"
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "solver.log"
        res = problem.backend.solve({**opts, **({"output_file": log} if fatrop else {})},
                                    warm_start=ws)
        text = log.read_text() if fatrop and log.exists() else ""
    sol = problem.extract(res)
    s = dict(sol.summary)
    ev = sum(float(res.stats.get(k, 0.0)) for k in EVAL_KEYS)
    s["blasfeo"] = res.stats.get("blasfeo", "-")
    s["stage_variables"] = res.stats.get("stage_variables", "-")
    s["s_per_it_no_eval"] = (res.solve_seconds - ev) / max(res.iterations, 1)
    s["search_dir_per_it"] = search_dir_seconds(text) / max(res.iterations, 1)
    return sol, s


#: ``--jit``: CasADi compiles the derivatives that fatrop's nlpsol generates (gcc -O1)
JIT = ["backend.options.jit=true", "backend.options.compiler=shell",
       'backend.options.jit_options={flags = ["-O1"]}']


def point(sets, repeat, spec="runs/paper/nominal.toml", blasfeo="bundled", jit=False):
    from climbopt.problem.resolve import load_spec
    from climbopt.runs.problem import Problem

    pi = Problem(load_spec(spec, sets))
    pf = Problem(load_spec(spec, sets + ["backend.solver=fatrop", f"backend.blasfeo={blasfeo}"]
                           + (JIT if jit else [])))
    rows = {}
    for label, prob in (("ipopt cold", pi), ("fatrop cold", pf)):
        secs = []
        for _ in range(repeat):
            sol, s = _solve(prob, {"print_level": 0})
            secs.append(s["solve_seconds"])
        rows[label] = (s, statistics.median(secs), sol)
    si = rows["ipopt cold"][2]
    sf = rows["fatrop cold"][2]
    x_f, x_i = si.arrays["nlp_x"], sf.arrays["nlp_x"]  # both in the flat NLP's order
    for label, prob, ws, opts in (("fatrop warm<-ipopt", pf, {"x": x_f}, {}),
                                  ("ipopt warm<-fatrop", pi, {"x": x_i}, POLISH)):
        secs = []
        for _ in range(repeat):
            sol, s = _solve(prob, {"print_level": 0, **opts}, ws)
            secs.append(s["solve_seconds"])
        rows[label] = (s, statistics.median(secs), sol)
    ref = rows["ipopt cold"][0]["cot"]
    start = {"fatrop warm<-ipopt": ref, "ipopt warm<-fatrop": rows["fatrop cold"][0]["cot"]}
    stage_nx = rows["fatrop cold"][0].get("stage_variables", "?")
    print(f"point {' '.join(sets) or 'nominal'}: {stage_nx} variables (fatrop NLP), "
          f"{pi.structure.n_variables} (IPOPT NLP); fatrop's blasfeo: "
          f"{rows['fatrop cold'][0]['blasfeo']}")
    print("| run | status | return | iterations | solve s (median) | s/iteration without "
          "function evaluations | fatrop's search direction per iteration (its timing table) | "
          "CoT | rel. diff to IPOPT cold | rel. diff to the start's CoT |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, (s, sec, _) in rows.items():
        st = (f"{abs(s['cot'] - start[label]) / abs(start[label]):.1e}" if label in start
              else "-")
        print(f"| {label} | {s['status']} | {s['return_status']} | {s['iterations']} | "
              f"{sec:.3f} | {s['s_per_it_no_eval'] * 1000:.1f} ms | "
              f"{_ms(s['search_dir_per_it'])} | {s['cot']:.10g} | "
              f"{abs(s['cot'] - ref) / abs(ref):.1e} | {st} |")
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", action="store_true")
    ap.add_argument("--probe", action="store_true")
    ap.add_argument("--width", action="store_true", help="fatrop's cost against stage width")
    ap.add_argument("--jit", action="store_true",
                    help="fatrop's derivatives compiled by CasADi's JIT (gcc at every solve)")
    ap.add_argument("--stage-function", action="store_true",
                    help="what a condensed stage (collocation solved inside) costs to evaluate")
    ap.add_argument("--compile", action="store_true",
                    help="with --stage-function: also compile it with gcc (about 8 minutes)")
    ap.add_argument("--sweep", default="", help="comma-separated jump heights (m)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="spec override for every point (repeatable)")
    ap.add_argument("--blasfeo", default="bundled", choices=("bundled", "avx2"),
                    help="the blasfeo under fatrop (avx2: set up by python -m "
                         "climbopt_plugins.backends.fatrop_blasfeo); one per process")
    a = ap.parse_args()
    if a.stage_function:
        stage_function(a.compile)
        return
    if a.probe or a.width:
        from climbopt_plugins.backends import fatrop_blasfeo

        print(f"fatrop's blasfeo: {fatrop_blasfeo.activate(a.blasfeo)}")
        probe() if a.probe else width()
        return
    if a.sweep:
        for dy in a.sweep.split(","):
            point([f"task.jump_height={float(dy)}", *a.overrides], a.repeat,
                  blasfeo=a.blasfeo, jit=a.jit)
        return
    point((SMALL if a.small else []) + a.overrides, a.repeat, blasfeo=a.blasfeo, jit=a.jit)


if __name__ == "__main__":
    main()
