"""A morphology plugin receives its Options: the [morphology] keys besides name, params and
pose, validated against its Options dataclass with field-named errors."""

from __future__ import annotations

import types
from dataclasses import dataclass

import pytest

from climbopt import hookimpl
from climbopt import options as opt
from climbopt.errors import SpecError
from climbopt.mechanics.builders import chain, elliptic_body, on_wall, placed
from climbopt.mechanics.declare import Contact, Declaration, Param, Pose
from climbopt.plugin import registry as reg_mod
from climbopt.plugin.interfaces import Morphology
from climbopt.problem.resolve import resolve, validate


@dataclass(frozen=True)
class ArmOptions:
    segments: int = opt.num(2, "", "leg segments", min=1, max=4)
    reach: float = opt.num(0.004, "m", "how far below the hip the tip touches the wall")


class OptArm(Morphology):
    """A body and a leg of ``segments`` rods whose tip touches the wall."""

    name = "opt-arm"
    Options = ArmOptions
    params = {"m": Param(0.01, "kg"), "l": Param(0.01, "m"), "g": Param(9.81, "m/s^2")}

    def declare(self, p):
        n = self.options.segments
        base, pts = elliptic_body("base", p["m"], p["l"], p["l"], {"c": (0.0, 0.0)})
        leg = chain("base", (0.0, 0.0), [f"a{i}" for i in range(n)], p["l"], p["m"] / n,
                    root="c", ends=[f"e{i}" for i in range(n)])
        return Declaration(base, leg.joints, {**pts, **leg.points},
                           (Contact("tip_x", "x", leg.tip),), {"tip": ("tip_x",)}, (leg.tip,),
                           leg.links,
                           pose=Pose(placed("c", 0.012, 0.0, "base")
                                     + on_wall(leg.tip, -self.options.reach),
                                     seed={f"a{i}": -0.4 for i in range(n)}))


@pytest.fixture
def with_arm(monkeypatch):
    mod = types.ModuleType("climbopt_test_opt_arm")
    mod.climbopt_morphologies = hookimpl(lambda: [OptArm])
    monkeypatch.setenv("CLIMBOPT_PLUGINS", "tail,stance_flight_stance,cot,collocation,casadi")
    monkeypatch.setattr(reg_mod, "_REGISTRY", reg_mod.load_registry(extra_modules=(mod,)))


def _err(data) -> SpecError:
    with pytest.raises(SpecError) as exc:
        validate(data)
    return exc.value


def test_options_reach_the_plugin(with_arm):
    s = validate({"morphology": {"name": "opt-arm", "segments": 3, "reach": 0.006}})
    assert s.morphology.options == ArmOptions(3, 0.006)
    m = resolve(s).model
    assert m.morph.options.segments == 3
    assert m.coordinates == ("x", "y", "phi", "a0", "a1", "a2")
    q = m.default_pose()
    assert m.point("e2", q)[1] == pytest.approx(-0.006, abs=1e-12)
    two = resolve(validate({"morphology": {"name": "opt-arm"}})).model
    assert two.morph.options == ArmOptions() and two.n == 5  # a model per options value
    assert m.n == 6


def test_options_round_trip_through_to_dict(with_arm):
    s = validate({"morphology": {"name": "opt-arm", "segments": 3}})
    d = s.to_dict()["morphology"]
    assert d == {"name": "opt-arm", "params": {}, "pose": None, "damped": None, "segments": 3,
                 "reach": 0.004}
    assert validate(s.to_dict()) == s


@pytest.mark.parametrize("key,value,words", [
    ("bogus", 1, ["unknown key", "name, params, pose, damped, reach, segments"]),
    ("segments", "three", ["must be an integer"]),
    ("segments", 9, ["<= 4"]),
    ("options", {"segments": 3}, ["unknown key"]),
])
def test_bad_options_name_the_field(with_arm, key, value, words):
    e = _err({"morphology": {"name": "opt-arm", key: value}})
    assert e.field == f"morphology.{key}"
    for w in words:
        assert w in e.message, e.message


def test_a_plugin_without_options_accepts_only_name_params_pose():
    e = _err({"morphology": {"name": "tail", "segments": 3}})
    assert e.field == "morphology.segments" and "allowed here: name, params, pose" in e.message


def test_unreachable_start_pose_is_a_spec_error():
    e = _err({"morphology": {"params": {"l_leg": 0.004}}})
    assert e.field == "morphology" and "cannot reach the targets" in e.message
