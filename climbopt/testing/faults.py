"""Fault injection for tests of the sweep machinery (not used by any command).

``die_on(hashes)`` is a point function for :func:`climbopt.studies.sweep.run_sweep` that kills its
own worker process (SIGKILL, as the OOM killer would) whenever it is given a point whose resolved
spec hash is in ``hashes``, and solves every other point normally. ``die`` kills the worker
that runs it, ``answer`` returns its argument: the two tasks of the executor tests.
"""

from __future__ import annotations

import functools
import os
import signal


def _die_or_solve(hashes: frozenset[str], spec, folder: str, warm_folder: str | None):
    from climbopt.studies.sweep import solve_point

    if spec.hash() in hashes:
        os.kill(os.getpid(), signal.SIGKILL)
    return solve_point(spec, folder, warm_folder)


def die_on(hashes) -> functools.partial:
    return functools.partial(_die_or_solve, frozenset(hashes))


def die() -> None:
    """Kill the calling worker process (SIGKILL)."""
    os.kill(os.getpid(), signal.SIGKILL)


def answer(x: int) -> int:
    return x
