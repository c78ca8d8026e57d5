"""The plugin conformance suite (climbopt.testing) over every registered plugin: the built-ins
and the in-repo example package (examples/climbopt-displaced-joints) when it is installed.

The suite lives in climbopt.testing so that a plugin package runs the same tests in its own CI
(docs/plugins.md). The meta-test below fails when a hook specification has no conformance test.
"""

from __future__ import annotations

import inspect

import pluggy

from climbopt.plugin import hookspecs
from climbopt.testing import *  # noqa: F403
from climbopt.testing import CONTRACTS, TESTS


def _hook_names() -> list[str]:
    marker = pluggy.HookspecMarker("climbopt").project_name + "_spec"
    return [n for n, f in inspect.getmembers(hookspecs, inspect.isfunction)
            if hasattr(f, marker)]


def test_every_hook_specification_has_a_conformance_test():
    hooks = _hook_names()
    assert hooks, "no hook specifications found in climbopt.plugin.hookspecs"
    assert set(hooks) == set(hookspecs.KINDS.values())
    missing = [h for h in hooks if not CONTRACTS.get(h)]
    assert not missing, f"hook specifications without a conformance test: {missing}"
    unknown = set(CONTRACTS) - set(hooks)
    assert not unknown, f"contracts for hooks that do not exist: {unknown}"
    # every contract test is collected here (imported into this module)
    here = globals()
    for hook, tests in CONTRACTS.items():
        for fn in tests:
            assert fn.__name__ in TESTS and here.get(fn.__name__) is fn, (hook, fn.__name__)


def test_example_displaced_joints_at_zero_offsets_is_the_tail():
    """The in-repo example (when installed): its defaults reproduce the tail morphology."""
    import numpy as np
    import pytest

    import climbopt

    if "displaced-joints" not in climbopt.plugins()["morphology"]:
        pytest.skip("pip install -e examples/climbopt-displaced-joints")
    d, t = climbopt.morphology("displaced-joints"), climbopt.morphology("tail")
    np.testing.assert_array_equal(d.default_pose(), t.default_pose())
    q = t.default_pose() + 0.1
    qd = np.linspace(-1.0, 1.0, t.n)
    np.testing.assert_allclose(d.mass_matrix(q), t.mass_matrix(q), rtol=1e-14, atol=0)
    np.testing.assert_allclose(d.f_cg(q, qd), t.f_cg(q, qd), rtol=1e-12, atol=1e-16)
