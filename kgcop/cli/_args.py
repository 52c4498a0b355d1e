"""Parsing and checking of command-line values shared by the subcommands.

Numbers are ASCII numerals only (Python's ``float`` also reads ``"٣"`` and fullwidth ``"４０"``), poses stay
within the map bound of :data:`kgcop.units.MAX_COORDINATE`, and output paths are checked before any work is
done, so that a long run does not end in a traceback because ``--out`` names a file.
"""
from __future__ import annotations

import argparse
import math
import os
import re
from pathlib import Path

from kgcop.errors import UnreadableInput, printable
from kgcop.units import MAX_COORDINATE

_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf|infinity)",
                     re.ASCII | re.IGNORECASE)
#: largest |theta| (rad) accepted in a pose; larger angles are meaningless as a heading
MAX_ANGLE = 1e6


def number(text: str) -> float:
    """``text`` as a float: ASCII digits only, finite, not a value that underflows to zero. Raises ValueError
    with the reason."""
    t = text.strip()
    if not _NUMBER.fullmatch(t):
        raise ValueError(f"{printable(text)!r} is not a number (write ASCII digits, e.g. 2.5 or -1e-3)")
    value = float(t)
    if not math.isfinite(value):
        raise ValueError(f"{printable(text)!r} is not a finite number")
    if value == 0.0 and re.search(r"[1-9]", t.split("e")[0].split("E")[0]):
        raise ValueError(f"{printable(text)!r} is too small to represent: it would be read as 0")
    return value


def pose(text: str) -> tuple[float, float, float]:
    """``"X,Y,THETA"`` (m, m, rad; map frame) as three floats. Raises ValueError with the reason."""
    parts = text.split(",")
    if len(parts) != 3:
        raise ValueError(f"{printable(text)!r} is not X,Y,THETA (three numbers: metres, metres, radians)")
    x, y, theta = (number(p) for p in parts)
    for name, v, bound, unit in (("X", x, MAX_COORDINATE, "m"), ("Y", y, MAX_COORDINATE, "m"),
                                 ("THETA", theta, MAX_ANGLE, "rad")):
        if abs(v) >= bound:
            raise ValueError(f"{name} = {v:g} {unit} is beyond the bound of {bound:g} {unit}")
    return x, y, theta


def origin(text: str) -> tuple[float, float]:
    """``"LAT,LON"`` (degrees, WGS 84) as two floats: the local origin of maps in geographic coordinates.
    Raises ValueError with the reason."""
    parts = text.split(",")
    if len(parts) != 2:
        raise ValueError(f"{printable(text)!r} is not LAT,LON (two numbers: degrees of latitude, longitude)")
    lat, lon = (number(p) for p in parts)
    if abs(lat) > 90 or abs(lon) > 180:
        raise ValueError(f"{printable(text)!r}: the latitude must lie within ±90 and the longitude within ±180 degrees")
    return lat, lon


def add_origin(parser: argparse.ArgumentParser) -> None:
    """The ``--origin LAT,LON`` option of the commands that read maps."""
    def parse(text: str) -> tuple[float, float]:
        try:
            return origin(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    parser.add_argument("--origin", type=parse, metavar="LAT,LON",
                        help="local origin (degrees) for GeoJSON maps in longitude/latitude (a crs such as CRS84 or "
                             "EPSG:4326): their coordinates are projected into metres around it, x east, y north "
                             "(overrides a map's own origin member; see docs/map-format.md)")


def check_output_dir(path: Path, option: str) -> None:
    """Refuse an output folder that cannot be one (an existing file, under a file, not writable) before the
    work starts; the folder itself is created later."""
    p = Path(path)
    for q in (p, *p.parents):
        try:
            exists, is_dir = q.exists(), q.is_dir()
        except OSError as exc:
            raise UnreadableInput(f"{option} {p}: {exc.strerror or exc}", node=option,
                                  fix=f"choose another {option} folder") from None
        if exists and not is_dir:
            what = "is a file" if q == p else f"lies under {q}, which is a file"
            raise UnreadableInput(f"{option} {p} {what}, not a folder", node=option,
                                  fix=f"name a folder for the outputs (created if missing), e.g. {option} run/")
        if exists:
            if not os.access(q, os.W_OK | os.X_OK) and q == p:
                raise UnreadableInput(f"{option} {p}: the folder is not writable", node=option,
                                      fix=f"choose a writable {option} folder")
            break


def check_output_file(path: Path, option: str) -> None:
    """Refuse an output file path that is a folder or lies under a file, before the work starts."""
    p = Path(path)
    if p.is_dir():
        raise UnreadableInput(f"{option} {p} is a folder, not a file", node=option,
                              fix=f"name a file, e.g. {option} {p / 'out'}{p.suffix}")
    check_output_dir(p.parent if str(p.parent) else Path("."), option)


__all__ = ["MAX_ANGLE", "add_origin", "check_output_dir", "check_output_file", "number", "origin", "pose"]
