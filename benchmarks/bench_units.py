"""Should kgcop parse units with pint? (issue 17) A pint-based to_si that keeps kgcop's quantity kinds and
refusals, measured against kgcop.units.to_si on the same inputs.

    python benchmarks/bench_units.py [--repeat 2000]

Prints per-parse times (median of 5 runs of ``--repeat`` parses per input), the one-off costs (import,
registry), and every input on which the two parsers disagree (accepted / refused / value).
The prototype here is only for the comparison; kgcop does not use it.
"""
from __future__ import annotations

import argparse
import math
import re
import statistics
import subprocess
import sys
import time

from kgcop.errors import InvalidInput
from kgcop.units import KINDS, to_si

#: kgcop's kinds as pint dimensionalities; angles are dimensionless in pint, so also the unit's names
DIMENSIONS = {"speed": "[length] / [time]", "angular_speed": "1 / [time]", "length": "[length]", "angle": ""}
ANGLE_UNITS = {"radian", "degree", "arcminute", "arcsecond", "turn", "revolution", "gradian"}
#: the syntax kgcop accepts, checked before pint sees the text (pint would evaluate "2*3 m", drop the comma
#: of "1,5 m", accept "m" alone, NaN, no-break spaces and non-ASCII digits)
_PRE = re.compile(r"^\s*(?P<num>[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*(?P<unit>[A-Za-z][A-Za-z/]*)?\s*$",
                  re.ASCII)
_UREG = None


def registry():
    global _UREG
    if _UREG is None:
        import pint
        _UREG = pint.UnitRegistry()
    return _UREG


def pint_to_si(value, kind: str) -> float:
    """kgcop.units.to_si with pint doing the unit arithmetic (strings only; numbers as kgcop)."""
    if not isinstance(value, str):
        return to_si(value, kind)
    if not value.isascii():
        raise InvalidInput(f"{value!r} contains non-ASCII characters")
    m = _PRE.match(value)
    if not m:
        raise InvalidInput(f"{value!r} is not \"<number> <unit>\"")
    number = float(m.group("num"))
    if m.group("unit") is None:
        return number
    ureg = registry()
    import pint
    try:
        unit = ureg.Unit(m.group("unit"))
    except (pint.UndefinedUnitError, pint.DefinitionSyntaxError, AttributeError, ValueError):
        raise InvalidInput(f"unknown unit {m.group('unit')!r}") from None
    q = ureg.Quantity(number, unit)
    names = {str(u) for u in unit._units}
    is_angle = bool(names & ANGLE_UNITS)
    if kind in ("angle", "angular_speed") and not is_angle or kind in ("speed", "length") and is_angle:
        raise InvalidInput(f"unit {m.group('unit')!r} is not a unit of {kind}")
    if not q.check(DIMENSIONS[kind]) if DIMENSIONS[kind] else not q.dimensionless:
        raise InvalidInput(f"unit {m.group('unit')!r} is not a unit of {kind}")
    si = {"speed": "m/s", "angular_speed": "rad/s", "length": "m", "angle": "rad"}[kind]
    out = float(q.to(si).magnitude)
    if not math.isfinite(out):
        raise InvalidInput(f"{value!r} is not finite")
    return out


CASES = [("40 deg/s", "angular_speed"), ("7.2 km/h", "speed"), ("50 cm", "length"), ("60 deg", "angle"),
         ("2", "speed"), ("-3e-1 m", "length"), ("0.5 rad/s", "angular_speed"),
         # refused by kgcop
         ("1,5 m", "length"), ("2*3 m", "length"), ("m", "length"), ("NaN m", "length"), ("inf m", "length"),
         ("40 Hz", "angular_speed"), ("40 /s", "angular_speed"), ("2 m", "speed"), ("40 deg", "angular_speed"),
         ("\u0664\u0660 deg/s", "angular_speed"), ("40\u00a0m", "length"), ("5 foo", "length"),
         # refused by kgcop, accepted by pint (more units)
         ("10 mph", "speed"), ("3 kph", "speed"), ("1 ft", "length"), ("90 arcmin", "angle"), ("1 rpm", "angular_speed")]


def outcome(fn, value, kind):
    try:
        return f"{fn(value, kind):.12g}"
    except InvalidInput:
        return "refused"


def per_parse(fn, value, kind, repeat: int) -> float:
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeat):
            try:
                fn(value, kind)
            except InvalidInput:
                pass
        runs.append((time.perf_counter() - t0) / repeat * 1e6)
    return statistics.median(runs)


def one_off() -> dict[str, float]:
    code = ("import time; t=time.perf_counter(); import pint; a=time.perf_counter(); pint.UnitRegistry(); "
            "b=time.perf_counter(); print(a-t, b-a)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    return {"import pint (s)": float(out[0]), "UnitRegistry() (s)": float(out[1])}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=2000)
    repeat = ap.parse_args().repeat
    for k, v in one_off().items():
        print(f"{k:24s} {v:.3f}")
    registry()
    print(f"\n{'input':22s} {'kind':14s} {'kgcop us':>9s} {'pint us':>9s}  kgcop / pint outcome")
    for value, kind in CASES:
        a, b = outcome(to_si, value, kind), outcome(pint_to_si, value, kind)
        ta, tb = per_parse(to_si, value, kind, repeat), per_parse(pint_to_si, value, kind, repeat)
        flag = "" if a == b else "   <- differ"
        print(f"{value!r:22s} {kind:14s} {ta:9.2f} {tb:9.2f}  {a} / {b}{flag}")
    assert set(KINDS) == set(DIMENSIONS)


if __name__ == "__main__":
    main()
