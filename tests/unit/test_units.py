"""climbopt.units: the NLP's scaled unit system against SI, dimension by dimension."""

from __future__ import annotations

import numpy as np
import pytest

from climbopt.units import DIMENSIONS, SI, UnitSystem

U = UnitSystem()  # 10 g, 1 cm, 10 ms


def test_defaults_are_ten_grams_one_centimetre_ten_milliseconds():
    assert (U.mass, U.length, U.time) == (1e-2, 1e-2, 1e-2)
    assert U.factor("kg") == 1e-2 and U.factor("m") == 1e-2 and U.factor("s") == 1e-2


def test_si_is_the_identity():
    for unit in DIMENSIONS:
        assert SI.factor(unit) == 1.0
        assert SI.to_internal(2.5, unit) == 2.5 == SI.to_si(2.5, unit)


@pytest.mark.parametrize("unit", sorted(DIMENSIONS))
def test_factor_is_the_product_of_the_base_units(unit):
    u = UnitSystem(mass=0.3, length=0.07, time=0.011)
    a, b, c = DIMENSIONS[unit]
    assert u.factor(unit) == pytest.approx(0.3**a * 0.07**b * 0.011**c, rel=1e-15)
    for value in (0.0, 1.0, -3.7, 1e-9):
        assert u.to_si(u.to_internal(value, unit), unit) == pytest.approx(value, rel=1e-15)


def test_derived_units_are_consistent():
    u = UnitSystem(mass=0.3, length=0.07, time=0.011)
    f = u.factor
    assert f("N") == pytest.approx(f("kg") * f("m") / f("s") ** 2, rel=1e-15)
    assert f("J") == pytest.approx(f("N") * f("m"), rel=1e-15) == f("N m")
    assert f("W") == pytest.approx(f("J") / f("s"), rel=1e-15)
    assert f("N s") == pytest.approx(f("N") * f("s"), rel=1e-15)
    assert f("N m s") == f("N m s/rad") == pytest.approx(f("N m") * f("s"), rel=1e-15)
    assert f("kg m^2") == pytest.approx(f("kg") * f("m") ** 2, rel=1e-15)
    assert f("m/s") == pytest.approx(f("m") / f("s"), rel=1e-15)
    assert f("m/s^2") == pytest.approx(f("m") / f("s") ** 2, rel=1e-15)
    assert f("rad/s") == pytest.approx(1 / f("s"), rel=1e-15)
    assert f("rad") == f("1") == 1.0


def test_gravity_in_internal_units():
    """g = 9.81 m/s^2 becomes 9.81 T^2 / L (the module's example): 0.0981 in cm and 10 ms."""
    assert U.to_internal(9.81, "m/s^2") == pytest.approx(9.81 * 1e-4 / 1e-2, rel=1e-15)
    assert U.to_si(U.to_internal(9.81, "m/s^2"), "m/s^2") == pytest.approx(9.81, rel=1e-15)


def test_to_si_takes_arrays():
    got = U.to_si(np.array([1.0, 2.0]), "kg m^2")
    np.testing.assert_allclose(got, [1e-6, 2e-6], rtol=1e-15)


def test_unknown_unit_lists_the_known_ones():
    with pytest.raises(ValueError, match="unknown unit 'furlong'") as e:
        U.factor("furlong")
    assert "kg m^2" in str(e.value) and "rad/s" in str(e.value)
    with pytest.raises(ValueError):
        U.to_internal(1.0, "N/m")


def test_unit_systems_are_frozen_values():
    with pytest.raises(AttributeError):
        U.mass = 1.0  # type: ignore[misc]
    assert UnitSystem() == U and hash(UnitSystem()) == hash(U)
