"""Spec validation: one case per rule (the issue's list). Every error names its field."""

from __future__ import annotations

import math

import pytest

import climbopt
from climbopt.errors import SpecError
from climbopt.problem.resolve import load_spec, validate
from climbopt.problem.spec import apply_overrides


def _err(data, overrides=()) -> SpecError:
    with pytest.raises(SpecError) as ei:
        validate(apply_overrides(data, overrides))
    return ei.value


def test_empty_spec_is_the_nominal_climb():
    s = validate({})
    assert s.task.jump_height == 0.066 and s.task.stride_time == 0.1375
    assert (s.morphology.name, s.phases.name, s.objective.name) == ("tail",
                                                                    "stance-flight-stance", "cot")
    assert (s.transcription.name, s.backend.name) == ("collocation", "casadi")
    assert s.transcription.options.degree == 3 and s.transcription.options.points == "legendre"
    assert s.segments_per_phase(3) == (10, 10, 10)


def test_spec_is_frozen():
    s = validate({})
    with pytest.raises(AttributeError):
        s.task.jump_height = 1.0  # type: ignore[misc]


def test_nominal_spec_file_loads():
    s = load_spec("runs/nominal.toml")
    assert s.experiment.name == "nominal" and s.limits.force_min == {"tail_x": 1e-6}
    assert s.limits.power_at == "link"


def test_the_main_job_is_the_printed_reading_with_power_at_the_link():
    """runs/nominal.toml and the printed reading (runs/paper/nominal.toml, the study's base)
    differ in the power reading alone (and their experiment's name)."""
    main, printed = load_spec("runs/nominal.toml"), load_spec("runs/paper/nominal.toml")
    assert printed.limits.power_at == "motor" and printed.experiment.name == "nominal-printed"
    a, b = main.to_dict(), printed.to_dict()
    for d in (a, b):
        d.pop("experiment")
    b["limits"]["power_at"] = "link"
    assert a == b


def test_unknown_section():
    e = _err({"taks": {}})
    assert e.field == "taks" and "task" in str(e)


def test_unknown_key_lists_allowed():
    e = _err({"task": {"jump_heigth": 0.05}})
    assert e.field == "task.jump_heigth" and "jump_height" in str(e)


def test_unknown_plugin_option():
    e = _err({"transcription": {"name": "collocation", "order": 2}})
    assert e.field == "transcription.order" and "degree" in str(e)


@pytest.mark.parametrize("section,key,value", [
    ("task", "jump_height", "high"), ("limits", "torque_max", True),
    ("phases", "segments", 2.5), ("transcription", "points", 3),
])
def test_wrong_type(section, key, value):
    e = _err({section: {key: value}})
    assert e.field == f"{section}.{key}"


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_nan_and_infinite_numbers(value):
    e = _err({"task": {"stride_time": value}})
    assert e.field == "task.stride_time" and "finite" in str(e)


def test_nan_in_morphology_params():
    e = _err({"morphology": {"params": {"l_tail": math.nan}}})
    assert e.field == "morphology.params.l_tail"


@pytest.mark.parametrize("field,value", [
    ("task.jump_height", 0.0), ("task.jump_height", -0.01), ("task.stride_time", 0.0),
    ("limits.torque_max", -1.0), ("limits.power_max", 0.0),
])
def test_non_positive_task_and_limits(field, value):
    sec, key = field.split(".")
    e = _err({sec: {key: value}})
    assert e.field == field and "> 0" in str(e)


@pytest.mark.parametrize("param", ["m_body", "m_leg", "m_tail", "a", "b", "l_leg", "l_tail",
                                   "g"])
def test_non_positive_masses_and_lengths(param):
    e = _err({"morphology": {"params": {param: 0.0}}})
    assert e.field == f"morphology.params.{param}"


def test_damping_may_be_zero_not_negative():
    validate({"morphology": {"params": {"r": 0.0}}})
    assert _err({"morphology": {"params": {"r": -1e-5}}}).field == "morphology.params.r"


def test_unknown_morphology_param():
    e = _err({"morphology": {"params": {"mass": 1.0}}})
    assert e.field == "morphology.params.mass" and "m_body" in str(e)


@pytest.mark.parametrize("segments", [0, -3, [10, 0, 10], 401])
def test_segment_counts(segments):
    assert _err({"phases": {"segments": segments}}).field == "phases.segments"


def test_segments_list_one_per_phase():
    assert validate({"phases": {"segments": [4, 10, 8]}}).segments_per_phase(3) == (4, 10, 8)
    e = _err({"phases": {"segments": [4, 10]}})
    assert e.field == "phases.segments" and "push" in str(e)


@pytest.mark.parametrize("section,kind", [
    ("morphology", "morphology"), ("phases", "phases"), ("objective", "objective"),
    ("transcription", "transcription"), ("backend", "backend"),
])
def test_unknown_plugin_lists_registered(section, kind):
    e = _err({section: {"name": "no-such-plugin"}})
    assert e.field == f"{section}.name"
    for name in climbopt.plugins()[kind]:
        assert name in str(e)


def test_power_limit_choices():
    assert validate({"limits": {"power_limit": "total"}}).limits.power_limit == "shared"
    assert validate({"limits": {"power_limit": "shared"}}).limits.power_limit == "shared"
    e = _err({"limits": {"power_limit": "some"}})
    assert e.field == "limits.power_limit" and "per_actuator" in str(e)


def test_force_bound_on_unknown_constraint():
    e = _err({"limits": {"force_min": {"foot_z": 0.0}}})
    assert e.field == "limits.force_min.foot_z" and "tail_x" in str(e)


def test_pose_length():
    e = _err({"morphology": {"pose": [0.0, 0.0, 0.0]}})
    assert e.field == "morphology.pose" and "alpha_C" in str(e)


def test_initial_guess_strategy_and_from(tmp_path):
    e = _err({"initial_guess": {"strategy": "random"}})
    assert e.field == "initial_guess.strategy" and "default" in str(e)
    e = _err({"initial_guess": {"from": str(tmp_path)}})
    assert e.field == "initial_guess.from"


def test_set_override_applies_with_validation():
    s = validate(apply_overrides({}, ["task.jump_height=0.05", "phases.segments=[3, 4, 5]",
                                      "backend.options.max_iter=50"]))
    assert s.task.jump_height == 0.05 and s.segments_per_phase(3) == (3, 4, 5)
    assert s.backend.options.options["max_iter"] == 50
    assert _err({}, ["task.jump_height=-1"]).field == "task.jump_height"


@pytest.mark.parametrize("item", ["task", "task.jump_height", "nosuch.key=1", ".x=1"])
def test_malformed_set(item):
    with pytest.raises(SpecError) as ei:
        apply_overrides({}, [item])
    assert "--set" in ei.value.field


def test_malformed_toml(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[task\njump_height = 0.05\n")
    with pytest.raises(SpecError) as ei:
        load_spec(p)
    assert ei.value.field == "spec" and "malformed" in str(ei.value)


def test_missing_file(tmp_path):
    with pytest.raises(SpecError):
        load_spec(tmp_path / "none.toml")


def test_spec_hash_ignores_experiment_name():
    a, b = validate({"experiment": {"name": "a"}}), validate({"experiment": {"name": "b"}})
    assert a.hash() == b.hash() != validate({"task": {"jump_height": 0.05}}).hash()


def test_spec_hash_ignores_the_solvers_time_budget():
    """``backend.options.max_wall_time`` / ``max_cpu_time`` bound how long a solve may take, not
    the problem: a study may add them without losing the points it has (the resume key), and a
    point that ran out of time is solved again only under a larger budget (sweep resume)."""
    base = validate({"backend": {"options": {"max_iter": 2000}}})
    for key in ("max_wall_time", "max_cpu_time"):
        timed = validate({"backend": {"options": {"max_iter": 2000, key: 600.0}}})
        assert timed.hash() == base.hash()
        assert timed.to_dict()["backend"]["options"][key] == 600.0  # still recorded
    assert validate({"backend": {"options": {"max_iter": 100}}}).hash() != base.hash()
