"""Physical values with units, per quantity kind.

Application files write plain numbers in SI units (m, m/s, rad/s, rad) or strings ``"<number> <unit>"``
such as ``"40 deg/s"``, ``"7.2 km/h"``, ``"50 cm"`` or ``"60 deg"``. :func:`to_si` turns either into a float
in the SI unit of the quantity kind. An unknown unit, or a unit of another kind (``"2 m"`` where a speed is
expected), raises :class:`kgcop.errors.InvalidInput` naming the unit and listing the accepted ones.

The quantity kind of each parameter type is data in the ontology (``kg:quantity_kind``).
"""
from __future__ import annotations

import math
import re
from decimal import Decimal
from fractions import Fraction
from typing import Any

from kgcop.errors import InvalidInput

#: quantity kind -> {unit symbol: factor to the kind's SI unit}. The first unit of each kind is its SI unit.
KINDS: dict[str, dict[str, float]] = {
    "speed": {"m/s": 1.0, "km/h": 1000.0 / 3600.0, "cm/s": 0.01, "mm/s": 0.001},
    "angular_speed": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
    "length": {"m": 1.0, "cm": 0.01, "mm": 0.001, "km": 1000.0},
    "angle": {"rad": 1.0, "deg": math.pi / 180.0},
}

#: Human-readable name of each kind, for messages.
KIND_NAMES: dict[str, str] = {
    "speed": "a speed",
    "angular_speed": "an angular speed",
    "length": "a length",
    "angle": "an angle",
}

_NUMBER = r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"   # ASCII numerals only, not "٣" or "４０"
_VALUE_RE = re.compile(rf"^\s*(?P<num>{_NUMBER})\s*(?P<unit>\S.*?)?\s*$")
_NONZERO_MANTISSA = re.compile(r"^[^eE]*[1-9]")
_DECIMAL_COMMA_RE = re.compile(r"^\s*[+-]?[0-9]+,[0-9]+")


def si_unit(kind: str) -> str:
    """The SI unit symbol of a quantity kind (``"speed"`` -> ``"m/s"``)."""
    return next(iter(_units(kind)))


def _units(kind: str) -> dict[str, float]:
    try:
        return KINDS[kind]
    except KeyError:
        raise ValueError(f"unknown quantity kind {kind!r}; kinds are {', '.join(KINDS)}") from None


def _kind_of_unit(unit: str) -> str | None:
    for kind, units in KINDS.items():
        if unit in units:
            return kind
    return None


#: bound (m) on coordinates and lengths: larger values overflow the geometry (buffers of 1e308 m)
MAX_COORDINATE = 1e12
#: smallest area (m²) that counts as an area: smaller pieces of a behavior area are dropped
MIN_AREA = 1e-9
#: shortest vector (in its own units) that has a direction
MIN_DIRECTION_NORM = 1e-12


def to_si(value: Any, kind: str) -> float:
    """Convert ``value`` to a float in the SI unit of ``kind`` (m/s, rad/s, m or rad).

    ``value`` is a plain number (int, float, Decimal as Turtle decimals give, Fraction; already SI), a numeric string without unit (SI), or a string
    ``"<number> <unit>"`` with a unit accepted for ``kind`` (see :data:`KINDS`). rdflib literals are
    accepted and converted with ``toPython()``. Raises :class:`kgcop.errors.InvalidInput` for an unknown
    unit, a unit of another kind, a non-numeric value or a NaN/infinite number.
    """
    units = _units(kind)
    accepted = ", ".join(units)
    lexical = str(value) if hasattr(value, "toPython") else None   # a literal's text, before conversion
    if hasattr(value, "toPython"):
        value = value.toPython()
        if hasattr(value, "toPython"):  # a literal rdflib has no Python type for (rdf:JSON, rdf:HTML, ...)
            value = str(value)
    if isinstance(value, bool) or not isinstance(value, (int, float, Decimal, Fraction, str)):
        raise InvalidInput(
            f"{value!r} is not {KIND_NAMES[kind]}",
            fix=f"write a number in {si_unit(kind)} or a string \"<number> <unit>\" with a unit in: {accepted}",
        )
    if isinstance(value, str):
        foreign = next((c for c in value if c.isdecimal() and not c.isascii()), None)
        if foreign is not None:   # Python's float() would read "٣" as 3 and "４０" as 40
            raise InvalidInput(
                f"{value!r} has the digit {foreign!r} (U+{ord(foreign):04X}), which is not an ASCII digit",
                fix=f"write the number with the digits 0-9, e.g. \"1.5 {si_unit(kind)}\"")
        if not value.isascii():
            odd = "".join(dict.fromkeys(c for c in value if not c.isascii()))
            raise InvalidInput(
                f"{value!r} is not {KIND_NAMES[kind]}: it contains the non-ASCII character(s) {odd!r}",
                fix=f"write the number with the digits 0-9 and a point and the unit in ASCII, "
                    f"e.g. \"1.5 {si_unit(kind)}\"; accepted units: {accepted}",
            )
        if _DECIMAL_COMMA_RE.match(value):
            raise InvalidInput(
                f"{value!r} is not {KIND_NAMES[kind]}: it has a decimal comma",
                fix=f"write a decimal point, e.g. \"{value.strip().replace(',', '.', 1)}\"",
            )
        m = _VALUE_RE.match(value)
        if not m:
            raise InvalidInput(
                f"{value!r} is not {KIND_NAMES[kind]}: expected \"<number> <unit>\"",
                fix=f"write e.g. \"1.5 {si_unit(kind)}\"; accepted units: {accepted}",
            )
        number = float(m.group("num"))
        lexical = m.group("num")
        unit = m.group("unit")
        if unit is not None:
            if unit not in units:
                other = _kind_of_unit(unit)
                if other is not None:
                    raise InvalidInput(
                        f"unit {unit!r} in {value!r} is {KIND_NAMES[other]} unit, "
                        f"but {KIND_NAMES[kind]} is expected here",
                        fix=f"use one of: {accepted}",
                    )
                raise InvalidInput(
                    f"unknown unit {unit!r} in {value!r} for {KIND_NAMES[kind]}",
                    fix=f"use one of: {accepted}",
                )
            number *= units[unit]
    else:
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the float range
            number = math.inf if value > 0 else -math.inf
    if not math.isfinite(number):
        shown = repr(value) if isinstance(value, str) else _short_number(value)
        raise InvalidInput(f"{shown} is not a finite number", fix=f"write a finite number in {si_unit(kind)}")
    if number == 0.0 and (value != 0 if not isinstance(value, (str, float)) else
                          bool(lexical and _NONZERO_MANTISSA.match(lexical))):
        shown = repr(value) if isinstance(value, str) else _short_number(lexical or value)
        raise InvalidInput(f"{shown} is too small to be represented: it would be read as 0",
                           fix=f"write 0 if you mean zero, else a value of ordinary size in {si_unit(kind)}")
    return number


def _short_number(value: Any) -> str:
    """A number as written in messages; very long integers and decimals are abbreviated."""
    text = str(value)
    return text if len(text) <= 24 else f"{text[:10]}...({len(text)} characters)"


__all__ = ["KINDS", "KIND_NAMES", "MAX_COORDINATE", "MIN_AREA", "MIN_DIRECTION_NORM", "si_unit", "to_si"]
