"""The scaling law (climbopt.studies.scaling) and the scaling file: exponents by unit, what
is scaled and what is not, bad input naming its key."""

from __future__ import annotations

import math

import pytest

from climbopt.errors import SpecError
from climbopt.problem.resolve import load_spec, resolve
from climbopt.studies import scaling
from climbopt.studies.scaling_study import load
from climbopt.units import UnitSystem

NOMINAL = "runs/paper/nominal.toml"


def _items(law: str, s: float) -> dict[str, float]:
    spec = load_spec(NOMINAL, ["task.stride_time_min=0.1", "task.stride_time_max=0.2"])
    out = scaling.overrides(spec, resolve(spec).model, scaling.LAWS[law], s)
    return {k: float(v) for k, v in (i.split("=") for i in out)}


def test_dynamic_similarity_scales_every_quantity_by_its_units():
    base, big = _items("dynamic", 1.0), _items("dynamic", 2.0)
    ratio = {k: big[k] / base[k] for k in base if base[k]}
    assert ratio["morphology.params.l_tail"] == pytest.approx(2.0)
    assert ratio["morphology.params.m_body"] == pytest.approx(8.0)
    assert ratio["morphology.params.r"] == pytest.approx(2.0 ** 4.5)  # N m s/rad: M L^2 T^-1
    assert ratio["morphology.pose.body_x"] == pytest.approx(2.0)
    assert ratio["task.jump_height"] == pytest.approx(2.0)
    for k in ("task.stride_time", "task.stride_time_min", "task.stride_time_max"):
        assert ratio[k] == pytest.approx(math.sqrt(2.0))
    assert ratio["limits.torque_max"] == pytest.approx(16.0)  # N m: M L^2 T^-2
    assert ratio["limits.power_max"] == pytest.approx(2.0 ** 3.5)
    assert ratio["limits.force_min.tail_x"] == pytest.approx(8.0)  # N
    assert "morphology.params.g" not in base  # gravity does not scale
    assert base["morphology.pose.pitch"] == big["morphology.pose.pitch"] == 0.0


@pytest.mark.parametrize("law,torque,power", [("muscle_stress", 3.0, 2.0),
                                              ("muscle_mass", 3.0, 3.0)])
def test_a_muscle_law_sets_the_limits_apart_from_their_units(law, torque, power):
    base, big = _items(law, 2.0 ** (1 / 3)), _items(law, 1.0)
    assert base["limits.torque_max"] / big["limits.torque_max"] == pytest.approx(
        2.0 ** (torque / 3))
    assert base["limits.power_max"] / big["limits.power_max"] == pytest.approx(
        2.0 ** (power / 3))
    assert base["morphology.params.m_leg"] / big["morphology.params.m_leg"] == pytest.approx(2)


def test_a_scaled_climbers_start_pose_stays_within_its_reach():
    spec = load_spec(NOMINAL)
    items = scaling.overrides(spec, resolve(spec).model, scaling.LAWS["dynamic"], 3.0)
    big = load_spec(NOMINAL, items)  # body_x 45 mm: out of the 9 g climber's 20 mm reach
    assert big.morphology.pose["body_x"] == pytest.approx(0.045)
    with pytest.raises(SpecError) as e:  # the reach is the legs', not a fixed number
        load_spec(NOMINAL, ["morphology.pose.body_x=0.045"])
    assert e.value.field == "morphology.pose.body_x"


def test_the_nlps_units_follow_the_climbers_size():
    assert UnitSystem.for_mass(0.0091) == UnitSystem()  # the paper's climber: the defaults
    big = UnitSystem.for_mass(0.0091 * 64)
    assert big.length == pytest.approx(0.04) and big.mass == pytest.approx(0.64)
    assert big.time == pytest.approx(0.02)


def test_unknown_units_and_laws_are_named():
    with pytest.raises(SpecError) as e:
        scaling.LAWS["dynamic"].exponent("furlong", "morphology.params.x")
    assert e.value.field == "morphology.params.x" and "furlong" in str(e.value)
    with pytest.raises(SpecError) as e:
        scaling.law("elastic")
    assert "dynamic" in str(e.value)


@pytest.mark.parametrize("text,field", [
    ('spec = "nominal.toml"\n[species]\nx = 0.01\n', "spec"),
    ('spec = "../nominal.toml"\nlaw = "elastic"\n[species]\nx = 0.01\n', "law"),
    ('spec = "../nominal.toml"\n[species]\nx = -0.01\n', "species.x"),
    ('spec = "../nominal.toml"\nspecies = {}\n', "species"),
    ('spec = "../nominal.toml"\nstride_time_range = [1.5, 2]\n[species]\nx = 0.01\n',
     "stride_time_range"),
    ('spec = "../nominal.toml"\ncolour = 1\n[species]\nx = 0.01\n', "colour"),
    ('spec = "../nominal.toml"\n[species]\nx = 0.01\n[measured.b]\nmass = 0.01\n'
     'jump_height = 0.05\njump_time = 0\n', "measured.b.jump_time"),
    ('spec = "../nominal.toml"\n[species]\nx = 0.01\n[measured.b]\nmass = 0.01\n'
     'velocity = -1\n', "measured.b.velocity"),
    ('spec = "../nominal.toml"\n[species]\nx = 0.01\n[measured.b]\nmass = 0.01\n'
     'velocity = 1\njump_time = 0.1\n', "measured.b"),
])
def test_bad_scaling_files_name_their_key(tmp_path, text, field):
    import shutil

    (tmp_path / "s").mkdir()
    shutil.copy(NOMINAL, tmp_path / "nominal.toml")
    (tmp_path / "s" / "study.toml").write_text(text)
    with pytest.raises(SpecError) as e:
        load(tmp_path / "s" / "study.toml")
    assert e.value.field == field, e.value


def test_the_shipped_scaling_file_loads():
    study = load("runs/scaling/species.toml")
    assert study.law.name == "muscle_stress" and len(study.species) == 5
    norberg, pileated = study.measured  # the paper's nominal stride: 66 mm in 0.1375 s
    assert norberg["velocity"] == pytest.approx(0.066 / 0.1375)
    # the paper's fastest jump, given as a velocity only (Sec. IV-A)
    assert (pileated["mass_kg"], pileated["velocity"]) == (0.3, 1.4)
