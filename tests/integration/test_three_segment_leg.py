"""The worked example of docs/plugins.md (examples/three_segment_leg.py): one file, under 50
lines, loaded through the single-file route (CLIMBOPT_PLUGINS_DIR), through the conformance
suite's morphology contracts (climbopt.testing), the small-task solve included."""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pytest

import climbopt
from climbopt.plugin.registry import DIR_VARIABLE, registry, reset_registry
from climbopt.testing import CONTRACTS

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "three_segment_leg.py"
CHECKS = CONTRACTS["climbopt_morphologies"]


@pytest.fixture(scope="module")
def three_segment_leg():
    """The example's model, loaded from its folder; the registry is reloaded afterwards."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(DIR_VARIABLE, str(EXAMPLE.parent))
        reset_registry()
        assert "three-segment-leg" in climbopt.plugins()["morphology"], registry().problems
        yield climbopt.morphology("three-segment-leg")
    reset_registry()


def test_example_is_one_short_file_without_inverse_kinematics():
    text = EXAMPLE.read_text()
    assert len(text.splitlines()) < 50
    for word in ("two_link_ik", "default_pose", "coordinates =", "atan", "acos"):
        assert word not in text, word


def test_example_is_a_file_plugin_with_the_tail_contacts(three_segment_leg):
    m = three_segment_leg
    info = registry().info("morphology", "three-segment-leg")
    assert info.package == str(EXAMPLE) and info.entry_point == "three_segment_leg"
    assert m.coordinates == ("x", "y", "phi", "alpha_A", "alpha_B", "alpha_D", "alpha_C")
    tail = climbopt.morphology("tail")
    assert m.contacts == tail.contacts and m.contact_groups == tail.contact_groups
    assert m.wall_points == tail.wall_points
    q = m.default_pose()
    np.testing.assert_allclose(m.point("foot", q), [0.0, -0.005], atol=1e-12)
    np.testing.assert_allclose(q[:3], [0.015, 0.0, 0.0], atol=1e-12)
    assert abs(m.point("tail_tip", q)[0]) < 1e-12


@pytest.mark.parametrize("check", CHECKS, ids=[f.__name__ for f in CHECKS])
def test_example_passes_the_morphology_contracts(check, three_segment_leg):
    arg = next(iter(inspect.signature(check).parameters))
    check(three_segment_leg if arg == "morphology_model" else three_segment_leg.name)
