"""Why a run did not end optimal, in one or two lines for the person at the keyboard.

:func:`why` reads a run's summary (and its folder, for ``traceback.txt``) and says what the
solver returned and what that usually means: a missing solver with its install command, an
exception's message with the path of its traceback, or IPOPT's return status and its common
cause. The CLI prints it under the status line of every non-optimal run, and ``compare`` and
``--multistart`` beside their tables.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: IPOPT return statuses -> what they usually mean for a climb
CAUSES = {
    "Infeasible_Problem_Detected": "IPOPT found no point that meets the constraints from this "
    "start (a local verdict): the task may ask for more than the limits allow",
    "Restoration_Failed": "IPOPT's feasibility restoration failed: the limits are probably too "
    "tight for the task, or the start is far from feasible",
    "Not_Enough_Degrees_Of_Freedom": "more equality constraints than free variables",
    "Maximum_Iterations_Exceeded": "the iteration limit was reached; raise "
    "backend.options.max_iter or start closer (initial_guess)",
    "Maximum_CpuTime_Exceeded": "the CPU-time limit was reached",
    "Maximum_WallTime_Exceeded": "the wall-time limit was reached",
    "Solved_To_Acceptable_Level": "only IPOPT's acceptable tolerance was met",
    "Search_Direction_Becomes_Too_Small": "IPOPT's steps became too small to make progress",
    "Diverging_Iterates": "the iterates diverged (unbounded variables?)",
    "Invalid_Number_Detected": "a NaN or infinity appeared in a function or derivative",
    "Error_In_Step_Computation": "the linear solver failed to compute a step",
    "User_Requested_Stop": "the solve was stopped",
}


def why(summary: dict[str, Any], folder: Path | str | None = None) -> list[str]:
    """One or two lines saying why ``summary`` is not an optimal solve ([] when it is)."""
    status = summary.get("status")
    if status == "optimal":
        return []
    rs = summary.get("return_status") or ""
    msg = str(summary.get("message") or "").strip()
    lines = []
    if status == "killed":
        return [f"why           {msg or 'interrupted'}"]
    if rs and rs != "exception":
        cause = CAUSES.get(rs, "see the solver log")
        lines.append(f"why           {rs}: {cause}")
        limits = (summary.get("spec") or {}).get("limits") or {}
        if status == "infeasible" and limits.get("wall") == "shapes":
            lines.append("              every declared shape (the body, every joint) is kept out "
                         "of the wall; --set limits.wall=contact_points keeps the foot and the "
                         "tail tip only, as the paper does, still certified (docs/accuracy.md, "
                         "\"The wall\")")
    if msg:
        first, _, rest = msg.partition("Install")
        lines.append(f"why           {first.strip().rstrip(';').strip()}")
        if rest:
            lines.append(f"install       {_command(rest)}")
    if folder is not None:
        tb = Path(folder) / "traceback.txt"
        if tb.is_file():
            lines.append(f"traceback     {tb}")
        elif status != "optimal" and (Path(folder) / "ipopt.log").is_file() and not msg:
            lines.append(f"solver log    {Path(folder) / 'ipopt.log'}")
    if not lines:
        lines.append(f"why           {status} (no message recorded)")
    return lines


def install_hint(message: str) -> str | None:
    """The install command in a backend's message, if it gives one."""
    _, found, rest = str(message or "").partition("Install")
    return _command(rest) if found else None


def _command(rest: str) -> str:
    import re

    return re.sub(r"^\s*(\([^)]*\))?\s*:?\s*", "", rest).strip()
