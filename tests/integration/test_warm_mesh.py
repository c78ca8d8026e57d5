"""``initial_guess.from`` a run on another mesh (a sweep's continuation from a certified, refined
neighbour; a run at other torque pieces): its nodes are interpolated onto this NLP and the solve
starts there, once, whatever ``initial_guess.strategy`` names; ``best`` does not re-solve the
named guesses from scratch and lose the start."""

from __future__ import annotations

import climbopt
from climbopt.problem.resolve import load_spec

PRINTED = "runs/paper/nominal.toml"
SMALL = ["accuracy.mesh=paper", "task.jump_height=0.04", "task.stride_time=0.14",
         "backend.options.print_level=0"]


def test_a_start_from_another_mesh_is_used_under_best(tmp_path):
    coarse = load_spec(PRINTED, SMALL + ["phases.segments=3", "initial_guess.strategy=default"])
    sol, folder = climbopt.run(coarse, out=tmp_path / "coarse", track=False, figures=False,
                               sensitivity=False)
    assert sol.summary["status"] == "optimal"
    finer = load_spec(PRINTED, SMALL + ["phases.segments=4", f'initial_guess.from="{folder}"'])
    assert finer.initial_guess.strategy == "best"
    warm, _ = climbopt.run(finer, out=tmp_path / "finer", track=False, figures=False,
                           sensitivity=False)
    s = warm.summary
    assert s["status"] == "optimal"
    assert "guesses" not in s  # one solve, from the interpolated start
