"""Readable joint names and axis labels with units (climbopt.labels), the TOML writer."""

from __future__ import annotations

import tomllib

import pytest

from climbopt.labels import axis_label, joint_label, metric_label, spans_decades, work_shares
from climbopt.tomlw import dumps


@pytest.mark.parametrize("name, words", [("alpha_A", "joint A"), ("alpha_E", "joint E"),
                                         ("theta_wing", "theta wing")])
def test_joint_label_without_the_morphologys_words(name, words):
    assert joint_label(name) == words
    assert joint_label(name, {"alpha_B": "knee B"}) == words


@pytest.mark.parametrize("morphology, words", [
    ("tail", {"alpha_A": "hip A", "alpha_B": "knee B", "alpha_C": "tail C"}),
    ("ankle", {"alpha_A": "hip A", "alpha_B": "knee B", "alpha_D": "ankle D"}),
    ("displaced-joints", {"alpha_A": "hip A", "alpha_B": "knee B", "alpha_C": "tail C"})])
def test_joint_labels_come_from_the_morphology(morphology, words):
    import climbopt

    m = climbopt.morphology(morphology)
    assert {a: joint_label(a, m.joint_labels) for a in m.actuated} == words


def test_work_shares_line():
    s = {"work_fraction": {"alpha_A": 0.581, "alpha_B": 0.36, "alpha_C": 0.059},
         "joint_labels": {"alpha_A": "hip A", "alpha_B": "knee B", "alpha_C": "tail C"}}
    assert work_shares(s) == "hip A 0.58  knee B 0.36  tail C 0.06"
    assert work_shares({"work_fraction": {"alpha_A": 1.0}}, " / ") == "joint A 1.00"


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
