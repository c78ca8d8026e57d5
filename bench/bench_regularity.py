"""Is the optimum regular? IPOPT's answer on the small fixture (the printed reading, 3 torque
pieces a phase, dy = 40 mm, the default guess, at most 400 iterations), then at that point the
active constraint Jacobian's smallest singular values (LICQ: near zero means dependent rows),
the rows that carry the smallest one, and the largest multipliers with their rows' tags
(docs/accuracy.md, "Where it is: the zero-force lift-off").

    .venv/bin/python bench/bench_regularity.py --set transcription.intervals=2
    .venv/bin/python bench/bench_regularity.py --set 'transcription.points="radau"'

A row or bound is active as the sensitivities take it (``climbopt.runs.kkt.active_set``): an
equality, or a multiplier above 1e-6 of the largest.
Prints plain text; nothing is written or tracked.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

SMALL = ["accuracy.mesh=paper", "initial_guess.strategy=default", "phases.segments=3",
         "task.jump_height=0.04", "backend.options.print_level=0",
         "backend.options.max_iter=400"]


def main(argv=None) -> None:
    from climbopt.problem.resolve import load_spec
    from climbopt.runs.kkt import active_set, parts_at
    from climbopt.runs.problem import Problem

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    pb = Problem(load_spec("runs/paper/nominal.toml", SMALL + a.sets))
    t0 = time.perf_counter()
    sol = pb.solve()
    s = sol.summary
    cot = f"{s['cot']:.4f}" if s.get("cot") is not None else "-"
    print(f"{' '.join(a.sets) or '(small fixture)'}: {s['status']}, {s['iterations']} "
          f"iterations, CoT {cot}, {time.perf_counter() - t0:.1f} s")
    x, lam_x, lam_g = (np.asarray(sol.arrays[k], float)
                       for k in ("nlp_x", "nlp_lam_x", "nlp_lam_g"))
    parts = parts_at(pb, x, lam_g, second=True)
    rows, fixed = active_set(parts, lam_x, lam_g)  # the sensitivities' active set
    J = parts["J"].tocsr()[rows][:, ~fixed].toarray()
    U, S, _ = np.linalg.svd(J, full_matrices=False)
    tag = {r: c.tag for c in pb.structure.constraints if c.rows is not None for r in c.rows}
    idx = np.flatnonzero(rows)
    print(f"active rows {rows.sum()}, free variables {(~fixed).sum()}")
    print("smallest singular values: " + " ".join(f"{v:.2e}" for v in S[-6:]))
    top = np.argsort(-np.abs(U[:, -1]))[:6]
    print("rows of the smallest: " + "; ".join(f"{tag.get(idx[i], '?')} {U[i, -1]:+.2f}"
                                                 for i in top))
    big = np.argsort(-np.abs(lam_g))[:6]
    print("largest multipliers: " + "; ".join(f"{tag.get(i, '?')} {lam_g[i]:.2e}" for i in big))


if __name__ == "__main__":
    main()
