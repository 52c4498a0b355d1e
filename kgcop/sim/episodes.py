"""Where and why a simulated robot stood still: episodes of a run, for figures and logs.

A **standstill** is at least ``min_ticks`` consecutive ticks whose command is below the runner's "stopped"
speeds (:data:`kgcop.sim.runner.STOPPED_V`, :data:`~kgcop.sim.runner.STOPPED_OMEGA`). Its reason is read
from the tick that began it: a safe stop of the loop (``fallback``: laser dropout, stale odometry,
no_progress, human contact ...), a stop area (the COP holds ``Standstill``), or the COP's optimum itself
(no drive area, or the objectives balance out).
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

#: the runner's thresholds for "stopped" (m/s, rad/s): see kgcop.sim.runner (kept equal there)
STOPPED_V, STOPPED_OMEGA = 0.02, 0.05


@dataclass
class Standstill:
    """One standstill: from ``t`` (s) to ``t_end`` (None while it lasts) at (``x``, ``y``) (m), and why."""

    t: float
    x: float
    y: float
    reason: str
    t_end: float | None = None

    @property
    def kind(self) -> str:
        """``"safe stop"``, ``"stop area"`` or ``"controller"`` (the COP's optimum)."""
        return self.reason.split(":")[0] if self.reason.startswith(("safe stop", "stop area")) else "controller"


def reason_of(fallback: str | None, function_ids: Sequence[str], stop_area: str | None = None) -> str:
    """Why a tick's command is zero (``stop_area``: the BA of the COP's Standstill constraint, if known)."""
    if fallback:
        return f"safe stop: {fallback.split(':')[0]}"
    if "Standstill" in function_ids:
        return f"stop area: {stop_area}" if stop_area else "stop area: the COP holds Standstill"
    if not function_ids:
        return "controller: no behavior area applies"
    return "controller: the COP's optimum is to stand still"


class StandstillTracker:
    """Finds standstills tick by tick: :meth:`update` returns the :class:`Standstill` on the tick it reaches
    ``min_ticks`` (once per episode); :attr:`episodes` lists them all, with their end time."""

    def __init__(self, min_ticks: int = 5, v: float = STOPPED_V, omega: float = STOPPED_OMEGA) -> None:
        self.min_ticks, self.v, self.omega = min_ticks, v, omega
        self.episodes: list[Standstill] = []
        self._run: list[tuple[float, float, float, str]] = []
        self._open: Standstill | None = None

    def update(self, t: float, x: float, y: float, v: float, omega: float, vy: float = 0.0,
               fallback: str | None = None, function_ids: Sequence[str] = (),
               stop_area: str | None = None) -> Standstill | None:
        stopped = (v * v + vy * vy) ** 0.5 < self.v and abs(omega) < self.omega
        if not stopped:
            if self._open is not None:
                self._open.t_end = t
            self._open = None
            self._run = []
            return None
        self._run.append((t, x, y, reason_of(fallback, function_ids, stop_area)))
        if self._open is None and len(self._run) >= self.min_ticks:
            t0, x0, y0, why = self._run[0]
            self._open = Standstill(t0, x0, y0, why)
            self.episodes.append(self._open)
            return self._open
        return None


def standstills(records: Iterable[Any], min_ticks: int = 5) -> list[Standstill]:
    """The standstills of a run's :class:`~kgcop.sim.runner.TickRecord` list."""
    tr = StandstillTracker(min_ticks)
    last = None
    for r in records:
        tr.update(r.t, r.x, r.y, r.v, r.omega, r.vy, r.fallback, r.function_ids)
        last = r
    if tr.episodes and tr.episodes[-1].t_end is None and last is not None:
        tr.episodes[-1].t_end = last.t
    return tr.episodes


__all__ = ["STOPPED_OMEGA", "STOPPED_V", "Standstill", "StandstillTracker", "reason_of", "standstills"]
