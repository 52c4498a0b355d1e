"""Where does this composition work? Poses sampled over the drivable region, each run through the loop.

The paper names semantic consistency and composability of behaviors as its key performance indicators and
says it cannot measure them (§6); §5.2.2 warns that a composition may leave only a zero input. This
module measures them on a given map before the robot moves (``kgcop analyze``):

1. **Samples.** A grid of ``resolution`` m over the drivable region (the union of the lanes and of the
   areas drive SBs run on); a cell centre is a sample position when the robot's footprint there does not
   touch a relevant no-enter area. Each position gets a few headings, relative to the local drive
   direction (along it and off it: ``headings``, degrees).
2. **The loop's first tick, per sample.** The behavior map is built as the control loop would build it on
   its first tick with the robot SA placed there (a fresh :class:`~kgcop.runtime.behavior_map.BehaviorMap`,
   the destination set), then the monitors, Algorithm 3 and one MPC solve from standstill
   (:meth:`kgcop.runtime.safety.Controller.step`, no wall-clock deadline).
3. **Classes.** ``progress`` — the planned motion advances at least ``progress_min`` m along a drive
   direction or toward the destination over the horizon; ``zero_input`` — only a standstill is left (a
   Standstill constraint, or a plan with |u| < ``zero_eps`` throughout: the §5.2.2 case); ``infeasible`` —
   the solver finds no admissible input (a safe stop); ``no_drive`` — no drive BA applies, so nothing says
   where to go and the robot stands; ``no_progress`` — it moves but does not advance (turns in place,
   backs off); ``at_goal`` — the standstill of the destination's own stop area (the goal, not a failure).
   Where objectives or constraints are dismissed, replaced or merged (Algorithm 3, :class:`Fate`), the
   pair of SBs, the winner, the intentions and where it happens are recorded as ``conflicts``.
4. **Regions and routes.** Connected cells of a non-progress class form regions. The goal is reachable
   when progress cells lead into it (8-neighbour moves not against the local drive direction); a deadlock
   region *cuts every route* when there are progress cells from which the goal would be reachable through
   the non-progress cells but is not reachable around them.

Cost: the behavior map is generated once per *signature* — the relations of the footprint to the SAs the
robot-dependent SBs filter on (and, for ``toward_destination``, the side of the destination it is on) —
since the BAs cannot differ between two poses with the same signature. The MPC solves dominate: with
``stride`` > 1 (a power of two) they run first on a coarse lattice of every ``stride``-th cell, then by
quadtree refinement: a block whose four corners agree on every heading's class and whose cells all have
the corners' COP shape (the function ids, intentions and SBs of the kept terms) is filled in from them;
any other block is split in four and the new corners are solved, down to single cells (``stride=1``: every
sample is solved). ``workers`` > 1 shares both passes among forked processes.

Units: m, rad (headings in degrees on the command line); the map frame.
"""
from __future__ import annotations

import math
import os
import sys
import time
import warnings
from collections import Counter, deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Point, Polygon, box
from shapely.geometry.base import BaseGeometry

from kgcop.assembly import RobotDescription, build_controller, compile_sources, default_priority
from kgcop.errors import InvalidInput
from kgcop.runtime import spatial
from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.behavior_map import BehaviorMap, BehaviorMapWarning
from kgcop.runtime.compiled import KG, ClassLeaf, FilterNode, Knowledge, Plan, SALeaf, leaves
from kgcop.runtime.cop import generate_cop
from kgcop.runtime.mpc import MPCSettings
from kgcop.runtime.priority import parse_priority
from kgcop.runtime.spec import lookahead_region, robot_footprint

__all__ = ["CLASSES", "Analysis", "AnalysisSettings", "analyze"]

PROGRESS, ZERO_INPUT, INFEASIBLE, NO_DRIVE, NO_PROGRESS, AT_GOAL = range(6)
#: class names by code
CLASSES = ("progress", "zero_input", "infeasible", "no_drive", "no_progress", "at_goal")
#: which non-progress class a cell gets when its headings disagree: the most frequent, ties by this rank
_SEVERITY = {INFEASIBLE: 5, ZERO_INPUT: 4, NO_PROGRESS: 3, NO_DRIVE: 2, AT_GOAL: 1, PROGRESS: 0}
_NEEDS_SOLVE = -1
_BLOCKED = -2
_NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


@dataclass(frozen=True)
class AnalysisSettings:
    """Settings of :func:`analyze`. Units: m, degrees for ``headings``."""

    #: grid cell size (m)
    resolution: float = 0.25
    #: headings per position, degrees relative to the local drive direction (0 = along it)
    headings: tuple[float, ...] = (0.0, 45.0, -45.0)
    #: a plan that advances this far (m) over the MPC horizon along a drive direction or toward the
    #: destination is progress
    progress_min: float = 0.05
    #: |v|, |ω| below this (m/s, rad/s) over the whole horizon is a zero input
    zero_eps: float = 1e-3
    #: solve every stride-th cell first and fill uniform blocks from it (1: solve every sample)
    stride: int = 4
    #: worker processes (1: in this process)
    workers: int = 1
    #: MPC solver ("ipopt" or "sqpmethod")
    solver: str = "ipopt"
    #: progress cells cut off from the goal count only above this area (m²); None: the footprint's area
    min_cut_area: float | None = None

    def __post_init__(self) -> None:
        checks = ((self.resolution > 0 and math.isfinite(self.resolution), "resolution must be > 0 m"),
                  (len(self.headings) >= 1 and all(math.isfinite(h) for h in self.headings),
                   "give at least one finite heading"),
                  (self.progress_min > 0, "progress_min must be > 0 m"), (self.zero_eps > 0, "zero_eps must be > 0"),
                  (self.stride >= 1 and self.stride & (self.stride - 1) == 0,
                   "stride must be a power of two (1, 2, 4, 8, ...)"), (self.workers >= 1, "workers must be >= 1"))
        for ok, msg in checks:
            if not ok:
                raise InvalidInput(msg, node="analysis settings")


# --------------------------------------------------------------------------------------------------------
# What one cell saw
# --------------------------------------------------------------------------------------------------------
@dataclass
class CellInfo:
    """The solver-free part of one sample position (the same for all its headings)."""

    code: int                               # a class code, _NEEDS_SOLVE or _BLOCKED
    cause: str = ""
    shape: tuple[Any, ...] = ()             # the COP's kept (function_id, intention, SB): equal shape, same kind
    directions: tuple[tuple[float, float], ...] = ()
    sbs: tuple[str, ...] = ()               # SBs of the relevant BAs
    conflicts: tuple[tuple[str, ...], ...] = ()
    signature: tuple[Any, ...] = ()          # the behavior-map signature (Sampler.signature)


@dataclass
class SignatureBAs:
    """The non-continuous BAs of one signature, with an STRtree for the look-ahead query."""

    bas: list[BehaviorArea]
    tree: Any
    continuous_plans: bool

    def near(self, region: BaseGeometry) -> list[BehaviorArea]:
        return [self.bas[i] for i in sorted(self.tree.query(region, predicate="intersects"))]


class Sampler:
    """Builds what the control loop's first tick sees at a pose, and classifies it. One per process."""

    def __init__(self, knowledge: Knowledge, robot: RobotDescription, priority: Sequence[str], goal: str | None,
                 settings: AnalysisSettings):
        self.knowledge = knowledge
        self.robot = robot
        self.priority = tuple(priority)
        self.goal = goal
        self.settings = settings
        self.spec = knowledge.control
        self.radius = robot.radius
        vocab = knowledge.vocabulary
        robot_cls = KG + "Robot"
        sig_classes: set[str] = set()
        sig_ids: set[str] = set()
        token_classes: set[str] = set()
        dep: dict[str, Plan] = {}       # non-continuous SBs that filter on the robot: once per signature
        moving: dict[str, Plan] = {}    # continuous SBs whose BAs move with the robot: once per sample
        rest: dict[str, Plan] = {}      # the others: once
        present = {c for sa in knowledge.sas for c in sa.classes}
        for sid, plan in knowledge.plans.items():
            lv = list(leaves(plan.tree))
            robot_leaf = any((isinstance(x, ClassLeaf) and robot_cls in vocab.closure(x.cls)) for x in lv)
            if spatial.TSQS[plan.tsq].needs_robot or (robot_leaf and plan.continuous):
                first = _first_leaf(plan)
                if (isinstance(first, ClassLeaf) and first.cls in present) or \
                        (isinstance(first, SALeaf) and any(sa.id == first.sa_id for sa in knowledge.sas)):
                    moving[sid] = plan
                # else: its first argument has no SA in the map (humans, laser points): it yields nothing
            elif robot_leaf or plan.has_tokens:     # toward_destination depends on where the robot is
                dep[sid] = plan
                sig_classes |= {x.cls for x in lv if isinstance(x, ClassLeaf) and robot_cls not in vocab.closure(x.cls)}
                sig_ids |= {x.sa_id for x in lv if isinstance(x, SALeaf)}
            else:
                rest[sid] = plan
            if plan.has_tokens and sid in dep:
                first = _first_leaf(plan)
                if isinstance(first, ClassLeaf):
                    token_classes.add(first.cls)
                else:
                    sig_ids.add(first.sa_id)
        self._rank = {sid: r for r, sid in enumerate(sorted(knowledge.plans))}
        static = [sa for sa in knowledge.sas if not sa.displaceable]
        self._sig_sas = [sa for sa in static if sa.id in sig_ids or sa.classes & sig_classes]
        self._sig_tree = shapely.STRtree([sa.geometry for sa in self._sig_sas]) if self._sig_sas else None
        self._token_ids = {sa.id for sa in static if sa.classes & token_classes} if self.goal else set()
        self._token_sas = [sa for sa in static if sa.id in self._token_ids and sa not in self._sig_sas]
        self._token_tree = shapely.STRtree([sa.geometry for sa in self._token_sas]) if self._token_sas else None
        self._axes: dict[str, tuple[tuple[float, float], float, float] | None] = {}
        self.goal_geometry = knowledge.sa(goal).geometry if goal else None
        self.entries: dict[tuple[Any, ...], SignatureBAs] = {}
        self.dep_bas: dict[tuple[Any, ...], list[BehaviorArea]] = {}
        self._controller: Any = None
        self.warnings: list[str] = []
        self._dep = self._subset(dep)
        self._moving_ids = sorted(moving)
        self._moving = self._subset(moving) if moving else None
        self._live: BehaviorMap | None = None
        bm = self._fresh(self._subset(rest, all_sas=True), None)
        self.rest_bas = list(bm.bas)

    def _subset(self, plans: dict[str, Plan], all_sas: bool = False) -> Knowledge:
        """The knowledge with only ``plans``, and only the map SAs their filters can select (and the goal)."""
        if all_sas:
            return replace(self.knowledge, plans=dict(plans))
        classes = {x.cls for p in plans.values() for x in leaves(p.tree) if isinstance(x, ClassLeaf)}
        ids = {x.sa_id for p in plans.values() for x in leaves(p.tree) if isinstance(x, SALeaf)} | {self.goal}
        sas = tuple(sa for sa in self.knowledge.sas if sa.id in ids or sa.classes & classes)
        return replace(self.knowledge, plans=dict(plans), sas=sas)

    # -- the behavior map at a pose ------------------------------------------------------------------
    def signature(self, x: float, y: float) -> tuple[Any, ...]:
        """What the BAs of non-continuous SBs can depend on at (x, y) (see the module docstring)."""
        disc = Point(x, y).buffer(self.radius, quad_segs=8)
        rel: list[tuple[Any, ...]] = []
        if self._sig_tree is not None:
            for i in sorted(self._sig_tree.query(disc, predicate="intersects")):
                g = self._sig_sas[i].geometry
                rel.append((self._sig_sas[i].id, bool(g.contains(disc)), bool(disc.contains(g)), self._side(i, x, y)))
        if self._token_tree is not None:
            for i in sorted(self._token_tree.query(disc, predicate="intersects")):
                sa = self._token_sas[i]
                rel.append((sa.id, None, None, self._side_of(sa, x, y)))
        return tuple(rel)

    def _side(self, i: int, x: float, y: float) -> int | None:
        sa = self._sig_sas[i]
        return self._side_of(sa, x, y) if sa.id in self._token_ids else None

    def _side_of(self, sa: Any, x: float, y: float) -> int | None:
        """Which side of the destination (along the SA's long axis) the robot is on: 0 before, 1 level
        with it, 2 past it — what ``toward_destination`` depends on (BehaviorMap._toward_destination_of)."""
        if sa.id not in self._axes:
            self._axes[sa.id] = _axis_extent(sa.geometry, self.goal_geometry)
        ax = self._axes[sa.id]
        if ax is None:
            return None
        u, lo, hi = ax
        p = u[0] * x + u[1] * y
        return 0 if p < lo else 2 if p > hi else 1

    def _ordered(self, bas: Iterable[BehaviorArea]) -> list[BehaviorArea]:
        """BAs in the order of :attr:`BehaviorMap.bas` (per SB in id order, each in evaluation order)."""
        return sorted(bas, key=lambda b: self._rank.get(b.semantic_behavior or "", len(self._rank)))

    def entry(self, x: float, y: float, theta: float) -> tuple[SignatureBAs, tuple[Any, ...]]:
        """The BAs of the non-continuous SBs at the pose (cached per signature) and the signature."""
        key = self.signature(x, y)
        hit = self.entries.get(key)
        if hit is None:
            dep = list(self._fresh(self._dep, (x, y, theta)).bas) if self._dep.plans else []
            self.dep_bas[key] = dep
            bas = self._ordered([*self.rest_bas, *dep])
            hit = self.entries[key] = SignatureBAs(bas, shapely.STRtree([b.polygon for b in bas]),
                                                   self._moving is not None)
        return hit, key

    def _fresh(self, knowledge: Knowledge, pose: tuple[float, float, float] | None) -> BehaviorMap:
        """A new behavior map, as the loop builds one: destination set, then the robot placed (which
        regenerates it). Its warnings are collected in :attr:`warnings`."""
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", BehaviorMapWarning)
            bm = BehaviorMap(knowledge, robot_radius=self.radius)
            if self.goal:
                bm.set_destination(self.goal)
            if pose is not None:
                bm.set_robot_pose(*pose)
            bm.bas  # noqa: B018 - generate now, inside the warning filter
        for w in caught:
            msg = str(w.message)
            if msg not in self.warnings:
                self.warnings.append(msg)
        return bm

    def bas_at(self, x: float, y: float, theta: float, region: BaseGeometry
               ) -> tuple[list[BehaviorArea], tuple[Any, ...]]:
        """The BAs near ``region`` at the pose (what ``BehaviorMap.bas_near`` gives the loop)."""
        entry, key = self.entry(x, y, theta)
        bas = entry.near(region)
        if self._moving is not None:
            if self._live is None:
                self._live = self._fresh(self._moving, (x, y, theta))
            self._live.set_robot_pose(x, y, theta)
            moved = [b for sid in self._moving_ids for b in self._live.bas_of(sid) if b.polygon.intersects(region)]
            bas = self._ordered([*bas, *moved])
        return bas, key

    # -- the solver-free part ------------------------------------------------------------------------
    def regions(self, x: float, y: float) -> tuple[Polygon, Polygon, Polygon]:
        """The monitor regions at (x, y) (footprint, look-ahead, proximity), as
        :meth:`Controller.monitor_regions` computes them."""
        ms = MPCSettings()
        return (robot_footprint(x, y, self.radius),
                lookahead_region(x, y, self.robot.v_max, ms.horizon, self.robot.dt, self.radius),
                robot_footprint(x, y, self.radius + ms.monitor_proximity))

    def cell(self, x: float, y: float) -> CellInfo:
        """Monitors and Algorithm 3 at (x, y): blocked, a class that needs no solver, or _NEEDS_SOLVE."""
        foot, look, near = self.regions(x, y)
        bas, sig = self.bas_at(x, y, 0.0, look)
        spec = self.spec
        relevant = spec.monitor(bas, foot, look, near)
        keep_out = spec.keep_out_types
        if any(b.EB_type in keep_out and b.polygon.intersects(foot) for b in bas):
            return CellInfo(_BLOCKED, signature=sig)
        objectives, constraints = spec.control_terms(relevant)
        cop = generate_cop(objectives, constraints, self.priority, [b.id for b in relevant], explain=True)
        by_id = {b.id: b for b in relevant}
        sb_of = {b.id: (b.semantic_behavior or "injected") for b in relevant}
        sbs = tuple(sorted(set(sb_of.values())))
        conflicts = []
        for f in cop.fates:
            if f.fate == "kept" or (f.fate == "merged" and all(tuple(w.parameter_value) == tuple(f.term.parameter_value)
                                                               for w in f.by)):
                continue      # a merge with an equal term changes nothing
            loser = sb_of.get(f.term.source_ba or "", "?")
            for w in f.by:
                winner = sb_of.get(w.source_ba or "", "?")
                if winner != loser:
                    fate = f"replaced:{f.replacement.function_id}" if f.replacement is not None else f.fate
                    conflicts.append((winner, w.function_id, w.intention_type, loser, f.term.function_id,
                                      f.term.intention_type, fate))
        # the COP's kind: which functions of which intention and SB it keeps (not how many, not where)
        shape = tuple(sorted({(t.function_id, t.intention_type, sb_of.get(t.source_ba or "", ""))
                              for t in (*cop.objectives, *cop.constraints)}))
        dirs = tuple(_directions(relevant, spec.drive_types))
        base = CellInfo(_NEEDS_SOLVE, shape=shape, directions=dirs, sbs=sbs,
                        conflicts=tuple(sorted(set(conflicts))), signature=sig)
        stops = [t for t in cop.constraints if t.function_id == "Standstill"]
        if stops:
            ba = by_id.get(stops[0].source_ba or "")
            at_goal = ba is not None and self.goal is not None and (
                self.goal in ba.source_sas or (self.goal_geometry is not None and
                                               ba.polygon.intersection(self.goal_geometry).area >= 0.5 * ba.polygon.area))
            base.code = AT_GOAL if at_goal else ZERO_INPUT
            base.cause = f"Standstill from {stops[0].source_ba} ({sb_of.get(stops[0].source_ba or '', '?')}, " \
                         f"{stops[0].intention_type})"
            return base
        if not any(b.EB_type in spec.drive_types for b in relevant):
            drive_sbs = sorted(p.sb for p in self.knowledge.plans.values() if p.eb_type in spec.drive_types)
            base.code = NO_DRIVE
            base.cause = "no drive area applies" + (
                f" ({', '.join(drive_sbs)} {'yields' if len(drive_sbs) == 1 else 'yield'} none here)" if drive_sbs
                else " (no drive SB)")
            return base
        return base

    # -- one solve -----------------------------------------------------------------------------------
    def controller(self) -> Any:
        if self._controller is None:
            self._controller = build_controller(self.spec, self.robot, solver=self.settings.solver, wall_clock=False)
        return self._controller

    def solve(self, x: float, y: float, theta: float, directions: Sequence[tuple[float, float]]) -> tuple[int, str]:
        """One MPC solve from standstill at the pose; the class and its cause."""
        ctl = self.controller()
        ctl.reset()
        regions = ctl.monitor_regions(x, y)
        bas, _ = self.bas_at(x, y, theta, regions.lookahead)
        _, diag = ctl.step((x, y, theta), bas, self.priority, regions=regions)
        res = ctl.last_result
        if diag.get("fallback") or res is None:
            return INFEASIBLE, str(diag.get("fallback") or "the solver did not run")
        U, X = np.asarray(res.U, dtype=float), np.asarray(res.X, dtype=float)
        d = X[-1, :2] - X[0, :2]
        gain = max((float(d @ np.asarray(v)) for v in directions), default=0.0)
        if self.goal_geometry is not None:
            gain = max(gain, float(self.goal_geometry.distance(Point(X[0, :2])) -
                                   self.goal_geometry.distance(Point(X[-1, :2]))))
        if gain >= self.settings.progress_min:
            return PROGRESS, ""
        from kgcop.analysis.explain import explain_controller
        ex = explain_controller(ctl, (x, y, theta), bas, diag)
        binding = [f"{t.function_id} ({_sb_of(ex, t.source_ba)}, {t.intention_type})" for t in ex.constraints
                   if t.active]
        why = ("binding: " + ", ".join(dict.fromkeys(binding))) if binding else \
            "no constraint binds: the objectives balance there"
        if float(np.max(np.abs(U))) < self.settings.zero_eps:
            return ZERO_INPUT, f"the MPC leaves only a standstill; {why}"
        return NO_PROGRESS, f"moves {float(np.hypot(*d)):.2f} m but advances {gain:.2f} m over the horizon; {why}"


def _sb_of(ex: Any, ba_id: str | None) -> str:
    for b in ex.bas:
        if b.id == ba_id:
            return b.semantic_behavior or "injected"
    return "?"


def _first_leaf(plan: Plan) -> ClassLeaf | SALeaf:
    node = plan.tree
    while isinstance(node, FilterNode):
        node = node.first
    return node


def _axis_extent(geometry: BaseGeometry, dest: BaseGeometry | None) -> tuple[tuple[float, float], float, float] | None:
    """The unit long axis of ``geometry``'s minimum rotated rectangle and the destination's extent along it,
    as :meth:`BehaviorMap._toward_destination_of` computes them."""
    if dest is None:
        return None
    rect = geometry.minimum_rotated_rectangle
    if not isinstance(rect, Polygon):
        return None
    (x0, y0), (x1, y1), (x2, y2) = list(rect.exterior.coords)[:3]
    e1, e2 = (x1 - x0, y1 - y0), (x2 - x1, y2 - y1)
    c, g = geometry.centroid, dest.centroid
    to_dest = (g.x - c.x, g.y - c.y)
    l1, l2 = math.hypot(*e1), math.hypot(*e2)
    if l1 < 1e-12 or l2 < 1e-12:
        return None
    if abs(l1 - l2) <= 0.01 * max(l1, l2):
        axis = e1 if abs(e1[0] * to_dest[0] + e1[1] * to_dest[1]) / l1 >= \
            abs(e2[0] * to_dest[0] + e2[1] * to_dest[1]) / l2 else e2
    else:
        axis = e1 if l1 > l2 else e2
    u = spatial.unit_vector(axis)
    pts = list(dest.exterior.coords) if isinstance(dest, Polygon) else [(g.x, g.y)]
    proj = [u[0] * px + u[1] * py for px, py in pts]
    return u, min(proj), max(proj)


def _directions(bas: Iterable[BehaviorArea], drive_types: frozenset[str]) -> Iterable[tuple[float, float]]:
    for b in bas:
        if b.EB_type in drive_types:
            for v in b.EB_parameter_value:
                if isinstance(v, (tuple, list)) and len(v) == 2:
                    n = math.hypot(float(v[0]), float(v[1]))
                    if n > 0:
                        yield (float(v[0]) / n, float(v[1]) / n)


# --------------------------------------------------------------------------------------------------------
# Worker processes (fork: the sampler is inherited, never pickled)
# --------------------------------------------------------------------------------------------------------
_SAMPLER: Sampler | None = None


def _cells_task(points: list[tuple[int, float, float]]
                ) -> tuple[list[tuple[int, CellInfo]], dict[tuple[Any, ...], list[BehaviorArea]], list[str]]:
    s = _SAMPLER
    assert s is not None
    before = set(s.dep_bas)
    out = [(i, s.cell(x, y)) for i, x, y in points]
    new = {k: bas for k, bas in s.dep_bas.items() if k not in before}
    return out, new, list(s.warnings)


def _solve_task(tasks: list[tuple[int, int, float, float, float, tuple[tuple[float, float], ...]]]
                ) -> list[tuple[int, int, int, str]]:
    s = _SAMPLER
    assert s is not None
    return [(i, h, *s.solve(x, y, th, dirs)) for i, h, x, y, th, dirs in tasks]


class _Runner:
    """Runs tasks in this process or in forked workers, with a progress bar on a terminal."""

    def __init__(self, sampler: Sampler, workers: int, progress: Callable[[str, int, int], None] | None):
        global _SAMPLER
        _SAMPLER = sampler
        self.sampler = sampler
        self.progress = progress
        self.pool = None
        if workers > 1:
            import multiprocessing as mp
            try:
                ctx = mp.get_context("fork")
            except ValueError:   # no fork on this platform: run here
                ctx = None
            if ctx is not None:
                self.pool = ctx.Pool(workers)
        self.workers = workers if self.pool is not None else 1

    def map(self, fn: Callable[[list[Any]], Any], items: list[Any], label: str, chunk: int) -> list[Any]:
        chunks = [items[i:i + chunk] for i in range(0, len(items), chunk)]
        out: list[Any] = []
        done = 0
        if self.progress:
            self.progress(label, 0, len(items))
        results: Iterable[Any] = (self.pool.imap_unordered(fn, chunks) if self.pool is not None
                                  else (fn(c) for c in chunks))
        for c, r in zip(chunks, results):
            out.append(r)
            done += len(c)
            if self.progress:
                self.progress(label, done, len(items))
        return out

    def close(self) -> None:
        global _SAMPLER
        if self.pool is not None:
            self.pool.close()
            self.pool.join()
        _SAMPLER = None


def terminal_progress(label: str, done: int, total: int) -> None:
    """A progress bar on stderr (used by ``kgcop analyze`` when stderr is a terminal)."""
    width = 30
    k = int(width * done / max(total, 1))
    sys.stderr.write(f"\r  {label:<18} [{'#' * k}{'.' * (width - k)}] {done}/{total}")
    if done >= total:
        sys.stderr.write("\n")
    sys.stderr.flush()


# --------------------------------------------------------------------------------------------------------
# The result
# --------------------------------------------------------------------------------------------------------
@dataclass
class Region:
    """A connected region of cells of one non-progress class."""

    id: str
    cls: str
    cells: list[int]
    polygon: BaseGeometry
    area: float
    samples: int
    sbs: list[str]
    cause: str

    def to_feature(self) -> dict[str, Any]:
        c = self.polygon.representative_point()
        return {"type": "Feature", "id": self.id, "geometry": shapely.geometry.mapping(self.polygon),
                "properties": {"id": self.id, "class": self.cls, "area_m2": round(self.area, 4),
                               "cells": len(self.cells), "samples": self.samples, "sbs": self.sbs,
                               "cause": self.cause, "label_point": [round(c.x, 3), round(c.y, 3)]}}


@dataclass
class Analysis:
    """What :func:`analyze` found (see the module docstring). ``to_dict`` is ``analysis.json``."""

    files: list[str]
    priority: tuple[str, ...]
    goal: str | None
    settings: AnalysisSettings
    robot: RobotDescription
    origin: tuple[float, float]
    shape: tuple[int, int]
    cells: dict[int, tuple[float, float]]
    classes: dict[int, list[int]]              # cell -> class per heading
    infos: dict[int, CellInfo]
    inferred: set[int]
    regions: list[Region]
    conflicts: list[dict[str, Any]]
    findings: list[dict[str, Any]]
    bas: list[BehaviorArea]                    # every BA any sample saw (the union of the behavior maps)
    reach: dict[str, Any]
    timing: dict[str, float]
    solves: int
    signatures: int
    sas: Any = field(default=None, repr=False)

    @property
    def counts(self) -> dict[str, int]:
        c = Counter(CLASSES[k] for ks in self.classes.values() for k in ks)
        return {name: c.get(name, 0) for name in CLASSES}

    @property
    def samples(self) -> int:
        return sum(len(v) for v in self.classes.values())

    @property
    def composability(self) -> float:
        """Share of the sampled poses (those at the goal left out) classified progress, 0-1."""
        c = self.counts
        n = self.samples - c["at_goal"]
        return c["progress"] / n if n else 0.0

    @property
    def exit_code(self) -> int:
        """0: nothing worse than warnings; 1: the goal is unreachable or a deadlock cuts every route to it."""
        return 1 if any(f["severity"] == "error" for f in self.findings) else 0

    def cell_class(self, i: int) -> int:
        ks = self.classes[i]
        if all(k == PROGRESS for k in ks):
            return PROGRESS
        c = Counter(k for k in ks if k != PROGRESS)
        return max(c, key=lambda k: (c[k], _SEVERITY[k]))

    def classify(self, x: float, y: float) -> str | None:
        """The class of the cell at (x, y), or None if it was not sampled."""
        r = self.settings.resolution
        i = math.floor((y - self.origin[1]) / r) * self.shape[1] + math.floor((x - self.origin[0]) / r)
        return CLASSES[self.cell_class(i)] if i in self.classes else None

    def to_dict(self) -> dict[str, Any]:
        s = self.settings
        return {
            "composability": round(self.composability, 6),
            "counts": self.counts,
            "samples": self.samples,
            "positions": len(self.classes),
            "priority": list(self.priority),
            "goal": self.goal,
            "resolution": s.resolution,
            "headings_deg": list(s.headings),
            "robot": {"radius": self.robot.radius, "v_max": self.robot.v_max, "omega_max": self.robot.omega_max,
                      "kinematics": self.robot.kinematics, "dt": self.robot.dt},
            "settings": {"progress_min": s.progress_min, "zero_eps": s.zero_eps, "stride": s.stride,
                         "workers": s.workers, "solver": s.solver},
            "files": list(self.files),
            "conflicts": self.conflicts,
            "regions": [{k: v for k, v in r.to_feature()["properties"].items()} for r in self.regions],
            "findings": self.findings,
            "reachability": self.reach,
            "exit_code": self.exit_code,
            "cost": {"solves": self.solves, "inferred_positions": len(self.inferred),
                     "behavior_map_signatures": self.signatures, **{k: round(v, 3) for k, v in self.timing.items()}},
        }

    def regions_geojson(self) -> dict[str, Any]:
        return {"type": "FeatureCollection", "name": "non-progress regions",
                "features": [r.to_feature() for r in self.regions]}


# --------------------------------------------------------------------------------------------------------
# The analysis
# --------------------------------------------------------------------------------------------------------
def drivable_region(knowledge: Knowledge) -> BaseGeometry:
    """The union of the lanes and of the map SAs drive SBs run on (the first leaf of their filter)."""
    lane = KG + "Lane"
    drive = knowledge.control.drive_types
    classes, ids = {lane}, set()
    for plan in knowledge.plans.values():
        if plan.eb_type in drive:
            first = _first_leaf(plan)
            if isinstance(first, ClassLeaf):
                classes.add(first.cls)
            else:
                ids.add(first.sa_id)
    geoms = [sa.geometry for sa in knowledge.sas if not sa.displaceable and
             (sa.id in ids or classes & sa.classes) and sa.geometry.area > 0]
    return shapely.union_all(geoms) if geoms else Polygon()


def default_goal(knowledge: Knowledge) -> str | None:
    """The map's destination if it declares one, else its first goal by id, else None."""
    dest = [sa.id for sa in knowledge.sas if KG + "Destination" in sa.classes]
    if dest:
        return min(dest)
    goals = sorted(sa.id for sa in knowledge.sas if KG + "Goal" in sa.classes)
    return goals[0] if goals else None


def analyze(sources: Any, robot: RobotDescription | None = None, *, priority: str | Sequence[str] | None = None,
            goal: str | None = None, settings: AnalysisSettings | None = None,
            progress: Callable[[str, int, int], None] | None = None) -> Analysis:
    """Analyse the composition of ``sources`` (files, a graph or Knowledge) for ``robot`` (see the module
    docstring). ``goal`` is the destination (default: :func:`default_goal`); ``progress(label, done, total)``
    is called as the passes advance. Raises InvalidInput / UnreadableInput for bad input."""
    t0 = time.perf_counter()
    settings = settings or AnalysisSettings()
    robot = robot or RobotDescription()
    knowledge = compile_sources(sources)
    files = list(knowledge.files)
    order = default_priority(knowledge) if priority is None else \
        parse_priority(priority, knowledge.intentions, example=knowledge.priority)
    if goal is None:
        goal = default_goal(knowledge)
    elif goal not in {sa.id for sa in knowledge.sas} or KG + "Goal" not in knowledge.sa(goal).classes:
        goals = sorted(sa.id for sa in knowledge.sas if KG + "Goal" in sa.classes)
        raise InvalidInput(f"--goal {goal!r} is not a Goal SA of the map", node="--goal",
                           fix=f"use one of {', '.join(goals)}" if goals else "the map has no Goal SA")
    region = drivable_region(knowledge)
    if region.is_empty:
        raise InvalidInput("the map has no drivable region: no lane and no SA that a drive SB runs on",
                           fix="add kg:Lane SAs to the map, or an SB with EB_drive on an area class of the map")
    sampler = Sampler(knowledge, robot, order, goal, settings)
    res = settings.resolution
    x0, y0, x1, y1 = region.bounds
    nx, ny = max(1, math.ceil((x1 - x0) / res)), max(1, math.ceil((y1 - y0) / res))
    gx = x0 + (np.arange(nx) + 0.5) * res
    gy = y0 + (np.arange(ny) + 0.5) * res
    XX, YY = np.meshgrid(gx, gy)
    shapely.prepare(region)
    inside = shapely.contains_xy(region, XX.ravel(), YY.ravel())
    idx = np.flatnonzero(inside)
    pts = [(int(i), float(XX.ravel()[i]), float(YY.ravel()[i])) for i in idx]
    timing: dict[str, float] = {"setup_s": time.perf_counter() - t0}
    runner = _Runner(sampler, settings.workers, progress)
    try:
        # pass 1: the solver-free part of every position
        t1 = time.perf_counter()
        chunk = max(16, min(512, len(pts) // (4 * runner.workers) + 1))
        infos: dict[int, CellInfo] = {}
        sig_bas: dict[tuple[Any, ...], list[BehaviorArea]] = {}
        warn: list[str] = []
        for out, new, w in runner.map(_cells_task, pts, "behavior maps", chunk):
            infos.update(out)
            for k, bas in new.items():
                sig_bas.setdefault(k, bas)
            warn += [m for m in w if m not in warn]
        timing["pass1_s"] = time.perf_counter() - t1
        placeable = {i: inf for i, inf in infos.items() if inf.code != _BLOCKED}
        heads = [math.radians(h) for h in settings.headings]
        classes: dict[int, list[int]] = {}
        causes: dict[tuple[int, int], str] = {}
        need = []
        for i, inf in placeable.items():
            if inf.code == _NEEDS_SOLVE:
                need.append(i)
            else:
                classes[i] = [inf.code] * len(heads)
                for h in range(len(heads)):
                    causes[(i, h)] = inf.cause
        # pass 2: MPC solves, coarse lattice first, then the blocks that are not uniform
        t2 = time.perf_counter()
        _, inferred, n_solves = _solve_adaptive(runner, need, placeable, heads, settings, nx, XX, YY,
                                                     classes, causes)
        timing["pass2_s"] = time.perf_counter() - t2
    finally:
        runner.close()
    cells = {i: (float(XX.ravel()[i]), float(YY.ravel()[i])) for i in classes}
    sig_bas = {k: [*sampler.rest_bas, *dep] for k, dep in sig_bas.items()} or {(): list(sampler.rest_bas)}
    all_bas = _unique_bas([*sampler.rest_bas, *(b for dep in sig_bas.values() for b in dep)])
    analysis = Analysis(files=files, priority=order, goal=goal, settings=settings, robot=robot,
                        origin=(float(x0), float(y0)), shape=(ny, nx), cells=cells, classes=classes,
                        infos=placeable, inferred=inferred, regions=[], conflicts=[], findings=[], bas=all_bas,
                        reach={}, timing=timing, solves=n_solves, signatures=len(sig_bas), sas=knowledge.sas)
    t3 = time.perf_counter()
    analysis.regions = _regions(analysis, causes)
    analysis.conflicts = _conflicts(analysis)
    from kgcop.analysis.consistency import check_consistency
    analysis.findings = [{"severity": "info", "check": "behavior map", "message": m} for m in warn]
    analysis.findings += check_consistency(knowledge, analysis, sig_bas, region)
    analysis.reach = _reachability(analysis)
    analysis.findings += analysis.reach.pop("findings")
    timing["post_s"] = time.perf_counter() - t3
    timing["total_s"] = time.perf_counter() - t0
    return analysis


def _ba_key(b: BehaviorArea) -> tuple[Any, ...]:
    return (b.id, b.EB_type, b.intention_type, _hashable(b.EB_parameter_value), b.coordinates_x, b.coordinates_y)


def _hashable(v: Any) -> Any:
    return tuple(_hashable(x) for x in v) if isinstance(v, (list, tuple)) else v


def _unique_bas(bas: Iterable[BehaviorArea]) -> list[BehaviorArea]:
    seen: dict[tuple[Any, ...], BehaviorArea] = {}
    for b in bas:
        seen.setdefault(_ba_key(b), b)
    return list(seen.values())


def _solve_adaptive(runner: _Runner, need: list[int], infos: dict[int, CellInfo], heads: list[float],
                    settings: AnalysisSettings, nx: int, XX: np.ndarray, YY: np.ndarray,
                    classes: dict[int, list[int]], causes: dict[tuple[int, int], str]) -> tuple[set[int], set[int], int]:
    """Pass 2 (see the module docstring); fills ``classes`` and ``causes``; returns (solved, inferred, solves)."""
    xs, ys = XX.ravel(), YY.ravel()
    need_set = set(need)
    s = settings.stride

    def tasks_of(cells: Iterable[int]) -> list[tuple[Any, ...]]:
        out = []
        for i in cells:
            dirs = infos[i].directions
            base = math.atan2(dirs[0][1], dirs[0][0]) if dirs else 0.0
            for h, off in enumerate(heads):
                out.append((i, h, float(xs[i]), float(ys[i]), base + off, dirs))
        return out

    def run(cells: list[int], label: str) -> int:
        tasks = tasks_of(cells)
        if not tasks:
            return 0
        chunk = max(4, min(64, len(tasks) // (4 * runner.workers) + 1))
        for part in runner.map(_solve_task, tasks, label, chunk):
            for i, h, code, cause in part:
                classes.setdefault(i, [PROGRESS] * len(heads))[h] = code
                causes[(i, h)] = cause
        return len(tasks)

    if s <= 1:
        return need_set, set(), run(sorted(need_set), "MPC solves")
    # quadtree refinement: solve the corners of blocks of size s; a block whose corners agree (classes of
    # every heading, COP shape) and whose positions all have that shape is filled in; any other block is
    # split in four, the new corners solved, and so on down to single positions
    solved = {i for i in need_set if (i // nx) % s == 0 and (i % nx) % s == 0}
    n = run(sorted(solved), f"MPC solves (stride {s})")
    inferred: set[int] = set()
    blocks = {((i // nx) // s * s, (i % nx) // s * s) for i in need_set - solved}
    size = s
    while blocks:
        split: set[tuple[int, int]] = set()
        for r0, c0 in blocks:
            members = [r * nx + c for r in range(r0, r0 + size) for c in range(c0, c0 + size)
                       if r * nx + c in need_set and r * nx + c not in solved and r * nx + c not in inferred]
            if not members:
                continue
            corners = [(r0 + dr) * nx + c0 + dc if c0 + dc < nx else -1 for dr in (0, size) for dc in (0, size)]
            ok = all(k in solved for k in corners)
            if ok:
                ref, shape = classes[corners[0]], infos[corners[0]].shape
                ok = all(classes[k] == ref and infos[k].shape == shape for k in corners) and \
                    all(infos[i].shape == shape for i in members)
            if ok:
                for i in members:
                    classes[i] = list(ref)
                    for h in range(len(heads)):
                        causes[(i, h)] = causes.get((corners[0], h), "")
                    inferred.add(i)
            else:
                split.add((r0, c0))
        size //= 2
        if not split:
            break
        if size == 0:   # cannot happen with a power-of-two stride; solve what is left
            rest = sorted(i for i in need_set if i not in solved and i not in inferred)
            n += run(rest, "MPC solves (rest)")
            solved.update(rest)
            break
        new = set()
        blocks = set()
        for r0, c0 in split:
            for dr in (0, size, 2 * size):
                for dc in (0, size, 2 * size):
                    k = (r0 + dr) * nx + c0 + dc
                    if c0 + dc < nx and k in need_set and k not in solved and k not in inferred:
                        new.add(k)
            blocks |= {(r0 + a, c0 + b) for a in (0, size) for b in (0, size)}
        n += run(sorted(new), f"MPC solves (stride {size})")
        solved |= new
    return solved, inferred, n


# --------------------------------------------------------------------------------------------------------
# Regions, conflicts, routes
# --------------------------------------------------------------------------------------------------------
def _components(cells: Iterable[int], nx: int) -> list[list[int]]:
    todo = set(cells)
    out = []
    while todo:
        start = todo.pop()
        comp, queue = [start], deque([start])
        while queue:
            i = queue.popleft()
            r, c = divmod(i, nx)
            for dr, dc in _NEIGHBOURS:
                rr, cc = r + dr, c + dc
                if 0 <= cc < nx:
                    j = rr * nx + cc
                    if j in todo:
                        todo.discard(j)
                        comp.append(j)
                        queue.append(j)
        out.append(sorted(comp))
    out.sort(key=lambda comp: comp[0])
    return out


def _cell_polygon(a: Analysis, cells: Sequence[int]) -> BaseGeometry:
    """The union of the cells' squares (edges from the grid indices, so neighbours share them exactly)."""
    r = a.settings.resolution
    ox, oy = a.origin
    nx = a.shape[1]
    boxes = []
    for i in cells:
        row, col = divmod(i, nx)
        boxes.append(box(ox + col * r, oy + row * r, ox + (col + 1) * r, oy + (row + 1) * r))
    try:
        geom = shapely.coverage_union_all(boxes)
    except (AttributeError, shapely.errors.GEOSException):
        geom = shapely.union_all(boxes)
    return shapely.simplify(geom, r * 0.01)


def _regions(a: Analysis, causes: dict[tuple[int, int], str]) -> list[Region]:
    nx = a.shape[1]
    by_class: dict[int, list[int]] = {}
    for i in a.classes:
        k = a.cell_class(i)
        if k != PROGRESS:
            by_class.setdefault(k, []).append(i)
    out: list[Region] = []
    for k in sorted(by_class):
        for comp in _components(by_class[k], nx):
            sbs = Counter(sb for i in comp for sb in a.infos[i].sbs)
            cause = Counter(causes.get((i, h), "") for i in comp for h, kk in enumerate(a.classes[i]) if kk == k)
            out.append(Region(id=f"{CLASSES[k]}_{len([r for r in out if r.cls == CLASSES[k]]) + 1}", cls=CLASSES[k],
                              cells=comp, polygon=_cell_polygon(a, comp), area=len(comp) * a.settings.resolution ** 2,
                              samples=sum(sum(1 for kk in a.classes[i] if kk == k) for i in comp),
                              sbs=[sb for sb, _ in sbs.most_common()], cause=cause.most_common(1)[0][0] if cause else ""))
    out.sort(key=lambda r: (-r.area, r.id))
    return out


def _conflicts(a: Analysis) -> list[dict[str, Any]]:
    acc: dict[tuple[str, ...], list[int]] = {}
    for i, inf in a.infos.items():
        if i in a.classes:
            for c in inf.conflicts:
                acc.setdefault(c, []).append(i)
    out = []
    res = a.settings.resolution
    for (wsb, wfid, wint, lsb, lfid, lint, fate), cells in sorted(acc.items(), key=lambda kv: -len(kv[1])):
        xy = np.array([a.cells[i] for i in cells])
        mid = cells[len(cells) // 2]
        fate, _, rep = fate.partition(":")
        verb = "merged into" if fate == "merged" else "dismissed by"
        text = f"{lsb}'s {lfid} ({lint}) is {verb} {wsb}'s {wfid} ({wint})" + (f" and replaced by {rep}" if rep else "")
        out.append({"winner": {"sb": wsb, "function_id": wfid, "intention": wint},
                    "loser": {"sb": lsb, "function_id": lfid, "intention": lint}, "fate": fate,
                    **({"replacement": rep} if rep else {}), "text": text,
                    "where": {"positions": len(cells), "area_m2": round(len(cells) * res * res, 4),
                              "bbox": [round(float(v), 3) for v in (*xy.min(axis=0) - res / 2, *xy.max(axis=0) + res / 2)],
                              "example": [round(v, 3) for v in a.cells[mid]]}})
    return out


def _reachability(a: Analysis) -> dict[str, Any]:
    """Directed reachability of the goal over the cells (see the module docstring)."""
    findings: list[dict[str, Any]] = []
    out: dict[str, Any] = {"goal": a.goal, "findings": findings}
    if a.goal is None:
        findings.append({"severity": "warning", "check": "goal", "message": "the map has no goal: reachability "
                         "was not analysed and SBs on the destination yield nothing"})
        return out
    goal_geom = next(sa.geometry for sa in a.sas if sa.id == a.goal)
    nx = a.shape[1]
    res = a.settings.resolution
    shapely.prepare(goal_geom)
    goal_cells = {i for i in a.classes if a.cell_class(i) == AT_GOAL or goal_geom.contains(Point(a.cells[i]))}
    progress = {i for i in a.classes if any(k == PROGRESS for k in a.classes[i])}
    moving = {i for i in a.classes if a.cell_class(i) in (PROGRESS, ZERO_INPUT, INFEASIBLE, NO_PROGRESS)} | progress

    def reach(passable: set[int]) -> set[int]:
        seen = set(goal_cells)
        queue = deque(goal_cells)
        while queue:
            j = queue.popleft()
            rj, cj = divmod(j, nx)
            for dr, dc in _NEIGHBOURS:
                rr, cc = rj - dr, cj - dc     # a cell i with a move i -> j
                if not 0 <= cc < nx:
                    continue
                i = rr * nx + cc
                if i in seen or i not in passable:
                    continue
                dirs = a.infos[i].directions
                if dirs and not any(dc * d[0] + dr * d[1] >= -1e-9 for d in dirs):
                    continue
                seen.add(i)
                queue.append(i)
        return seen

    r_ok = reach(progress)
    r_full = reach(moving)
    out["goal_positions"] = len(goal_cells)
    out["positions_reaching_goal"] = len(r_ok - goal_cells)
    out["area_reaching_goal_m2"] = round(len(r_ok - goal_cells) * res * res, 4)
    if not goal_cells:
        findings.append({"severity": "error", "check": "unreachable goal", "message": f"goal {a.goal}: no sampled "
                         "pose lies in it (it is outside the drivable region, or the footprint does not fit)",
                         "fix": "put the goal on a lane, or make the lane reach it"})
        return out
    if not (r_ok - goal_cells):
        findings.append({"severity": "error", "check": "unreachable goal", "message": f"goal {a.goal} is "
                         "unreachable: from no sampled pose does the robot drive into it",
                         "fix": "check that a drive SB puts a drive area on a lane that leads into the goal"})
        return out
    cut = (r_full - r_ok) & progress - goal_cells
    min_area = a.settings.min_cut_area if a.settings.min_cut_area is not None else math.pi * a.robot.radius ** 2
    out["cut_off_positions"] = len(cut)
    if len(cut) * res * res >= min_area:
        comps = _components(cut, nx)
        blockers = []
        cut_nbrs = {(r + dr) * nx + c + dc for i in cut for r, c in [divmod(i, nx)] for dr, dc in _NEIGHBOURS}
        for reg in a.regions:
            if reg.cls in ("zero_input", "infeasible", "no_progress") and cut_nbrs & set(reg.cells) \
                    and set(reg.cells) & r_full:
                blockers.append(reg)
        where = ", ".join(f"{len(c) * res * res:.2f} m² around ({a.cells[c[len(c) // 2]][0]:.2f}, "
                          f"{a.cells[c[len(c) // 2]][1]:.2f})" for c in comps[:5])
        why = "; ".join(f"{r.id} ({r.area:.2f} m², {r.cause or r.cls}; SBs {', '.join(r.sbs[:4])})"
                        for r in blockers[:5]) or "non-progress cells"
        findings.append({"severity": "error", "check": "deadlock cuts every route",
                         "message": f"a deadlock region cuts every route to goal {a.goal} from {where}: {why}",
                         "regions": [r.id for r in blockers],
                         "fix": "lower the intention of the behavior that stops the robot there, shrink its area, or "
                                "give the robot a way around it"})
        out["cut_off_area_m2"] = round(len(cut) * res * res, 4)
    return out


def positions_of(a: Analysis, cls: str) -> list[tuple[float, float]]:
    """The sampled positions whose cell class is ``cls``."""
    k = CLASSES.index(cls)
    return [a.cells[i] for i in a.classes if a.cell_class(i) == k]


def default_workers() -> int:
    """The worker processes ``kgcop analyze`` uses by default: the CPUs available to it."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)
