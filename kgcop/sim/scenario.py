"""Scenario files: YAML described by a JSON Schema shipped in the package, loaded into frozen dataclasses.

:func:`load_scenario` reads a scenario YAML file (``yaml.safe_load`` semantics, at most 1 MiB, no aliases,
no duplicate keys), validates it against ``kgcop/schemas/scenario.schema.json`` (draft 2020-12, located
with ``kgcop.resources.schema_path("scenario")``), runs the checks a schema cannot express, checks the
files it names, and returns a :class:`Scenario` with absolute, resolved paths.

Errors name the file, the YAML path of the offending value (``robot.limits[1]``), its line and column, and
say how to fix it; every problem found is reported at once (``exc.problems`` holds them all):

* :class:`~kgcop.errors.UnreadableInput` (exit 2): the scenario or a file it names is missing, unreadable,
  too large, not UTF-8, or not parseable YAML (with line and column);
* :class:`~kgcop.errors.UnsafeInput` (exit 2): a path that is absolute, a URL, or escapes the allowed
  folder, or a YAML alias;
* :class:`~kgcop.errors.InvalidInput` (exit 1): the content does not conform (unknown key, with the nearest
  valid key suggested; wrong type; bad value; inconsistent fields).

Path policy
-----------
Paths (``map``, ``behaviors``) must be **relative**; they are resolved against the scenario file's folder,
symbolic links included, and the resolved file must lie inside **that folder** (or below it), or inside
kgcop's bundled data (``kgcop/data``, whose scenarios name ``../maps/...``). So a project
``x.yaml`` + ``maps/lab.geojson`` + ``behaviors/sb.ttl`` works with ``maps/lab.geojson``, while
``../other_project/map.ttl``, ``../../etc/x`` or ``/etc/x`` is refused. This keeps a scenario and its data
shippable as one folder and keeps a scenario from reading the files of a neighbouring project (a scenario
at the top of a temporary folder could otherwise name almost any file on the machine).
"""
from __future__ import annotations

import difflib
import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import jsonschema
import shapely
import yaml
from shapely.geometry import Polygon

from kgcop.errors import InvalidInput, KgcopError, Problem, UnreadableInput, UnsafeInput
from kgcop.resources import data_dir, schema_path
from kgcop.sim.laser import LaserConfig, LaserScanner
from kgcop.sim.world import KIND_UNKNOWN, Obstacle, ScriptedHuman, World
from kgcop.units import MAX_COORDINATE, MIN_DIRECTION_NORM

#: Largest scenario file read (bytes).
MAX_SCENARIO_BYTES = 1 << 20
#: Most control ticks of a run (duration / dt); the schema also bounds dt below (0.01 s) and the number of
#: behaviors files (64, once each: the same file named twice is read once), humans (50), obstacles (200),
#: events (1000) and vertices (1000 per polygon or path).
MAX_TICKS = 100_000
# positions (m, map frame) are bounded by kgcop.units.MAX_COORDINATE, as map geometry is
#: Longest integer accepted, in characters: Python cannot convert or print integers of more than 4300
#: digits, and 100 characters keep every integer within the float range.
_MAX_INT_CHARS = 100
_INT_TAG = "tag:yaml.org,2002:int"
_FLOAT_TAG = "tag:yaml.org,2002:float"


def _underflows(text: str) -> bool:
    """A YAML float such as 1.0e-400 that is not zero as written but zero as a float."""
    try:
        value = float(text.replace("_", ""))
    except ValueError:   # .inf, .nan
        return False
    return value == 0.0 and bool(re.match(r"^[^eE]*[1-9]", text))
MAP_SUFFIXES = (".ttl", ".jsonld", ".json", ".geojson")
BEHAVIOR_SUFFIXES = (".ttl", ".jsonld", ".json")
EVENT_ACTIONS = ("add_behavior_area", "set_priority", "set_goal", "remove_behavior_area", "laser_dropout")
# ---------------------------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class RobotSpec:
    """The simulated robot: ``start`` pose ``(x, y, theta)`` (m, m, rad; map frame), footprint ``radius``
    (m), ``v_max`` (m/s), ``omega_max`` (rad/s) and ``kinematics`` (``"unicycle"`` or ``"holonomic"``)."""

    start: tuple[float, float, float]
    radius: float
    v_max: float
    omega_max: float
    kinematics: str = "unicycle"

    @property
    def limits(self) -> tuple[float, float]:
        """``(v_max, omega_max)`` in m/s and rad/s."""
        return (self.v_max, self.omega_max)


@dataclass(frozen=True)
class StoreSpec:
    """``store:``: the semantic map is read from the PostGIS database at ``url`` (see ``docs/postgis.md``);
    ``robot_id`` names this robot in the fleet; ``tsq`` says where static BufferArea/AroundArea run."""

    url: str
    robot_id: str = "robot"
    tsq: str = "shapely"


@dataclass(frozen=True)
class FleetMember:
    """One robot of a fleet scenario (``robots:``): its id, its :class:`RobotSpec` and its goal sequence."""

    id: str
    robot: RobotSpec
    goals: tuple[str, ...]


@dataclass(frozen=True)
class Event:
    """A scheduled event: applies at time ``at`` (s); ``index`` is its position in the file's ``events``."""

    at: float
    index: int


@dataclass(frozen=True)
class AddBehaviorArea(Event):
    """Inject ``area`` — a BA in the paper's structure (§4.2.1, §5.2.2) as written in the file, with its
    ``id`` filled in — into the behavior map; it disappears after ``duration`` s if given (else permanent).
    ``frame == "robot"``: the coordinates and direction vectors are in the robot frame at time ``at``.
    The behavior map checks and converts it (:meth:`kgcop.runtime.behavior_map.BehaviorMap.inject`); the
    simulator runner checks every event's BA against the knowledge before the first tick."""

    area: Mapping[str, Any]
    duration: float | None = None
    frame: str = "map"

    @property
    def expires_at(self) -> float | None:
        """Time (s) at which the injected BA disappears, or None if permanent."""
        return None if self.duration is None else self.at + self.duration


@dataclass(frozen=True)
class SetPriority(Event):
    """Replace the priority between intentions (highest first)."""

    priority: tuple[str, ...]


@dataclass(frozen=True)
class SetGoal(Event):
    """Make Goal SA ``goal`` the Destination now."""

    goal: str


@dataclass(frozen=True)
class RemoveBehaviorArea(Event):
    """Remove the BA injected earlier with id ``area_id``."""

    area_id: str


@dataclass(frozen=True)
class LaserDropout(Event):
    """The laser returns no scan for ``at <= t < at + duration`` (s)."""

    duration: float


@dataclass(frozen=True)
class Expectations:
    """Outcome checks on a run's metrics summary (:mod:`kgcop.sim.metrics`). Unset fields are not checked."""

    goals_reached: tuple[str, ...] = ()
    goals_not_reached: tuple[str, ...] = ()
    max_time: float | None = None
    min_time: float | None = None
    no_collision: bool = False
    no_no_enter_entry: bool = False
    no_speed_limit_excess: bool = False
    no_solver_failure: bool = False
    min_clearance: tuple[tuple[str, float], ...] = ()

    def check(self, summary: Mapping[str, Any]) -> list[str]:
        """Failed expectations, one readable sentence each (empty list = all met)."""
        fails: list[str] = []
        reached = {g["id"]: g["t"] for g in summary.get("goals_reached", [])}
        for g in self.goals_reached:
            if g not in reached:
                fails.append(f"goal {g} was not reached")
                continue
            if self.max_time is not None and reached[g] > self.max_time:
                fails.append(f"goal {g} was reached at {reached[g]:.2f} s, after max_time {self.max_time:g} s")
            if self.min_time is not None and reached[g] < self.min_time:
                fails.append(f"goal {g} was reached at {reached[g]:.2f} s, before min_time {self.min_time:g} s")
        for g in self.goals_not_reached:
            if g in reached:
                fails.append(f"goal {g} was reached at {reached[g]:.2f} s but should not be")
        col = summary.get("collisions", {})
        if self.no_collision and col.get("ticks", 0):
            fails.append(f"collision during {col['ticks']} tick(s), first at {col.get('first_time')} s "
                         f"(with {', '.join(col.get('by_id', {})) or '?'})")
        ne = summary.get("no_enter", {})
        if self.no_no_enter_entry and ne.get("entries", 0):
            fails.append(f"{ne['entries']} no-enter entr{'y' if ne['entries'] == 1 else 'ies'}, "
                         f"first at {ne.get('first_time')} s")
        if self.no_speed_limit_excess:
            for eb, acc in summary.get("speed_limit_excess", {}).items():
                if acc.get("ticks", 0):
                    fails.append(f"speed limit of {eb} areas exceeded during {acc['ticks']} tick(s), first at "
                                 f"{acc.get('first_time')} s")
        sol = summary.get("solver", {})
        if self.no_solver_failure and sol.get("failures", 0):
            fails.append(f"the solver failed {sol['failures']} time(s): {sol.get('failures_by_status')}")
        clearance = summary.get("min_clearance", {})
        for kind, need in self.min_clearance:
            if kind not in clearance:
                fails.append(f"no clearance to '{kind}' was measured (no body of that kind in the world)")
            elif clearance[kind] < need:
                fails.append(f"minimum clearance to {kind} was {clearance[kind]:.3f} m, below {need:g} m")
        return fails


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario. Paths are absolute and resolved; times s; lengths m; see the schema for each key.

    ``events`` are sorted by time (stable: same-time events keep their file order). ``humans`` and
    ``obstacles`` are ready-made simulator objects; the map's walls and pillars are not among
    ``obstacles`` (they come from the semantic map: pass them to :meth:`build_world`).
    """

    name: str
    path: Path
    #: the map file; None when the map comes from a database (``store``)
    map: Path | None
    behaviors: tuple[Path, ...]
    priority: tuple[str, ...]
    robot: RobotSpec
    goals: tuple[str, ...]
    duration: float
    dt: float
    events: tuple[Event, ...] = ()
    humans: tuple[ScriptedHuman, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    laser: LaserConfig = field(default_factory=LaserConfig)
    expect: Expectations | None = None
    description: str = ""
    #: ids of the SBs that are active (``behavior_subset:``); None = every SB of the behaviors files.
    behavior_subset: tuple[str, ...] | None = None
    #: line and column (1-based) of every value in the file, by YAML path
    marks: Mapping[tuple[Any, ...], tuple[int, int]] = field(default_factory=dict, repr=False, compare=False)
    #: ``store:``: read the map from a PostGIS database (None: from ``map``)
    store: StoreSpec | None = None
    #: ``robots:``: the fleet, the first robot being :attr:`robot` with :attr:`goals` (empty: one robot)
    fleet: tuple[FleetMember, ...] = ()

    @property
    def members(self) -> tuple[FleetMember, ...]:
        """Every robot of the run: the fleet, or the one robot (id ``robot``) with the scenario's goals."""
        return self.fleet or (FleetMember("robot", self.robot, self.goals),)

    def located(self, exc: KgcopError, path: Sequence[Any]) -> KgcopError:
        """``exc`` placed at YAML ``path`` of this file (file, path, line and column); returns it."""
        pr = exc.problem
        pr.file, pr.node = str(self.path), yaml_path(path)
        pos, up = None, tuple(path)
        while pos is None:
            pos = self.marks.get(up)
            if not up:
                break
            up = up[:-1]
        pr.line, pr.column = pos if pos else (None, None)
        exc.args = (str(pr),)
        return exc

    @property
    def n_ticks(self) -> int:
        """Number of control ticks in the run: ``round(duration / dt)``."""
        return round(self.duration / self.dt)

    def events_between(self, t0: float, t1: float) -> list[Event]:
        """Events with ``t0 <= at < t1`` (s), in order; use ``(t - dt/2, t + dt/2)`` to fire on the nearest
        tick."""
        return [e for e in self.events if t0 <= e.at < t1]

    def build_world(self, map_obstacles: Iterable[Obstacle] = (), robot: RobotSpec | None = None) -> World:
        """A :class:`World` with the robot (or ``robot``, a fleet member's), the humans, the scenario's unknown
        obstacles and ``map_obstacles`` (the walls and pillars of the semantic map, converted by the caller)."""
        r = self.robot if robot is None else robot
        return World([*map_obstacles, *self.obstacles], self.humans, start=r.start, radius=r.radius,
                     kinematics=r.kinematics, limits=r.limits, dt=self.dt)  # type: ignore[arg-type]

    def build_laser(self) -> LaserScanner:
        """A laser scanner configured from ``laser:``, with the ``laser_dropout`` events already scheduled."""
        scanner = LaserScanner(self.laser)
        for e in self.events:
            if isinstance(e, LaserDropout):
                scanner.drop(e.at, e.duration)
        return scanner


# ---------------------------------------------------------------------------------------------- YAML reading
Marks = dict[tuple[Any, ...], tuple[int, int]]


class _Loader(yaml.SafeLoader):
    """SafeLoader that refuses aliases (their expansion can be exponential); everything else is safe_load."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            ev = self.peek_event()
            raise _AliasError(ev.start_mark)
        return super().compose_node(parent, index)


class _AliasError(Exception):
    def __init__(self, mark: Any) -> None:
        self.mark = mark


_STR_TAG = "tag:yaml.org,2002:str"


def _walk_marks(node: yaml.Node, path: tuple[Any, ...], marks: Marks, key_marks: Marks,
                dups: list[tuple[tuple[Any, ...], Any]], bad_keys: list[tuple[tuple[Any, ...], Any]],
                long_ints: list[tuple[tuple[Any, ...], Any]]) -> None:
    """Record the line/column (1-based) of every value and key by YAML path; collect duplicate keys,
    keys that are not text (``on:`` is a boolean in YAML, ``1:`` a number, ``? [a]`` a list) and integers
    too long to convert or print (Python refuses more than 4300 digits)."""
    marks[path] = (node.start_mark.line + 1, node.start_mark.column + 1)
    if isinstance(node, yaml.ScalarNode) and node.tag == _INT_TAG and len(node.value) > _MAX_INT_CHARS:
        long_ints.append((path, node))
    if isinstance(node, yaml.ScalarNode) and node.tag == _FLOAT_TAG and _underflows(node.value):
        long_ints.append((path, node))   # reported with the too-long integers: a number that cannot be read
    if isinstance(node, yaml.MappingNode):
        seen: set[Any] = set()
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else None
            if not isinstance(k, yaml.ScalarNode) or k.tag != _STR_TAG:
                bad_keys.append((path + (key,), k))
            if key in seen:
                dups.append((path + (key,), k.start_mark))
            seen.add(key)
            key_marks[path + (key,)] = (k.start_mark.line + 1, k.start_mark.column + 1)
            _walk_marks(v, path + (key,), marks, key_marks, dups, bad_keys, long_ints)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            _walk_marks(v, path + (i,), marks, key_marks, dups, bad_keys, long_ints)


def yaml_path(path: Sequence[Any]) -> str:
    """A YAML path as written in messages: ``("robot", "limits", 1)`` -> ``robot.limits[1]``."""
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        elif re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", str(p)):
            out += ("." if out else "") + str(p)
        else:
            out += f"[{json.dumps(str(p))}]"
    return out or "(top level)"


def _read_yaml(path: Path) -> tuple[Any, Marks, Marks]:
    """Parse the scenario file; returns (data, value marks, key marks). Raises UnreadableInput/UnsafeInput."""
    f = str(path)
    try:
        size = path.stat().st_size
        if not path.is_file():
            raise UnreadableInput("not a regular file", file=f, fix="pass the path of a scenario .yaml file")
        if size > MAX_SCENARIO_BYTES:
            raise UnreadableInput(f"scenario file is {size} bytes, more than the limit of {MAX_SCENARIO_BYTES}",
                                  file=f, fix="scenario files are small; put large data in the map file")
        with path.open("rb") as fh:
            raw = fh.read(MAX_SCENARIO_BYTES + 1)
    except FileNotFoundError:
        raise UnreadableInput("scenario file not found", file=f, fix="check the path") from None
    except ValueError:  # a NUL character in the path
        raise UnreadableInput("the path contains a NUL character", file=repr(f), fix="check the path") from None
    except OSError as exc:
        raise UnreadableInput(f"cannot read the scenario file: {exc.strerror or exc}", file=f,
                              fix="check that the file exists and is readable") from None
    if len(raw) > MAX_SCENARIO_BYTES:
        raise UnreadableInput(f"scenario file is larger than {MAX_SCENARIO_BYTES} bytes", file=f)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise UnreadableInput(f"not UTF-8 text (byte {exc.start})", file=f, line=line,
                              fix="save the scenario as UTF-8") from None
    loader = None
    try:
        loader = _Loader(text)  # the reader refuses control characters already here
        node = loader.get_single_node()
        if node is None:
            raise InvalidInput("the scenario file is empty", file=f,
                               fix="start from a bundled scenario, e.g. kgcop/data/scenarios/*.yaml")
        marks: Marks = {}
        key_marks: Marks = {}
        dups: list[tuple[tuple[Any, ...], Any]] = []
        bad_keys: list[tuple[tuple[Any, ...], Any]] = []
        long_ints: list[tuple[tuple[Any, ...], Any]] = []
        _walk_marks(node, (), marks, key_marks, dups, bad_keys, long_ints)
        if long_ints:
            p, n = long_ints[0]
            what = (f"the number {n.value} is too small to be represented: it would be read as 0"
                    if n.tag == _FLOAT_TAG else f"a number of {len(n.value)} characters")
            raise InvalidInput(what, file=f, node=yaml_path(p),
                               line=n.start_mark.line + 1, column=n.start_mark.column + 1,
                               fix="write a plain number of a few digits; numbers are SI (m, s, m/s, rad, rad/s)")
        if bad_keys:
            p, k = bad_keys[0]
            where: dict[str, Any] = {"file": f, "line": k.start_mark.line + 1, "column": k.start_mark.column + 1}
            if isinstance(k, yaml.ScalarNode):
                raise InvalidInput(f"key {k.value!r} is not text (YAML reads it as {k.tag.rsplit(':', 1)[-1]})",
                                   node=yaml_path(p[:-1] + (k.value,)), fix=f"quote it: '{k.value}':", **where)
            raise InvalidInput("a key must be text, not a list or mapping", node=yaml_path(p[:-1]),
                               fix="write a plain key such as name:", **where)
        if dups:
            p, m = dups[0]
            raise InvalidInput(f"key '{p[-1]}' appears twice in the same mapping", file=f, node=yaml_path(p),
                               line=m.line + 1, column=m.column + 1, fix="keep one of them")
        data = loader.construct_document(node)
    except _AliasError as exc:
        raise UnsafeInput("YAML aliases (*name) are not accepted in scenario files", file=f,
                          line=exc.mark.line + 1, column=exc.mark.column + 1,
                          fix="write the value out instead of referring to an anchor") from None
    except yaml.constructor.ConstructorError as exc:
        mark = exc.problem_mark
        raise UnsafeInput(f"YAML tag not accepted: {exc.problem}", file=f,
                          line=mark.line + 1 if mark else None, column=mark.column + 1 if mark else None,
                          fix="scenario files are plain data: remove the '!!' tag") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        what = " ".join(s for s in (exc.context, exc.problem) if s)
        cm = exc.context_mark
        if cm is not None and mark is not None and (cm.line, cm.column) != (mark.line, mark.column):
            what += f" (the construct started at line {cm.line + 1}, column {cm.column + 1})"
        raise UnreadableInput(f"YAML syntax error: {what}", file=f,
                              line=mark.line + 1 if mark else None, column=mark.column + 1 if mark else None,
                              fix="check indentation, colons and brackets around that position") from None
    except yaml.reader.ReaderError as exc:
        line = text.count("\n", 0, exc.position) + 1
        column = exc.position - (text.rfind("\n", 0, exc.position) + 1) + 1
        what = f"character #x{exc.character:04x}" if isinstance(exc.character, int) else "a character"
        raise UnreadableInput(f"{what} is not allowed in YAML text", file=f, line=line, column=column,
                              fix="remove control characters; save the scenario as plain UTF-8 text") from None
    except yaml.YAMLError as exc:
        raise UnreadableInput(f"YAML error: {exc}", file=f) from None
    except RecursionError:
        raise UnreadableInput("YAML nesting is too deep", file=f,
                              fix="scenario files are a few levels deep; remove the nested brackets") from None
    finally:
        if loader is not None:
            loader.dispose()
    return data, marks, key_marks


# ---------------------------------------------------------------------------------------------- validation
@lru_cache(maxsize=1)
def scenario_schema() -> dict[str, Any]:
    """The bundled scenario JSON Schema (draft 2020-12)."""
    with schema_path("scenario").open(encoding="utf-8") as fh:
        return json.load(fh)


def _describe(v: Any) -> str:
    if v is None:
        return "nothing (null)"
    if isinstance(v, bool):
        return f"{str(v).lower()} (a boolean)"
    if isinstance(v, (int, float)):
        return f"{v!r} (a number)"
    if isinstance(v, str):
        return f"{v!r} (text)"
    if isinstance(v, list):
        return f"a list of {len(v)} item{'s' if len(v) != 1 else ''}"
    if isinstance(v, dict):
        return "a mapping"
    return type(v).__name__


_TYPE_WORDS = {"number": "a number", "integer": "an integer", "string": "text", "boolean": "true or false",
               "array": "a list", "object": "a mapping", "null": "null"}


def _is_number_text(v: Any) -> bool:
    if not isinstance(v, str):
        return False
    try:
        float(v)
        return True
    except ValueError:
        return False


class _Collector:
    """Collects problems with file, YAML path, line and column."""

    def __init__(self, file: str, marks: Marks, key_marks: Marks) -> None:
        self.file, self.marks, self.key_marks = file, marks, key_marks
        self.problems: list[tuple[type[KgcopError], Problem]] = []
        #: (mapping path, key) pairs already suggested for an unknown key: not reported again as missing
        self.suggested: set[tuple[tuple[Any, ...], str]] = set()

    def add(self, path: Sequence[Any], message: str, fix: str = "", *, key: bool = False,
            kind: type[KgcopError] = InvalidInput) -> None:
        node = tuple(path)
        pos = (self.key_marks.get(node) if key else None) or self.marks.get(node)
        up = node
        while pos is None and up:  # no mark for a missing value: point at the nearest enclosing one
            up = up[:-1]
            pos = self.marks.get(up)
        line, col = pos if pos else (None, None)
        self.problems.append((kind, Problem(file=self.file, node=yaml_path(node), message=message, fix=fix,
                                            line=line, column=col)))

    def raise_if_any(self) -> None:
        if not self.problems:
            return
        # exit-2 problems (files) take precedence in the exception type
        kinds = [k for k, _ in self.problems]
        kind = next((k for k in (UnsafeInput, UnreadableInput) if k in kinds), InvalidInput)
        first = self.problems[0][1]
        message, fix = first.message, first.fix
        if len(self.problems) > 1:  # the first problem's fix stays next to it, then the others
            rest = "\n".join(f"  also: {p.where()}: {p.message}" + (f" (fix: {p.fix})" if p.fix else "")
                             for _, p in self.problems[1:])
            message = message + (f" (fix: {fix})" if fix else "") + f"\n{rest}"
            fix = ""
        exc = kind(message, file=first.file, node=first.node, fix=fix, line=first.line, column=first.column)
        exc.problems = [p for _, p in self.problems]  # type: ignore[attr-defined]
        raise exc


def _schema_at(schema: Mapping[str, Any], root: Mapping[str, Any]) -> Mapping[str, Any]:
    """Follow a local ``$ref``."""
    while "$ref" in schema and schema["$ref"].startswith("#/"):
        node: Any = root
        for part in schema["$ref"][2:].split("/"):
            node = node[part]
        schema = node
    return schema


def _explain(err: jsonschema.ValidationError, root: Mapping[str, Any], out: _Collector) -> None:
    """Turn one jsonschema error into a user-facing problem."""
    path = list(err.absolute_path)
    v, inst, sch = err.validator, err.instance, err.schema
    last = path[-1] if path else None
    if v == "additionalProperties":
        allowed = sorted(sch.get("properties", {}))
        for extra in sorted(set(inst) - set(allowed), key=str):
            # prefer a key that is required and missing (robto -> robot), then any valid key
            missing = [k for k in sch.get("required", []) if k not in inst]
            near = difflib.get_close_matches(str(extra), missing, n=1, cutoff=0.5) or \
                difflib.get_close_matches(str(extra), allowed, n=1, cutoff=0.5)
            if near:
                out.suggested.add((tuple(path), near[0]))
            msg = f"unknown key '{extra}'" + (f"; did you mean '{near[0]}'?" if near else "")
            fix = f"rename it to '{near[0]}'" if near else f"valid keys here: {', '.join(allowed)}"
            out.add(path + [extra], msg, fix, key=True)
        return
    if v == "required":
        missing = [k for k in sch["required"] if k not in inst and (tuple(path), k) not in out.suggested]
        for k in missing:
            # inside an if/then of the top level the properties are the root's
            prop = sch.get("properties", {}).get(k) or (root.get("properties", {}).get(k, {}) if not path else {})
            desc = prop.get("description") or _schema_at(prop, root).get("description", "")
            out.add(path, f"missing key '{k}'", f"add '{k}:'" + (f" ({desc})" if desc else ""))
        return
    if v == "not" and not path and isinstance(inst, dict) and "robots" in inst:
        both = [k for k in ("robot", "goals") if k in inst]
        out.add([both[0]] if both else [], f"a fleet scenario (robots:) has no {' or '.join(both)}: every robot of "
                "robots: has its own start, limits and goals", f"remove {' and '.join(both)}, or remove robots:",
                key=True)
        return
    if v == "oneOf" and last is not None and all(set(s) == {"required"} for s in sch["oneOf"]):
        present = [a for a in EVENT_ACTIONS if isinstance(inst, dict) and a in inst]
        if not present:
            out.add(path, "this event has no action", f"add one of: {', '.join(EVENT_ACTIONS)}")
        else:
            out.add(path, f"an event has exactly one action; this one has {' and '.join(present)}",
                    "split it into several events with the same 'at'")
        return
    if v == "type":
        want = sch["type"] if isinstance(sch["type"], list) else [sch["type"]]
        words = " or ".join(_TYPE_WORDS.get(w, w) for w in want)
        fix = ""
        if "number" in want or "integer" in want:
            fix = "write a plain number; numbers are SI (m, s, m/s, rad, rad/s)"
            if _is_number_text(inst):
                fix = (f"YAML read {inst!r} as text: remove the quotes, and write exponents with a dot and a "
                       f"sign (1.0e+3, not 1e3 or 1.0e3)")
        out.add(path, f"expected {words}, got {_describe(inst)}", fix)
        return
    if v in ("enum", "const"):
        options = sch["enum"] if v == "enum" else [sch["const"]]
        near = difflib.get_close_matches(str(inst), [str(o) for o in options], n=1, cutoff=0.5) \
            if isinstance(inst, str) else []
        msg = f"{_describe(inst)} is not one of: {', '.join(map(str, options))}"
        out.add(path, msg + (f"; did you mean '{near[0]}'?" if near else ""),
                f"use '{near[0]}'" if near else f"write one of: {', '.join(map(str, options))}")
        return
    if v == "anyOf" and any(s.get("const") == "toward_destination" for s in sch["anyOf"]):
        foreign = next((c for c in inst if c.isdigit() and not c.isascii()), None) if isinstance(inst, str) else None
        if foreign is not None:
            out.add(path, f"{inst!r} has the digit {foreign!r} (U+{ord(foreign):04X}), which is not an ASCII digit",
                    'write the number with the digits 0-9, e.g. "0.2 m/s"')
            return
        out.add(path, f"{_describe(inst)} is not an EB parameter value",
                'write a number (SI), a number with a unit such as "0.2 m/s" or "40 deg/s", a direction '
                '[dx, dy], or "toward_destination"')
        return
    if v in ("minItems", "maxItems"):
        lo, hi = sch.get("minItems"), sch.get("maxItems")
        if last in ("priority", "set_priority"):
            out.add(path, "the priority must name every intention once, highest first",
                    "e.g. [NoDamage, CompleteTask, Safety, Progress]")
            return
        n = len(inst)
        if lo == hi:
            need = f"exactly {lo}"
        elif v == "minItems":
            need = f"at least {lo}"
        else:
            need = f"at most {hi}"
        hint = {"start": "[x, y, theta] in m, m, rad", "limits": "[v_max, omega_max] in m/s, rad/s",
                "polygon": "three or more [x, y] vertices", "path": "[[x, y], ...]"}.get(str(last), "")
        count = lo if lo == hi or v == "minItems" else hi
        out.add(path, f"expected {need} item{'s' if count != 1 else ''}, got {n}",
                f"write {hint}" if hint else "")
        return
    if v == "uniqueItems":
        seen: dict[str, int] = {}
        where = None
        for i, x in enumerate(inst):
            key = json.dumps(x, sort_keys=True)
            if key in seen:
                where = (i, key)
                break
            seen[key] = i
        what = "intention" if last in ("priority", "set_priority") else "value"
        if where is None:
            out.add(path, f"{what}s must not repeat", "list each only once")
        else:
            out.add(path + [where[0]], f"{what} {where[1]} appears more than once (first at "
                    f"{yaml_path(path + [seen[where[1]]])})", "list each only once")
        return
    if v in ("minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum"):
        op = {"minimum": ">=", "exclusiveMinimum": ">", "maximum": "<=", "exclusiveMaximum": "<"}[v]
        out.add(path, f"{inst!r} is out of range: must be {op} {err.validator_value}",
                _schema_at(sch, root).get("description", ""))
        return
    if v == "pattern":
        if "A-Za-z_" in sch["pattern"]:
            out.add(path, f"{inst!r} is not a valid id",
                    "an id starts with a letter or '_' and has only letters, digits, '_', '.', '-'")
        else:
            out.add(path, f"{inst!r} has the wrong form", sch.get("description", f"match {sch['pattern']}"))
        return
    if v == "minLength":
        out.add(path, "must not be empty")
        return
    if v == "propertyNames":
        out.add(path, f"key {inst!r} is not a valid kind name" if not isinstance(inst, dict) else err.message,
                "kinds are lower case: wall, pillar, unknown, human, ...")
        return
    out.add(path, err.message)


def _walk_floats(data: Any, path: tuple[Any, ...], out: _Collector) -> None:
    if isinstance(data, float) and not math.isfinite(data):
        out.add(path, f"{data!r} is not a finite number", "write a finite number")
    elif isinstance(data, dict):
        for k, v in data.items():
            _walk_floats(v, path + (k,), out)
    elif isinstance(data, list):
        for i, v in enumerate(data):
            _walk_floats(v, path + (i,), out)


def _in_range(values: Iterable[tuple[tuple[Any, ...], Any]], out: _Collector) -> bool:
    """Report positions (m, map frame) beyond :data:`MAX_COORDINATE`; True when all are finite (NaN and
    infinity are reported by :func:`_walk_floats`) and within it."""
    ok = True
    for path, v in values:
        if isinstance(v, float) and not math.isfinite(v):
            ok = False
        elif isinstance(v, (int, float)) and abs(v) >= MAX_COORDINATE:
            out.add(path, f"{v:g} m is too far from the map origin (the bound is {MAX_COORDINATE:g} m)",
                    "write positions in metres in the map frame")
            ok = False
    return ok


def _check_ring(xs: Sequence[float], ys: Sequence[float], path: tuple[Any, ...], out: _Collector) -> bool:
    poly = Polygon(list(zip(xs, ys)))
    if poly.convex_hull.area <= 0.0:  # not poly.area: the lobes of a bow tie cancel to 0
        out.add(path, "the polygon has no area (its vertices are collinear or repeated)",
                "give three or more vertices that enclose an area")
        return False
    if not poly.is_valid:
        out.add(path, f"the polygon is not simple: {shapely.is_valid_reason(poly)}",
                "order the vertices around the boundary so that edges do not cross")
        return False
    return True


def _check_content(d: dict[str, Any], out: _Collector) -> None:
    """Checks a JSON Schema cannot express, on schema-valid data."""
    _walk_floats(d, (), out)
    if "robots" in d:
        for i, rob in enumerate(d["robots"]):
            _in_range([(("robots", i, "start", j), rob["start"][j]) for j in (0, 1)], out)
        ids = [rob["id"] for rob in d["robots"]]
        for i, rid in enumerate(ids):
            if rid in ids[:i]:
                out.add(("robots", i, "id"), f"robot id '{rid}' is used twice", "give every robot its own id")
    else:
        _in_range([(("robot", "start", j), d["robot"]["start"][j]) for j in (0, 1)], out)
    for i, h in enumerate(d.get("humans", [])):
        _in_range([(("humans", i, "path", k, j), q[j]) for k, q in enumerate(h["path"]) for j in (0, 1)], out)
        if "waits" in h and len(h["waits"]) != len(h["path"]):
            out.add(("humans", i, "waits"), f"{len(h['waits'])} wait time(s) for {len(h['path'])} path vertices",
                    "give one dwell time (s) per vertex of 'path', 0 where the person does not stop")
    duration = d["duration"]
    if d["dt"] > duration:
        out.add(("dt",), f"dt {d['dt']} s is longer than the duration {duration} s", "use a smaller dt")
    elif duration / d["dt"] > MAX_TICKS:
        out.add(("duration",), f"duration {duration:g} s at dt {d['dt']:g} s is {duration / d['dt']:.0f} ticks, more "
                f"than the {MAX_TICKS} kgcop simulates", "shorten the duration or use a larger dt")
    laser = d.get("laser", {})
    if laser.get("range_min", 0.0) >= laser.get("range_max", 30.0):
        out.add(("laser", "range_min"), "range_min must be smaller than range_max", "lower range_min")

    known_ids: dict[str, float] = {}
    goal_targets = set(d["goals"]) if "goals" in d else {g for rob in d["robots"] for g in rob["goals"]}
    for i, ev in enumerate(d.get("events", [])):
        p = ("events", i)
        if ev["at"] > duration:
            out.add(p + ("at",), f"the event at {ev['at']} s is after the end of the run ({duration} s)",
                    "move it earlier or extend 'duration'")
        if "add_behavior_area" not in ev:
            for k in ("duration", "frame"):
                if k in ev:
                    out.add(p + (k,), f"'{k}' only applies to add_behavior_area events", f"remove '{k}'",
                            key=True)
        if "add_behavior_area" in ev:
            ba = ev["add_behavior_area"]
            bp = p + ("add_behavior_area",)
            ba_id = ba.get("id", f"event{i}_{ba['EB_type']}")
            if ba_id in known_ids:
                out.add(bp + ("id",), f"BA id '{ba_id}' is used by two add_behavior_area events",
                        "give each injected BA its own id")
            known_ids[ba_id] = ev["at"]
            xs, ys = ba["coordinates_x"], ba["coordinates_y"]
            if len(xs) != len(ys):
                out.add(bp + ("coordinates_y",), f"coordinates_x has {len(xs)} values but coordinates_y has "
                        f"{len(ys)}", "give one x and one y per vertex")
            elif _in_range([(bp + (k, j), v) for k in ("coordinates_x", "coordinates_y")
                            for j, v in enumerate(ba[k])], out):
                _check_ring(xs, ys, bp + ("coordinates_x",), out)
            if len(ba["EB_parameter_type"]) != len(ba["EB_parameter_value"]):
                out.add(bp + ("EB_parameter_value",), f"{len(ba['EB_parameter_value'])} value(s) for "
                        f"{len(ba['EB_parameter_type'])} parameter type(s)",
                        "give one value per entry of EB_parameter_type, in the same order")
            for j, (t, val) in enumerate(zip(ba["EB_parameter_type"], ba["EB_parameter_value"])):
                if isinstance(val, list) and len(val) == 2 and all(isinstance(v, (int, float)) for v in val) \
                        and math.hypot(*val) < MIN_DIRECTION_NORM:
                    out.add(bp + ("EB_parameter_value", j),
                            f"the direction {val} has no direction (its length is below {MIN_DIRECTION_NORM:g})",
                            "give a non-zero [dx, dy]")
        if "remove_behavior_area" in ev:
            rid = ev["remove_behavior_area"]
            if rid not in known_ids or known_ids[rid] > ev["at"]:
                near = difflib.get_close_matches(rid, list(known_ids), n=1, cutoff=0.5)
                out.add(p + ("remove_behavior_area",), f"no BA with id '{rid}' is added by an earlier event"
                        + (f"; did you mean '{near[0]}'?" if near else ""),
                        "name the id of an add_behavior_area event that happens before this one")
        if "set_goal" in ev:
            goal_targets.add(ev["set_goal"])
        if "laser_dropout" in ev and ev["at"] + ev["laser_dropout"]["duration"] > duration + 1e-9:
            out.add(p + ("laser_dropout", "duration"), "the dropout lasts past the end of the run",
                    "shorten it")

    body_ids: set[str] = set()
    for section, default in (("humans", "human"), ("obstacles", "obstacle")):
        for i, item in enumerate(d.get(section, [])):
            bid = item.get("id", f"{default}{i + 1}")
            if bid in body_ids:
                out.add((section, i, "id"), f"id '{bid}' is used twice among humans and obstacles",
                        "give each body its own id")
            body_ids.add(bid)
            if section == "obstacles":
                ring = item["polygon"]
                if _in_range([((section, i, "polygon", k, j), q[j]) for k, q in enumerate(ring) for j in (0, 1)],
                             out):
                    _check_ring([q[0] for q in ring], [q[1] for q in ring], (section, i, "polygon"), out)

    exp = d.get("expect", {})
    # the goals that expect names are checked against the goals by kgcop.sim.runner.build_loop, after the
    # goals themselves are checked against the map (a typo in goals: must not be suggested for expect:)
    if "max_time" in exp and exp["max_time"] > duration:
        out.add(("expect", "max_time"), f"max_time {exp['max_time']} s is after the end of the run ({duration} s)",
                "lower max_time or extend duration")
    for key in ("max_time", "min_time"):
        if key in exp and not exp.get("goals_reached"):
            out.add(("expect", key), f"{key} applies to the goals in goals_reached, and there are none",
                    "add goals_reached: [G1, ...]", key=True)
    if "min_time" in exp and "max_time" in exp and exp["min_time"] > exp["max_time"]:
        out.add(("expect", "min_time"), "min_time is larger than max_time", "swap or correct them")


def _check_file(raw: str, path: tuple[Any, ...], suffixes: tuple[str, ...], base: Path, roots: Sequence[Path],
                out: _Collector) -> Path | None:
    """Resolve one path per the path policy; returns the resolved file or None (problem recorded)."""
    if "://" in raw:
        out.add(path, f"'{raw}' is a URL; scenario files only name local files",
                "download the file next to the scenario and name it relatively", kind=UnsafeInput)
        return None
    if "\x00" in raw:
        out.add(path, f"{raw!r} contains a NUL character", "write the file name without control characters")
        return None
    p = Path(raw)
    if p.is_absolute() or raw.startswith("~"):
        out.add(path, f"'{raw}' is an absolute path; paths must be relative to the scenario file",
                f"write it relative to {base}", kind=UnsafeInput)
        return None
    if p.suffix.lower() not in suffixes:
        out.add(path, f"'{raw}' has the extension '{p.suffix}', which is not one of {', '.join(suffixes)}",
                "name a " + " / ".join(suffixes) + " file")
        return None
    try:
        resolved = (base / p).resolve()
    except (OSError, RuntimeError) as exc:
        out.add(path, f"cannot resolve '{raw}': {exc}", "check for symbolic link loops", kind=UnreadableInput)
        return None
    if not any(resolved.is_relative_to(r) for r in roots):
        out.add(path, f"'{raw}' resolves to {resolved}, outside the scenario's folder {base}",
                f"put the file in {base} or a folder below it and name it relative to the scenario "
                "(or name a file of kgcop's bundled data)", kind=UnsafeInput)
        return None
    try:
        exists, is_file = resolved.exists(), resolved.is_file()
    except OSError as exc:  # e.g. a name longer than the file system allows
        out.add(path, f"cannot access '{raw}': {exc.strerror or exc}", "check the name", kind=UnreadableInput)
        return None
    if not exists:
        out.add(path, f"file not found: {resolved}", f"check the name; paths are relative to {base}",
                kind=UnreadableInput)
        return None
    if not is_file:
        out.add(path, f"{resolved} is not a regular file", "name a file, not a folder", kind=UnreadableInput)
        return None
    return resolved


def _robot_spec(rob: Mapping[str, Any]) -> RobotSpec:
    return RobotSpec(start=tuple(float(v) for v in rob["start"]), radius=float(rob["radius"]),  # type: ignore
                     v_max=float(rob["limits"][0]), omega_max=float(rob["limits"][1]),
                     kinematics=rob.get("kinematics", "unicycle"))


def _build(d: dict[str, Any], file: Path, map_path: Path | None, behaviors: list[Path], marks: Marks) -> Scenario:
    fleet = tuple(FleetMember(str(r["id"]), _robot_spec(r), tuple(r["goals"])) for r in d.get("robots", ()))
    robot = fleet[0].robot if fleet else _robot_spec(d["robot"])
    goals = fleet[0].goals if fleet else tuple(d["goals"])
    events: list[Event] = []
    for i, ev in enumerate(d.get("events", [])):
        at = float(ev["at"])
        if "add_behavior_area" in ev:
            ba = dict(ev["add_behavior_area"])
            ba.setdefault("id", f"event{i}_{ba['EB_type']}")
            events.append(AddBehaviorArea(at, i, ba, float(ev["duration"]) if "duration" in ev else None,
                                          ev.get("frame", "map")))
        elif "set_priority" in ev:
            events.append(SetPriority(at, i, tuple(ev["set_priority"])))
        elif "set_goal" in ev:
            events.append(SetGoal(at, i, ev["set_goal"]))
        elif "remove_behavior_area" in ev:
            events.append(RemoveBehaviorArea(at, i, ev["remove_behavior_area"]))
        else:
            events.append(LaserDropout(at, i, float(ev["laser_dropout"]["duration"])))
    events.sort(key=lambda e: (e.at, e.index))
    humans = tuple(ScriptedHuman(id=h.get("id", f"human{i + 1}"), path=tuple(tuple(q) for q in h["path"]),
                                 speed=float(h.get("speed", 1.0)), start=float(h.get("start", 0.0)),
                                 radius=float(h.get("radius", 0.25)),
                                 present_before_start=bool(h.get("present_before_start", True)),
                                 waits=tuple(float(w) for w in h.get("waits", ())))
                   for i, h in enumerate(d.get("humans", [])))
    obstacles = tuple(Obstacle(id=o.get("id", f"obstacle{i + 1}"), kind=o.get("kind", KIND_UNKNOWN),
                               polygon=Polygon([tuple(q) for q in o["polygon"]]))
                      for i, o in enumerate(d.get("obstacles", [])))
    lz = d.get("laser", {})
    laser = LaserConfig(beams=int(lz.get("beams", 541)), fov_deg=float(lz.get("fov_deg", 270.0)),
                        range_max=float(lz.get("range_max", 30.0)), range_min=float(lz.get("range_min", 0.0)),
                        noise_std=float(lz.get("noise_std", 0.0)), seed=int(lz.get("seed", 0)))
    expect = None
    if "expect" in d:
        e = d["expect"]
        expect = Expectations(
            goals_reached=tuple(e.get("goals_reached", ())), goals_not_reached=tuple(e.get("goals_not_reached", ())),
            max_time=float(e["max_time"]) if "max_time" in e else None,
            min_time=float(e["min_time"]) if "min_time" in e else None,
            no_collision=bool(e.get("no_collision", False)), no_no_enter_entry=bool(e.get("no_no_enter_entry", False)),
            no_speed_limit_excess=bool(e.get("no_speed_limit_excess", False)),
            no_solver_failure=bool(e.get("no_solver_failure", False)),
            min_clearance=tuple((k, float(v)) for k, v in sorted(e.get("min_clearance", {}).items())))
    return Scenario(name=d["name"], path=file, map=map_path, behaviors=tuple(behaviors),
                    priority=tuple(d["priority"]), robot=robot, goals=goals, fleet=fleet,
                    duration=float(d["duration"]), dt=float(d["dt"]), events=tuple(events), humans=humans,
                    obstacles=obstacles, laser=laser, expect=expect, description=d.get("description", ""),
                    behavior_subset=tuple(d["behavior_subset"]) if "behavior_subset" in d else None,
                    marks=marks, store=StoreSpec(**d["store"]) if "store" in d else None)


def load_scenario(path: str | Path) -> Scenario:
    """Read, validate and load a scenario YAML file (see the module docstring for errors and path policy)."""
    file = Path(path)
    try:
        file = file.resolve()
    except (OSError, RuntimeError, ValueError):
        pass
    data, marks, key_marks = _read_yaml(file)
    out = _Collector(str(file), marks, key_marks)
    if not isinstance(data, dict):
        out.add((), f"the scenario must be a mapping of keys (name:, map:, ...), got {_describe(data)}",
                "start from a bundled scenario")
        out.raise_if_any()
    root = scenario_schema()
    validator = jsonschema.Draft202012Validator(root)
    # by position in the file; at one node, unknown keys first (their suggestions silence "missing key")
    errors = sorted(validator.iter_errors(data),
                    key=lambda e: (marks.get(tuple(e.absolute_path), (0, 0)), len(e.absolute_path),
                                   e.validator != "additionalProperties"))
    for err in errors:
        _explain(err, root, out)
    out.raise_if_any()
    _check_content(data, out)
    out.raise_if_any()
    base = file.parent
    roots = (base, data_dir().resolve())   # the scenario's own folder, and kgcop's bundled data
    if "map" in data and "store" in data:   # (neither: the schema's "missing key 'map'")
        out.add(("store",), "give either 'map' (a file) or 'store' (a PostGIS database), not both",
                "name the map file with map:, or the database with store: {url: postgresql://...}", key=True)
        out.raise_if_any()
    map_path = _check_file(data["map"], ("map",), MAP_SUFFIXES, base, roots, out) if "map" in data else None
    behaviors = [_check_file(b, ("behaviors", i), BEHAVIOR_SUFFIXES, base, roots, out)
                 for i, b in enumerate(data["behaviors"])]
    out.raise_if_any()
    assert ("map" not in data or map_path is not None) and all(b is not None for b in behaviors)
    # a file named twice (or also as the map), under any name, is read once
    unique = [b for b in dict.fromkeys(b for b in behaviors if b is not None) if b != map_path]
    return _build(data, file, map_path, unique, marks)
