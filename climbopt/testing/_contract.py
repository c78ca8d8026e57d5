"""Which hook specification each conformance test covers (read by the meta-test)."""

from __future__ import annotations

from collections.abc import Callable

#: hook name (climbopt.plugin.hookspecs) -> the conformance tests of plugins registered through it
CONTRACTS: dict[str, list[Callable]] = {}


def contract(hook: str):
    """Mark a test function as part of the conformance contract of ``hook``."""

    def mark(fn):
        CONTRACTS.setdefault(hook, []).append(fn)
        fn.climbopt_contract = hook
        return fn

    return mark
