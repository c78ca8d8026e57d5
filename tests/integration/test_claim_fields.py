"""Every claim of runs/paper/claims.toml names fields that real summaries hold: the claims'
runs, solved on the small fixture (3 torque pieces, dy = 40 mm, dt = 0.14 s), give every run
claim a verdict (met or not, never undecided), and their summaries as sweep rows give every
sweep claim one. Whether the claims are met here says nothing: the task is not the paper's."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from climbopt.problem.resolve import load_spec
from climbopt.runs.runner import run
from climbopt.studies.claims import evaluate, load_claims
from climbopt.testing.fixtures import PAPER_SETS

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["phases.segments=3", "task.jump_height=0.04", "task.stride_time=0.14", *PAPER_SETS]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    claims = load_claims(ROOT / "runs" / "paper" / "claims.toml")
    tmp = tmp_path_factory.mktemp("claims")
    summaries, folders = {}, {}
    for name in ("nominal", "no_tail", "torque2"):  # the warm start's source first
        src = claims.runs[name]
        warm = ([f'initial_guess.from="{folders[src.warm_from]}"'] if src.warm_from else [])
        sol, folders[name] = run(load_spec(src.path, [*SMALL, *src.set, *warm]),
                                 out=tmp / name, track=False, figures=False)
        summaries[name] = sol.summary
    return claims, summaries


def test_every_run_claim_reads_real_fields(study):
    claims, summaries = study
    for name, s in summaries.items():
        assert s["status"] == "optimal", (name, s["return_status"])
    for c in claims.claims:
        if c.measure.run is not None:
            v = evaluate(c, summaries)
            assert v.met is not None and isinstance(v.measured, float), (c.id, v.why)


def test_every_sweep_claim_reads_real_fields(study):
    claims, summaries = study
    sweeps = {}
    for name, src in claims.sweeps.items():
        rows = []
        for i, x in enumerate((0.5, 0.8, 1.0, 1.2)):  # the small optimum, relabelled
            s = copy.deepcopy(summaries["nominal"])
            node = s["spec"]
            *path, last = src.x.split(".")
            for part in path:
                node = node.setdefault(part, {})
            node[last] = x * (0.083 if name == "jump_height" else 2e-4)
            s["cot"] += i
            rows.append(s)
        sweeps[name] = rows
    for c in claims.claims:
        if c.measure.sweep is not None:
            v = evaluate(c, {}, sweeps)
            assert v.met is not None or "no point at" in v.why, (c.id, v.why)
