"""Experiment names: folder names under runs/out/ and MLflow experiments (``[experiment]
name``), checked by :func:`check_experiment_name` (re-exported by climbopt.problem.spec)."""

from __future__ import annotations

from climbopt.errors import SpecError

NAME_MAX = 100
_NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-+= ")


def check_experiment_name(name: str) -> str:
    """An experiment name is a folder name under runs/out/ and an MLflow experiment: 1-100
    letters, digits, spaces and ``. _ - + =``, not starting with a dot or a space, no
    separator, no ``..``."""
    if not name or not name.strip():
        raise SpecError("experiment.name", "must not be empty")
    if len(name) > NAME_MAX:
        raise SpecError("experiment.name", f"must be at most {NAME_MAX} characters; got "
                        f"{len(name)}")
    bad = sorted({c for c in name if c not in _NAME_CHARS})
    if bad:
        raise SpecError("experiment.name", f"holds {', '.join(map(repr, bad))}; allowed: "
                        "letters, digits, spaces and . _ - + = (no path separators)")
    if name[0] in ". " or name[-1] == " " or ".." in name:
        raise SpecError("experiment.name", f"must not start with a dot or a space, end with a "
                        f"space or hold '..'; got {name!r}")
    return name
