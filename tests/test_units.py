"""kgcop.units: "<number> <unit>" per quantity kind; plain numbers are SI; bad units are errors."""
from __future__ import annotations

import math
from decimal import Decimal

import pytest
from hypothesis import given
from hypothesis import strategies as st
from rdflib import Literal

from kgcop.errors import InvalidInput
from kgcop.units import KINDS, si_unit, to_si


@pytest.mark.parametrize(("value", "kind", "expected"), [
    ("40 deg/s", "angular_speed", 40 * math.pi / 180),
    ("30 deg/s", "angular_speed", math.pi / 6),
    ("0.5 rad/s", "angular_speed", 0.5),
    ("7.2 km/h", "speed", 2.0),
    ("50 cm/s", "speed", 0.5),
    ("250 mm/s", "speed", 0.25),
    ("2 m/s", "speed", 2.0),
    ("50 cm", "length", 0.5),
    ("15 mm", "length", 0.015),
    ("0.002 km", "length", 2.0),
    ("1.5 m", "length", 1.5),
    ("60 deg", "angle", math.pi / 3),
    ("1 rad", "angle", 1.0),
    ("  -3e-1   m ", "length", -0.3),
    ("2", "speed", 2.0),          # a numeric string without unit is SI
    (2, "speed", 2.0),            # plain numbers are SI
    (0.4, "speed", 0.4),
    (Decimal("0.4"), "speed", 0.4),  # Turtle decimals
    (Literal("40 deg/s"), "angular_speed", 40 * math.pi / 180),
    (Literal(1.5), "length", 1.5),
])
def test_conversions(value, kind, expected):
    assert to_si(value, kind) == pytest.approx(expected)
    assert isinstance(to_si(value, kind), float)


def test_kinds_and_si_units():
    assert set(KINDS) == {"speed", "angular_speed", "length", "angle"}
    assert {k: si_unit(k) for k in KINDS} == {"speed": "m/s", "angular_speed": "rad/s", "length": "m",
                                              "angle": "rad"}
    for units in KINDS.values():
        assert next(iter(units.values())) == 1.0  # the first unit is the SI unit


def test_unknown_unit_names_unit_and_lists_accepted():
    with pytest.raises(InvalidInput) as e:
        to_si("3 mph", "speed")
    text = str(e.value)
    assert "'mph'" in text
    for unit in KINDS["speed"]:
        assert unit in text


def test_unit_of_wrong_kind():
    with pytest.raises(InvalidInput) as e:
        to_si("2 m", "speed")
    assert "'m'" in str(e.value) and "length unit" in str(e.value) and "a speed is expected" in str(e.value)
    with pytest.raises(InvalidInput, match="angular speed unit"):
        to_si("40 deg/s", "angle")
    with pytest.raises(InvalidInput, match="an angle unit"):
        to_si("40 deg", "angular_speed")


@pytest.mark.parametrize("bad", ["fast", "", "m/s", "1,5 m/s", True, None, [1, 0], float("nan"), float("inf"),
                                 "inf m"])
def test_not_a_value(bad):
    with pytest.raises(InvalidInput):
        to_si(bad, "speed")


def test_unknown_kind_is_a_programming_error():
    with pytest.raises(ValueError, match="unknown quantity kind"):
        to_si(1, "temperature")


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
       .filter(lambda x: x == 0 or abs(x) > 1e-300))   # smaller ones underflow to 0 m/s: refused, see below
def test_unit_strings_agree_with_factors(x):
    assert to_si(f"{x!r} km/h", "speed") == pytest.approx(x / 3.6, rel=1e-12, abs=1e-12)
    assert to_si(f"{x!r} deg", "angle") == pytest.approx(math.radians(x), rel=1e-12, abs=1e-12)
    assert to_si(x, "length") == x


@pytest.mark.parametrize("value, kind", [("1e-400 rad/s", "angular_speed"), ("5e-324 km/h", "speed"),
                                         ("1e-400", "length")])
def test_values_that_underflow_to_zero_are_refused(value, kind):
    """Issue 13: "1e-400 rad/s" became a limit of 0 without a word; zero written as zero is fine."""
    with pytest.raises(InvalidInput, match="too small to be represented: it would be read as 0"):
        to_si(value, kind)
    assert to_si("0 rad/s", "angular_speed") == 0.0 and to_si("0.0e-400", "length") == 0.0


@pytest.mark.parametrize("value", ["\u0663 m/s", "\uff14\uff10 m/s", "1\u0660 m/s"])
def test_only_ascii_numerals_are_numbers(value):
    """Issue 13: Python's float() reads Arabic-Indic "٣" as 3 and fullwidth "４０" as 40."""
    with pytest.raises(InvalidInput, match="which is not an ASCII digit"):
        to_si(value, "speed")


@pytest.mark.parametrize(("bad", "words"), [
    ("\u0664\u0660 deg/s", "not an ASCII digit"),      # Arabic-Indic digits: float() would read 40
    ("\uff14\uff10 deg/s", "not an ASCII digit"),      # full-width digits
    ("40\u00a0deg/s", "non-ASCII"),           # a no-break space
    ("40 deg\u00b2", "non-ASCII"),
    ("1,5 deg/s", "decimal comma"),
])
def test_ascii_only_and_no_decimal_comma(bad, words):
    with pytest.raises(InvalidInput, match=words) as e:
        to_si(bad, "angular_speed")
    assert "rad/s, deg/s" in e.value.problem.fix or "decimal point" in e.value.problem.fix or \
        "digits 0-9" in e.value.problem.fix
