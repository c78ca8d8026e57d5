"""Why a run did not end optimal (climbopt.runs.explain.why): the lines under its status."""

from __future__ import annotations

from climbopt.runs.explain import why


def _infeasible(wall: str) -> dict:
    return {"status": "infeasible", "return_status": "Infeasible_Problem_Detected",
            "spec": {"limits": {"wall": wall}}}


def test_an_optimal_run_needs_no_reason():
    assert why({"status": "optimal"}) == []


def test_an_infeasible_wall_safe_run_names_the_papers_wall():
    """Kept out of the wall the nominal climb has no solution; the message names the switch
    that keeps only the foot and the tail tip out, still certified."""
    lines = why(_infeasible("shapes"))
    assert lines[0].startswith("why           Infeasible_Problem_Detected: ")
    assert "--set limits.wall=contact_points" in lines[1] and "certified" in lines[1]
    assert not any("limits.wall" in ln for ln in why(_infeasible("contact_points")))


def test_a_traceback_is_pointed_to(tmp_path):
    (tmp_path / "traceback.txt").write_text("Traceback ...")
    lines = why({"status": "failed", "return_status": "exception", "message": "boom"},
                tmp_path)
    assert any("boom" in ln for ln in lines)
    assert any(str(tmp_path / "traceback.txt") in ln for ln in lines)
