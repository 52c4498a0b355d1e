"""Why a robot stands still: standstill intervals of a run and their reasons, from the loop's own diagnostics.

:class:`StandstillLog` follows a run tick by tick (:class:`kgcop.sim.runner.RobotRun` feeds it) and keeps
one entry per standstill of at least ``min_duration`` s — ``{"start", "duration", "reason"}`` — the
``standstills`` list of ``summary.json``. The reason is read when the standstill has lasted ``min_duration``
s and again every ``REREAD_PERIOD`` s while it lasts (the latest is kept), by :func:`standstill_reason` from that tick's diagnostics: a safe stop and its cause,
the navigator's verdict (no route, blocked), a stop area, no drive area, the no-enter areas the robot
stands against, avoid areas it stalls at, or nothing visible (a local minimum). The campaign derives its
standstill reasons with the same function.

Speeds in m/s and rad/s, times in s, lengths in m.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from shapely.geometry import Point

#: below these commanded speeds (m/s, rad/s) the robot stands
STAND_V, STAND_OMEGA = 0.02, 0.05
#: a standstill is recorded once it has lasted this long (s)
MIN_STANDSTILL = 2.0
#: while a standstill lasts, its reason is read again every this many seconds (the latest one is kept)
REREAD_PERIOD = 1.0
#: a no-enter area closer than this (m) to the standing robot's footprint is what it stands against
BLOCKING_DISTANCE = 0.15


def _kind(ba: Any, bm: Any) -> str:
    """What a BA stands for: the most specific class (local name) of the SA it was made from, else
    ``injected`` (an injected BA) or its SB."""
    supers = bm.vocabulary.classes
    for sid in ba.source_sas:
        if sid in bm.store:
            cls = bm.store.get(sid).classes
            # most specific: no other class of the SA has it among its superclasses
            own = [c for c in cls if not any(d != c and c in supers.get(d, ()) for d in cls)]
            return ", ".join(sorted(c.rsplit("#", 1)[-1].rsplit("/", 1)[-1] for c in own)) or sid
    return "injected" if ba.semantic_behavior is None else str(ba.semantic_behavior)


def standstill_reason(*, fallback: str | None, function_ids: Any, relevant_bas: Any, destination: str | None,
                      x: float, y: float, radius: float, bm: Any, navigation: dict[str, Any] | None = None,
                      kind: Any = None) -> str:
    """The reason a robot at (x, y) stands, from one tick's diagnostics (fallback, the COP's function ids,
    the relevant BAs, the destination, the navigator's state) and the behavior map ``bm``. ``kind(ba)``
    names what a BA stands for (default: the most specific class of its source SA)."""
    name = kind if kind is not None else (lambda ba: _kind(ba, bm))
    status = str((navigation or {}).get("status") or "")
    if status.startswith(("no_route", "blocked")):
        return status.replace("no_route:", "no route:", 1)
    if fallback:
        return f"safe stop: {fallback}"
    fids = set(function_ids)
    rel = list(relevant_bas)
    spec = bm.knowledge.control
    bas = {b.id: b for b in bm.bas}
    if "Standstill" in fids:
        stop = [b for b in rel if b in bas and bas[b].EB_type in spec.stop_types]
        return f"stop area {', '.join(stop) or '?'}"
    if not fids & {"MaximizeTranslationalSpeed", "AlignDirection", "CostToGo"}:
        return (f"no drive area: the robot is not on a lane to its destination {destination}"
                if destination else "no destination")
    here = Point(x, y).buffer(radius + BLOCKING_DISTANCE)
    against = [b for b in rel if b in bas and bas[b].EB_type in spec.keep_out_types
               and bas[b].polygon.intersects(here)]
    if against:
        kinds = sorted({name(bas[b]) for b in against})
        return f"against no-enter areas ({', '.join(kinds)}): {', '.join(against[:4])}"
    avoid_types = spec.eb_types_with("AvoidArea")
    avoid = [b for b in rel if b in bas and bas[b].EB_type in avoid_types]
    if avoid:
        kinds = sorted({name(bas[b]) for b in avoid})
        return f"stalled at avoid areas ({', '.join(kinds)}): {', '.join(avoid[:4])} (local minimum)"
    return "stalled with a drive area and nothing in the way (local minimum)"


@dataclass
class StandstillLog:
    """The standstills of one robot's run (see the module's docstring)."""

    radius: float
    min_duration: float = MIN_STANDSTILL
    entries: list[dict[str, Any]] = field(default_factory=list)
    _since: float | None = None
    _open: dict[str, Any] | None = None
    _read_at: float = -math.inf

    def update(self, t: float, command: Any, diag: Any, bm: Any, x: float, y: float) -> None:
        """Account for the tick at time ``t`` (s) whose command was ``command`` and diagnostics ``diag``,
        the robot at (x, y) (m) after it."""
        standing = math.hypot(command.v, getattr(command, "vy", 0.0)) < STAND_V and abs(command.omega) < STAND_OMEGA
        if not standing:
            self._since = None
            self._open = None
            return
        if self._since is None:
            self._since = t
        if self._open is None and t - self._since >= self.min_duration - 1e-9:
            self._open = {"start": round(self._since, 3), "duration": 0.0, "reason": ""}
            self.entries.append(self._open)
            self._read_at = -math.inf
        if self._open is not None:
            self._open["duration"] = round(t - self._since, 3)
            if t - self._read_at >= REREAD_PERIOD - 1e-9:   # the reason as of the standstill's latest second
                self._read_at = t
                self._open["reason"] = standstill_reason(
                    fallback=diag.fallback, function_ids=diag.function_ids, relevant_bas=diag.relevant_bas,
                    destination=bm.destination, x=x, y=y, radius=self.radius, bm=bm,
                    navigation=getattr(diag, "navigation", None))

    @property
    def standing_for(self) -> float:
        """How long (s) the recorded standstill going on at the last update has lasted (0 without one)."""
        return self._open["duration"] if self._open is not None else 0.0

    @property
    def current(self) -> dict[str, Any] | None:
        """The standstill going on at the last update (recorded ones only), or None."""
        return self._open


__all__ = ["BLOCKING_DISTANCE", "MIN_STANDSTILL", "STAND_OMEGA", "STAND_V", "StandstillLog", "standstill_reason"]
