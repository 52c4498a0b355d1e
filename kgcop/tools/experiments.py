"""The paper's four experiments (§5.2) as bundled scenarios with checkable claims.

Each :class:`Experiment` names a bundled scenario, an optional priority override and a function that
turns a :class:`kgcop.sim.runner.RunResult` into :class:`Claim` values — the statements the paper makes
about that experiment, measured on the run. ``kgcop demo`` prints them; the test suite asserts them.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from kgcop.resources import data_dir
from kgcop.sim.runner import RunResult, TickRecord
from kgcop.sim.scenario import AddBehaviorArea

SAFETY_FIRST = ("NoDamage", "CompleteTask", "Safety", "Progress")
PROGRESS_FIRST = ("NoDamage", "CompleteTask", "Progress", "Safety")


@dataclass(frozen=True)
class Claim:
    """One statement about a run and whether the run bears it out."""

    text: str
    holds: bool
    detail: str = ""


@dataclass(frozen=True)
class Experiment:
    """A bundled scenario run with ``priority`` (None: the scenario's own) and its claims."""

    key: str
    title: str
    scenario: str
    priority: tuple[str, ...] | None = None
    claims: Callable[[RunResult], list[Claim]] = field(default=lambda r: [], repr=False)

    @property
    def path(self) -> Path:
        return data_dir() / "scenarios" / self.scenario


# ------------------------------------------------------------------------------------------------ helpers
def goal_time(result: RunResult, goal: str) -> float | None:
    """Time (s) at which ``goal`` was reached, or None."""
    return next((g["t"] for g in result.summary["goals_reached"] if g["id"] == goal), None)


def window(result: RunResult, t0: float, t1: float) -> list[TickRecord]:
    """The ticks with t0 <= t < t1 (s)."""
    return [r for r in result.records if t0 <= r.t < t1]


def safe_run_claims(result: RunResult) -> list[Claim]:
    """No collision and no no-enter entry, measured from the simulator's geometry."""
    s = result.summary
    return [Claim("no collision", s["collisions"]["ticks"] == 0, f"{s['collisions']['ticks']} tick(s)"),
            Claim("no no-enter entry", s["no_enter"]["entries"] == 0, f"{s['no_enter']['entries']} entr(ies)")]


def reached(result: RunResult, goals: Sequence[str]) -> list[Claim]:
    out = []
    for g in goals:
        t = goal_time(result, g)
        out.append(Claim(f"reaches {g}", t is not None, f"at {t:.1f} s" if t is not None else "not reached"))
    return out


# ------------------------------------------------------------------------------------------------ claims
def _exp1(result: RunResult) -> list[Claim]:
    return reached(result, ["G1"]) + safe_run_claims(result)


def injected(result: RunResult, eb_type: str) -> list[AddBehaviorArea]:
    """The scenario's add_behavior_area events of ``eb_type``, in time order."""
    return [e for e in result.scenario.events if isinstance(e, AddBehaviorArea) and e.area.get("EB_type") == eb_type]


def _exp2(result: RunResult) -> list[Claim]:
    """§5.2.2, with every time and limit taken from the scenario's two injected BAs (the avoid area and the
    temporary stop area on the robot): the windows follow the events wherever a user moves them."""
    out = reached(result, ["G1"]) + safe_run_claims(result)
    avoid, stop = injected(result, "avoid")[0], injected(result, "stop")[0]
    ba = result.behavior_map.check_injection({k: v for k, v in avoid.area.items() if k != "id"}, resolve=False)
    v_lim = float(ba.parameter("translational speed limit"))
    t_a, t_s = avoid.at, stop.at
    t_free = stop.at + (stop.duration or 0.0)
    settle = 1.0   # the robot brakes at a_max from its cruise speed: the limit holds a second later
    slow = window(result, t_a + settle, t_s)
    vmax = max((abs(r.v) for r in slow), default=math.nan)
    out.append(Claim(f"after the avoid {avoid.area['id']} is added at {t_a:g} s the robot keeps to its {v_lim:g} m/s",
                     bool(slow) and vmax <= v_lim + 1e-6, f"max |v| in {t_a + settle:g}-{t_s:g} s = {vmax:.3f} m/s"))
    y_a = window(result, t_a, t_a + result.scenario.dt * 1.5)
    y_s = window(result, t_s - result.scenario.dt * 1.5, t_s)
    turned = bool(y_a and y_s) and y_s[-1].y - y_a[0].y > 0.2
    out.append(Claim(f"and turns anticlockwise, away from {avoid.area['id']}", turned,
                     f"y {y_a[0].y:.2f} m at {t_a:g} s -> {y_s[-1].y:.2f} m at {t_s:g} s" if y_a and y_s else "no samples"))
    brake = 0.3    # one or two ticks until the stop area is relevant and the command is zero
    held = window(result, t_s + brake, t_free)
    vstop = max((max(abs(r.v), abs(r.omega)) for r in held), default=math.nan)
    out.append(Claim(f"stands still while the {stop.duration:g} s stop {stop.area['id']} is on it "
                     f"({t_s:g}-{t_free:g} s)", bool(held) and vstop < 1e-3,
                     f"max |v|, |omega| in {t_s + brake:g}-{t_free:g} s = {vstop:.4f}"))
    after = window(result, t_free + 0.2, t_free + 7.0)
    vafter = max((abs(r.v) for r in after), default=0.0)
    out.append(Claim("then drives on", vafter > 0.05, f"max |v| in {t_free + 0.2:g}-{t_free + 7:g} s = {vafter:.2f} m/s"))
    return out


def _exp3(result: RunResult) -> list[Claim]:
    out = reached(result, ["G1", "G2"]) + safe_run_claims(result)
    bm = result.behavior_map
    drive = [b for b in bm.bas if b.EB_type in bm.knowledge.control.drive_types]
    on_l2 = bool(drive) and all("L2" in b.source_sas for b in drive)
    out.append(Claim("after G1 the drive area moves to lane L2", on_l2,
                     ", ".join(f"{b.id} on {'+'.join(b.source_sas)}" for b in drive) or "no drive area"))
    d = drive[0].parameter("direction array") if drive else None
    down = d is not None and d[1] < -0.99
    out.append(Claim("with its direction toward G2 (down)", down, f"direction {d}"))
    t1 = goal_time(result, "G1")
    heads = [r.theta for r in result.records if t1 is not None and r.t > t1]
    turned = any(abs(math.remainder(th + math.pi / 2, math.tau)) < 0.2 for th in heads)
    out.append(Claim("the robot turns toward G2", turned,
                     f"heading reached {min(heads, key=lambda h: abs(math.remainder(h + math.pi / 2, math.tau))):.2f} rad"
                     if heads else "no samples after G1"))
    return out


def _exp4(result: RunResult) -> list[Claim]:
    out = reached(result, ["G6"]) + safe_run_claims(result)
    human = result.scenario.humans[0]
    bin_poly = result.scenario.obstacles[0].polygon
    bx = bin_poly.bounds[2]  # the bin's east edge: the robot comes from the east
    arrive = human.start + human._cum[1] / human.speed if len(human.path) > 1 else human.start
    leave = arrive + (human.waits[1] if len(human.waits) > 1 else 0.0)
    blocked = [r for r in window(result, arrive, leave) if r.x > bx]
    standing = [r for r in blocked if abs(r.v) < 1e-3]
    out.append(Claim("stops while the person and the bin block the lane",
                     len(standing) >= 20, f"{len(standing) * result.scenario.dt:.1f} s standing east of the bin "
                     f"while the person waits there ({arrive:.1f}-{leave:.1f} s)"))
    unclassified = max((r.unclassified_points for r in result.records), default=0)
    out.append(Claim("sees the bin as unclassified laser points (a no-enter area, SB13)", unclassified > 0,
                     f"up to {unclassified} unclassified points"))
    passed = [r for r in result.records if r.t > leave and r.x < bin_poly.bounds[0]]
    out.append(Claim("passes the bin once the person has left", bool(passed),
                     f"west of the bin at {passed[0].t:.1f} s" if passed else "never passed"))
    return out


EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment("exp1_progress_first", "5.2.1 priority Progress > Safety", "exp1_pillar_passage.yaml",
               PROGRESS_FIRST, _exp1),
    Experiment("exp1_safety_first", "5.2.1 priority Safety > Progress", "exp1_pillar_passage.yaml",
               SAFETY_FIRST, _exp1),
    Experiment("exp2_injected_areas", "5.2.2 injected avoid and stop areas", "exp2_injected_areas.yaml",
               None, _exp2),
    Experiment("exp3_goal_change", "5.2.3 goal changed from G1 to G2", "exp3_goal_change.yaml", None, _exp3),
    Experiment("exp4_human_and_bin", "5.2.4 a person and an unknown bin", "exp4_human_and_bin.yaml",
               None, _exp4),
)


def compare_exp1(progress: RunResult, safety: RunResult) -> list[Claim]:
    """§5.2.1: the Safety-first run takes longer and keeps more clearance from the pillar (paper: 16 s
    against 24 s)."""
    tp, ts = goal_time(progress, "G1"), goal_time(safety, "G1")
    cp = progress.summary["min_clearance"].get("pillar", math.nan)
    cs = safety.summary["min_clearance"].get("pillar", math.nan)
    return [Claim("Safety > Progress takes longer than Progress > Safety",
                  tp is not None and ts is not None and ts > tp,
                  f"{ts if ts is not None else float('nan'):.1f} s against {tp if tp is not None else float('nan'):.1f} s"
                  " (paper: 24 s against 16 s)"),
            Claim("the ratio of the two times lies within 1.2-1.9 (paper: 24 / 16 = 1.5)",
                  tp is not None and ts is not None and 1.2 <= ts / tp <= 1.9,
                  f"{ts / tp:.2f}" if tp and ts is not None else "n/a"),
            Claim("and keeps more clearance from the pillars", cs > cp,
                  f"{cs:.3f} m against {cp:.3f} m")]
