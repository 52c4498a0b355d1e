"""A VDA 5050 3.0 ``zoneSet`` message from a behavior map.

VDA 5050 3.0.0 (§6.4 "Zones", §7.6) lets fleet control send a robot a zone set: polygons (metres in the
project's coordinate system, counter-clockwise, not closed, simple, no holes) with one ``zoneType``
each. How kgcop's BAs map, read from their EB controls (a BA gives one zone per function it has):

=====================================  =============================================================
kgcop (function of the BA's EB)        VDA 5050 zone
=====================================  =============================================================
``NoEnterArea`` (no-enter areas)       ``BLOCKED`` (the robot shall not enter)
``SpeedLimitTrans`` (drive, avoid)     ``SPEED_LIMIT`` with ``maximumSpeed`` = the limit (m/s)
``AlignDirection`` (drive)             ``DIRECTED`` with ``direction`` = atan2 of the drive direction
                                       (rad) and ``directedLimitation`` ``RESTRICTED`` by default: kgcop
                                       prefers the direction and, when that objective loses to a
                                       higher intention, keeps within 60 deg of it (MaxAngleDiff), so it
                                       never drives against it
``AvoidArea`` (avoid)                  ``PENALTY`` with ``penaltyFactor`` = ``avoid_penalty`` when given;
                                       otherwise not exported
``SpeedLimitRot``                      none: VDA 5050 zones have no rotational speed limit
``Standstill`` (stop areas)            none: no zone type stops a robot inside an area
the BA's intention / priority          none: ``PRIORITY`` / ``PENALTY`` zones are route preferences,
                                       not a ranking of which behavior wins
=====================================  =============================================================

Overlaps follow the standard (BLOCKED overrules, the lowest ``maximumSpeed`` applies); kgcop resolves
overlapping speed limits by intention first (Algorithm 3), which the report names where it differs.
DIRECTED zones shall not overlap: overlapping ones are reported. The message is checked against
``kgcop/schemas/vda5050-zoneset.schema.json`` before it is written.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
from pathlib import Path
from typing import Any

from shapely.geometry.polygon import orient

from kgcop.errors import InvalidInput, KgcopError
from kgcop.export.snapshot import (
    ALIGN,
    AVOID,
    NO_ENTER,
    SPEED_ROT,
    SPEED_TRANS,
    STANDSTILL,
    ExportReport,
    Snapshot,
)
from kgcop.runtime.cop import rank

VDA_VERSION = "3.0.0"
LIMITATIONS = ("SOFT", "RESTRICTED", "STRICT")


def zone_set_schema() -> dict[str, Any]:
    """The bundled JSON Schema of the zoneSet message (never fetched)."""
    from kgcop.resources import schema_path
    return json.loads(schema_path("vda5050-zoneset").read_text(encoding="utf-8"))


def validate_zone_set(message: dict[str, Any]) -> list[str]:
    """Schema violations of a zoneSet message (empty when it conforms)."""
    import jsonschema
    v = jsonschema.Draft202012Validator(zone_set_schema())
    return [f"{'/'.join(str(p) for p in e.absolute_path) or '(root)'}: {e.message}"
            for e in sorted(v.iter_errors(message), key=lambda e: list(map(str, e.absolute_path)))]


def _vertices(poly: Any) -> list[dict[str, float]]:
    ring = orient(poly, sign=1.0).exterior.coords[:-1]
    return [{"x": float(x), "y": float(y)} for x, y, *_ in ring]


def build_zone_set(snap: Snapshot, *, map_id: str | None = None, manufacturer: str = "",
                   serial_number: str = "", header_id: int = 0, directed_limitation: str = "RESTRICTED",
                   avoid_penalty: float | None = None,
                   timestamp: _dt.datetime | None = None) -> tuple[dict[str, Any], ExportReport]:
    """The zoneSet message of the snapshot's BAs and the export report (module docstring for the
    mapping). ``map_id`` defaults to the first map file's name without suffix."""
    if directed_limitation not in LIMITATIONS:
        raise InvalidInput(f"directed limitation {directed_limitation!r} is not one of {', '.join(LIMITATIONS)}",
                           node="--directed-limitation")
    if avoid_penalty is not None and not (math.isfinite(avoid_penalty) and 0.0 <= avoid_penalty <= 1.0):
        raise InvalidInput(f"avoid penalty {avoid_penalty!r} is outside [0, 1]", node="--avoid-penalty",
                           fix="give a penaltyFactor between 0 (no penalty) and 1 (only if nothing else is possible)")
    if not 0 <= header_id <= 4294967295:
        raise InvalidInput(f"header id {header_id} is not a uint32", node="--header-id")
    report = ExportReport(format="vda5050")
    map_id = map_id or Path(snap.maps[0]).stem
    zones: list[dict[str, Any]] = []
    directed: list[tuple[Any, dict[str, Any]]] = []
    speed: list[tuple[Any, float]] = []
    for ba in snap.bas:
        dyn = snap.dynamic(ba)
        fids = snap.functions(ba)
        base = {"zoneDescriptor": f"{ba.semantic_behavior or 'injected'}: {ba.EB_type} ({ba.intention_type})",
                "vertices": _vertices(ba.polygon)}

        def zone(kind: str, ba: Any = ba, dyn: bool = dyn, base: dict[str, Any] = base, **params: Any) -> None:
            zones.append({"zoneId": f"{ba.id}:{kind}", "zoneType": kind, **base, **params})
            report.exported(ba, dyn, f"{kind} zone {ba.id}:{kind}")

        if NO_ENTER in fids:
            zone("BLOCKED")
        if SPEED_TRANS in fids:
            lim = snap.speed_limit(ba)
            zone("SPEED_LIMIT", maximumSpeed=max(0.0, float(lim)))
            speed.append((ba, float(lim)))
        if ALIGN in fids:
            d = snap.direction(ba)
            if d is None:
                report.skipped(ba, dyn, "drive direction", "the direction is not a 2-vector in this snapshot")
            else:
                zone("DIRECTED", direction=math.atan2(d[1], d[0]), directedLimitation=directed_limitation)
                directed.append((ba, zones[-1]))
        if AVOID in fids:
            if avoid_penalty is None:
                report.skipped(ba, dyn, "avoid objective (steer away from the area)",
                               "no zone type steers a robot away; give --avoid-penalty F to write a PENALTY zone")
            else:
                zone("PENALTY", penaltyFactor=float(avoid_penalty))
        if SPEED_ROT in fids:
            report.skipped(ba, dyn, f"rotational speed limit {snap.speed_limit(ba, SPEED_ROT):.3g} rad/s",
                           "VDA 5050 zones have no rotational speed limit")
        if STANDSTILL in fids:
            report.skipped(ba, dyn, "stop area (stand still when inside)",
                           "no VDA 5050 zone type stops a robot inside an area")
        if not fids & {NO_ENTER, AVOID, SPEED_TRANS, SPEED_ROT, ALIGN, STANDSTILL}:
            report.skipped(ba, dyn, f"EB {ba.EB_type} ({', '.join(sorted(fids)) or 'no functions'})",
                           "kgcop knows no VDA 5050 zone for these control functions")
        report.entry(ba, dyn)
    _check_overlaps(snap, directed, speed, report)
    report.notes.append("intentions and the priority between them have no VDA 5050 equivalent (PRIORITY and "
                        "PENALTY zones are route preferences)")
    if any(snap.dynamic(b) for b in snap.bas):
        report.notes.append("BAs marked dynamic hold for this snapshot only (the robot pose and destination "
                            "given); the zone set is static")
    if not manufacturer or not serial_number:
        report.notes.append("manufacturer / serialNumber are empty: set --manufacturer and --serial-number for "
                            "the robot that receives the zone set")
    content = json.dumps({"mapId": map_id, "zones": zones}, sort_keys=True, separators=(",", ":"))
    zone_set_id = f"{map_id}-{hashlib.sha256(content.encode()).hexdigest()[:16]}"
    stamp = (timestamp or _dt.datetime.now(_dt.UTC)).astimezone(_dt.UTC)
    frame = f"; coordinates: {snap.frame(urn=True)}"
    message = {
        "headerId": int(header_id),
        "timestamp": stamp.strftime("%Y-%m-%dT%H:%M:%S.") + f"{stamp.microsecond // 1000:03d}Z",
        "version": VDA_VERSION,
        "manufacturer": manufacturer,
        "serialNumber": serial_number,
        "zoneSet": {"mapId": map_id, "zoneSetId": zone_set_id,
                    "zoneSetDescriptor": f"kgcop behavior map of {', '.join(Path(m).name for m in snap.maps)}"
                                         f" (destination {snap.behavior_map.destination or 'none'}){frame}",
                    "zones": zones},
    }
    problems = validate_zone_set(message)
    if problems:  # a bug of this module, not of the input
        raise KgcopError("the zone set kgcop built does not conform to its VDA 5050 schema: " + "; ".join(problems[:5]))
    return message, report


def _check_overlaps(snap: Snapshot, directed: list[tuple[Any, dict[str, Any]]], speed: list[tuple[Any, float]],
                    report: ExportReport) -> None:
    for i, (a, za) in enumerate(directed):
        for b, zb in directed[i + 1:]:
            if a.polygon.intersection(b.polygon).area > 1e-9:
                report.notes.append(f"WARNING: DIRECTED zones {za['zoneId']} and {zb['zoneId']} overlap, which "
                                    "VDA 5050 forbids (directions "
                                    f"{math.degrees(za['direction']):.0f} and {math.degrees(zb['direction']):.0f} deg)")
    r = rank(snap.priority)
    pairs = []
    for i, (a, la) in enumerate(speed):
        for b, lb in speed[i + 1:]:
            if la == lb or r(a.intention_type) == r(b.intention_type):
                continue
            hi, lo = ((a, la), (b, lb)) if r(a.intention_type) < r(b.intention_type) else ((b, lb), (a, la))
            if hi[1] > lo[1] and a.polygon.intersection(b.polygon).area > 1e-9:
                pairs.append((hi, lo))
    if pairs:
        (h, hl), (lo, ll) = pairs[0]
        report.notes.append(
            f"{len(pairs)} pair(s) of overlapping SPEED_LIMIT zones where VDA 5050 (lowest maximumSpeed) and kgcop "
            f"(the limit of the higher intention, Algorithm 3) differ, e.g. {h.id} ({hl:g} m/s, {h.intention_type}) "
            f"over {lo.id} ({ll:g} m/s, {lo.intention_type}): VDA 5050 applies {ll:g} m/s, kgcop {hl:g} m/s")


def write_vda5050(snap: Snapshot, out: str | Path, *, report_path: str | Path | None = None,
                  **kw: Any) -> tuple[dict[str, Any], ExportReport]:
    """Build the zone set (:func:`build_zone_set`, keywords passed on) and write it to ``out`` (and the
    export report to ``report_path``)."""
    from kgcop.jsonout import write_json

    message, report = build_zone_set(snap, **kw)
    try:
        write_json(message, out)
        report.files = [str(out)]
        if report_path is not None:
            report.files.append(str(report_path))
            write_json(report.to_dict(snap), report_path)
    except OSError as exc:
        raise KgcopError(f"cannot write the zone set: {exc}", file=str(exc.filename or out),
                         fix="choose a writable --out / --report path") from None
    return message, report


__all__ = ["VDA_VERSION", "build_zone_set", "validate_zone_set", "write_vda5050", "zone_set_schema"]
