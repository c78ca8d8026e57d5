"""climbopt.options: validating a TOML table against a frozen dataclass schema (bounds, strict
minimum, Literal, unions, tables and lists), and a SpecError naming the field for everything
else. The spec's own rules are tested through climbopt.problem.spec in test_spec.py."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

import pytest

from climbopt.errors import SpecError
from climbopt.options import as_dict, build, check_value, num


@dataclasses.dataclass(frozen=True)
class Inner:
    k: int = num(1, "1", "a count", min=1, max=5)


@dataclasses.dataclass(frozen=True)
class Schema:
    length: float = num(0.1, "m", "a length", min=0.0, strict=True)
    ratio: float = num(0.5, "1", "a fraction", min=0.0, max=1.0)
    count: int = num(3, "1", "segments", min=1, max=400)
    mode: Literal["fast", "exact"] = "fast"
    name: str = "x"
    flag: bool = False
    limit: float | None = None
    either: int | str = 0
    table: dict[str, float] = dataclasses.field(default_factory=dict)
    items: tuple[int, ...] = ()
    anything: Any = None

    def __post_init__(self):
        if self.mode == "exact" and self.count > 100:
            raise ValueError("exact mode needs count <= 100")


def _err(table) -> SpecError:
    with pytest.raises(SpecError) as e:
        build(Schema, table, "sec")
    return e.value


def test_defaults_and_conversion():
    s = build(Schema, {}, "sec")
    assert s == Schema()
    s = build(Schema, {"length": 2, "count": 4.0, "items": [1, 2], "table": {"a": 1}}, "sec")
    assert s.length == 2.0 and isinstance(s.length, float)
    assert s.count == 4 and isinstance(s.count, int)  # 4.0 is an integer
    assert s.items == (1, 2) and s.table == {"a": 1.0}


def test_unknown_key_names_the_field_and_lists_the_allowed_ones():
    e = _err({"lenght": 1.0})
    assert e.field == "sec.lenght"
    for key in ("length", "ratio", "mode", "table"):
        assert key in e.message


@pytest.mark.parametrize("key,value,says", [
    ("length", 0.0, "> 0 m"),  # strict minimum: the bound itself is refused
    ("length", -1e-9, "> 0 m"),
    ("ratio", -0.1, ">= 0"),
    ("ratio", 1.5, "<= 1"),
    ("count", 0, ">= 1"),
    ("count", 401, "<= 400"),
    ("count", 2.5, "integer"),
    ("count", True, "integer"),  # a bool is not a number
    ("length", "long", "a number (m)"),
    ("length", math.nan, "finite"),
    ("length", math.inf, "finite"),
    ("mode", "slow", "'fast', 'exact'"),
    ("name", 3, "string"),
    ("flag", 1, "true or false"),
    ("limit", "none", "a number or none"),
    ("either", 1.5, "an integer or a string"),
    ("table", [1.0], "table"),
    ("items", 3, "list"),
])
def test_bad_values_name_their_field(key, value, says):
    e = _err({key: value})
    assert e.field == f"sec.{key}"
    assert says in e.message, e.message


def test_bounds_are_inclusive_unless_strict():
    s = build(Schema, {"ratio": 0.0, "count": 400, "length": 1e-300}, "sec")
    assert (s.ratio, s.count, s.length) == (0.0, 400, 1e-300)
    assert build(Schema, {"ratio": 1.0}, "sec").ratio == 1.0


def test_unions_and_none():
    assert build(Schema, {"limit": None}, "sec").limit is None
    assert build(Schema, {"limit": 2}, "sec").limit == 2.0
    assert build(Schema, {"either": "a"}, "sec").either == "a"
    assert build(Schema, {"either": 7}, "sec").either == 7


def test_nested_fields_are_named_by_their_path():
    e = _err({"table": {"good": 1.0, "bad": "x"}})
    assert e.field == "sec.table.bad"
    e = _err({"items": [1, 2, "three"]})
    assert e.field == "sec.items[2]"
    with pytest.raises(SpecError) as ei:
        build(Inner, {"k": 9}, "outer.inner")
    assert ei.value.field == "outer.inner.k" and "<= 5" in ei.value.message


def test_a_rule_across_fields_names_the_section():
    e = _err({"mode": "exact", "count": 200})
    assert e.field == "sec" and "count <= 100" in e.message


def test_check_value_on_its_own():
    assert check_value(3, float, "f") == 3.0
    assert check_value("x", Any, "f") == "x"
    assert check_value([1, 2], list[int], "f") == (1, 2)  # lists become tuples
    assert check_value(2, int, "f", {"min": 2}) == 2
    with pytest.raises(SpecError) as e:
        check_value(2, int, "f", {"min": 2, "strict": True, "unit": "N"})
    assert e.value.field == "f" and "> 2 N" in e.value.message
    with pytest.raises(TypeError, match="unsupported option type"):
        check_value(1, complex, "f")
    with pytest.raises(TypeError, match="not a dataclass"):
        build(dict, {}, "f")


def test_num_records_unit_bounds_and_doc():
    f = {x.name: x for x in dataclasses.fields(Schema)}
    assert dict(f["length"].metadata) == {"unit": "m", "doc": "a length", "strict": True,
                                          "min": 0.0}
    assert dict(f["ratio"].metadata)["max"] == 1.0
    assert "max" not in f["length"].metadata


def test_as_dict_is_plain_data():
    s = build(Schema, {"items": [1, 2], "table": {"a": 1.0}}, "sec")
    d = as_dict(s)
    assert d["items"] == [1, 2] and d["table"] == {"a": 1.0} and d["mode"] == "fast"
    assert set(d) == {f.name for f in dataclasses.fields(Schema)}
    assert as_dict({"x": (Inner(), 2)}) == {"x": [{"k": 1}, 2]}


def test_messages_in_words_without_a_dimensionless_unit_and_naming_the_bad_element():
    assert _err({"count": 0}).message == "must be >= 1; got 0"  # never ">= 1 1"
    assert _err({"count": "3"}).message == "must be an integer; got '3'"
    with pytest.raises(SpecError) as e:  # a table or none, with one bad entry: that entry
        check_value({"tail_x": math.nan}, dict[str, float] | None, "limits.force_min")
    assert e.value.field == "limits.force_min.tail_x" and "finite" in e.value.message
    with pytest.raises(SpecError) as e:
        check_value([1.0, math.nan], tuple[float, ...] | None, "morphology.pose")
    assert e.value.field == "morphology.pose[1]" and "finite" in e.value.message
    with pytest.raises(SpecError) as e:  # the wrong kind altogether: what is allowed
        check_value("x", dict[str, float] | None, "limits.force_min")
    assert e.value.message == "must be a table of numbers or none; got 'x'"
