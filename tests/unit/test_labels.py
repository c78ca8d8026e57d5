"""Readable joint names and axis labels with units (climbopt.labels), the TOML writer."""

from __future__ import annotations

import tomllib

import pytest

from climbopt.labels import axis_label, joint_label, metric_label, spans_decades
from climbopt.tomlw import dumps


@pytest.mark.parametrize("name, words", [("alpha_A", "hip A"), ("alpha_B", "knee B"),
                                         ("alpha_C", "tail C"), ("alpha_D", "ankle D"),
                                         ("alpha_E", "joint E"), ("theta_wing", "theta wing")])
def test_joint_label(name, words):
    assert joint_label(name) == words


def test_axis_labels_have_units():
    assert axis_label("task.jump_height") == ("jump height (mm)", 1e3)
    assert axis_label("morphology.params.r") == ("damping r (N m s/rad)", 1.0)
    assert axis_label("morphology.params.l_foo", "m") == ("l foo (m)", 1.0)
    assert metric_label("cot") == "CoT"
    assert spans_decades([0.5e-4, 1e-4, 2e-4, 4e-4, 1e-3]) is True
    assert spans_decades([0.04, 0.1]) is False


def test_toml_writer_round_trips():
    d = {"a": {"x": 1, "y": [1, 2], "s": "q", "n": None, "f": 1.5e-6,
               "t": {"k": 1}, "big": {"p": 1.0, "q": 2.0, "r": 3.0, "s": 4.0, "t": 5.0}},
         "sweep": {"points": [{"index": 0, "task.jump_height": 0.04}]}}
    back = tomllib.loads(dumps(d))
    assert back["a"]["big"]["t"] == 5.0 and back["a"]["t"] == {"k": 1}
    assert "n" not in back["a"] and back["a"]["f"] == 1.5e-6
    assert back["sweep"]["points"][0]["task.jump_height"] == 0.04
