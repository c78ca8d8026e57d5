"""tools/check_readme.py's comparison (no solve): figures must match, times only within a
factor, round-off below 1e-12 is noise; the README's quoted blocks are found."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("check_readme", ROOT / "tools/check_readme.py")
check = importlib.util.module_from_spec(spec)
spec.loader.exec_module(check)

QUOTED = ["status        optimal  (Solve_Succeeded)",
          "solve         46 iterations, 0.36 s (build 0.17 s); 2403 variables",
          "re-simulation body 1.38e-05 m; impact 3.6e-14",
          "saved         runs/out/nominal/<time>-<spec hash>"]


def test_times_within_a_factor_and_round_off_are_noise():
    fresh = ["status        optimal  (Solve_Succeeded)",
             "solve         46 iterations, 0.71 s (build 0.09 s); 2403 variables",
             "re-simulation body 1.38e-05 m; impact 1.1e-14",
             "saved         /tmp/x"]
    assert check.diff_lines(QUOTED, fresh) == []


def test_the_paths_of_a_run_are_not_compared():
    """The ``saved`` and ``solver log`` lines name the run's folder, which differs per run."""
    quoted = ["solver log    runs/out/nominal/<time>-<spec hash>/ipopt.log",
              "saved         runs/out/nominal/<time>-<spec hash>"]
    fresh = ["solver log    /tmp/tmpz0gkh25p/nominal/ipopt.log", "saved         /tmp/x"]
    assert check.diff_lines(quoted, fresh) == []


def test_a_changed_figure_or_slow_time_disagrees():
    fresh = ["status        optimal  (Solve_Succeeded)",
             "solve         47 iterations, 0.36 s (build 0.17 s); 2403 variables",
             "re-simulation body 1.38e-05 m; impact 1.1e-14"]
    assert len(check.diff_lines(QUOTED, fresh)) == 1
    slow = ["status        optimal  (Solve_Succeeded)",
            "solve         46 iterations, 3.60 s (build 0.17 s); 2403 variables",
            "re-simulation body 1.38e-05 m; impact 1.1e-14"]
    assert len(check.diff_lines(QUOTED, slow)) == 1
    assert check.diff_lines(QUOTED, slow, time_factor=20) == []


def test_joint_names_are_words_and_compared():
    """The work-shares line names the joints in words (the morphology's labels); a README
    that still says ``alpha_A`` disagrees with the printout."""
    fresh = ["work shares   hip A 0.58  knee B 0.36  tail C 0.06"]
    assert check.diff_lines(fresh, fresh) == []
    assert len(check.diff_lines(["work shares   alpha_A 0.58  alpha_B 0.36  alpha_C 0.06"],
                                fresh)) == 1
    readme = (ROOT / "README.md").read_text()
    (line,) = [ln for ln in check.nominal_block(readme) if ln.startswith("work shares")]
    assert check.NUMBER.sub("#", line).split() == check.NUMBER.sub("#", fresh[0]).split(), line


def test_readme_blocks_are_found():
    readme = (ROOT / "README.md").read_text()
    block = check.nominal_block(readme)
    assert block[0].startswith("status") and any(ln.startswith("solve") for ln in block)
    table = check.compare_table(readme)
    assert set(table) == {"collocation x casadi", "collocation x pyomo",
                          "multiple_shooting x casadi", "multiple_shooting x pyomo"}


def test_compare_rows():
    quoted = {"multiple_shooting x pyomo": ["optimal", "12.73", "69", "0.84", "3.49",
                                            "3003 / 2706", "1.1e-4"]}
    printed = ("multiple_shooting pyomo   optimal            12.73    77     0.74     6.82   "
               "3003   2706  1.0e-08  1.08e-04")
    problems = check.diff_compare(quoted, printed)
    assert len(problems) == 1 and "iterations 69; prints 77" in problems[0]


def test_the_refinement_levels_are_matched_level_by_level():
    """Several lines start with ``level``: each is compared with the same level's line."""
    quoted = ["level 0       2754 variables, 0 segments refined: optimal, CoT 3.527, 223 it",
              "level 1       3498 variables, 11 segments refined: optimal, CoT 3.816, 34 it"]
    assert check.diff_lines(quoted, list(quoted)) == []
    moved = [quoted[0], quoted[1].replace("3.816", "3.9")]
    assert len(check.diff_lines(quoted, moved)) == 1
    assert len(check.diff_lines(quoted, quoted[:1])) == 1  # a level the run did not print
