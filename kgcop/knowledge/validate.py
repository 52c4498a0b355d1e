"""``kgcop validate``: check application files before a robot ever moves.

:func:`validate` loads the files safely (:mod:`kgcop.knowledge.io`), adds the bundled ontology and control knowledge,
runs inference (:func:`kgcop.knowledge.graph.expand`), then

* the bundled SHACL shapes (``shapes/kgcop-shapes.ttl``, SHACL core only) with pySHACL, and
* the checks SHACL core cannot express, in Python (same report): parameter lists against
  ``EB_parameter_type`` / ``transformation_parameter_type`` (length, quantity kind, unit, range), WKT /
  GeoJSON geometry (syntax, NaN/inf, fewer than 3 distinct vertices, self-intersection), cyclic filtered-SA
  chains, the priority list (duplicates, omitted intentions, several priorities), lane directions,
  misspelled ``kg:`` keys and classes, and displaceable values that contradict their class (warning).

Every :class:`kgcop.errors.Problem` names the file and the node (with a best-effort line number) and says
how to fix it. Unreadable or refused input raises :class:`kgcop.errors.UnreadableInput` /
:class:`kgcop.errors.UnsafeInput` (exit code 2) instead of producing a report.
"""
from __future__ import annotations

import difflib
import json
import math
import os
import re
import warnings
from collections import defaultdict
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from decimal import Decimal
from functools import lru_cache
from pathlib import Path
from typing import Any

import pyshacl
import shapely
import shapely.errors
import shapely.wkt
from rdflib import BNode, Graph, Literal, URIRef
from rdflib.namespace import RDF, RDFS

from kgcop import resources, units
from kgcop.errors import InvalidInput, KgcopError, Problem, UnreadableInput
from kgcop.knowledge import checks, io, maps
from kgcop.knowledge import graph as kgraph
from kgcop.knowledge.names import display, short_id
from kgcop.knowledge.vocab import APP, GEO, KG, OWL, SH
from kgcop.perf import paused_gc
from kgcop.runtime.compiled import TOWARD_DESTINATION

_LIST_LIMIT = 10_000

#: Largest coordinate magnitude (m) of a map geometry and of a length parameter (one bound for all of
#: kgcop); the behavior map refuses larger ones, and squares of larger values lose all precision.
MAX_COORDINATE = units.MAX_COORDINATE

#: Deepest parenthesis nesting of a usable WKT geometry (MULTIPOLYGON has 3). GEOS parses nested
#: GEOMETRYCOLLECTIONs recursively and crashes the process on deep ones, so they are refused unparsed.
_MAX_WKT_DEPTH = 3

#: how a node is found in a file's text, most specific first (see :meth:`_Where.line`)
_LINE_PATTERNS = (
    re.compile(r'"@id"\s*:\s*"(?:app:|kg:)?([^"]*)"'),   # JSON-LD: "@id": "SB_1"
    re.compile(r'"id"\s*:\s*"([^"]*)"'),                  # GeoJSON: "id": "L1"
    re.compile(r"^\s*(?:app|kg)?:([\w\-.]*)"),              # Turtle subject :SB_1 at the start of a line
    re.compile(r"^\s*<([^>]*)>"),                          # Turtle subject <...> at the start of a line
)
_WORD = re.compile(r"[\w\-]+")

#: example values per quantity kind, for "how to fix" hints
_EXAMPLES = {"speed": '"1.5 m/s"', "angular_speed": '"30 deg/s"', "length": "0.5", "angle": '"60 deg"',
             "vector2": "[1, 0]"}

#: the keys through which an SB file names an SA (a map SA of a GeoJSON map counts as one)
_ARGUMENT_PATHS = frozenset({KG.execute_transformation_on, KG.first_argument, KG.second_argument})
#: an SA id that is the local name of its IRI in the application namespace
_SIMPLE_ID = re.compile(r"[^:/#?.][^:/#?]*")

#: predicates whose kg: objects are checked (with a did-you-mean) by the SHACL shapes
_SHAPE_CHECKED = frozenset({KG.execute_EB, KG.transformation_query, KG.filter_SQ, KG.intention_type,
                            KG.SA_type, KG.FSQ, KG.controls, KG.input_type, RDF.first})


# ------------------------------------------------------------------------------------------------------
# Report
# ------------------------------------------------------------------------------------------------------

@dataclass
class Report:
    """The outcome of :func:`validate`: every problem found, with file, node, message and fix."""

    files: list[str]
    problems: list[Problem] = field(default_factory=list)
    semantic_behaviors: int = 0
    semantic_annotations: int = 0

    @property
    def errors(self) -> list[Problem]:
        """Problems of severity ``error`` (these make the files non-conforming)."""
        return [p for p in self.problems if p.severity == "error"]

    @property
    def warnings(self) -> list[Problem]:
        """Problems of lower severity (reported, but the files still conform)."""
        return [p for p in self.problems if p.severity != "error"]

    @property
    def conforms(self) -> bool:
        """True when no problem of severity ``error`` was found (warnings do not count)."""
        return not self.errors

    def summary(self) -> str:
        """One line: ``OK: 3 files, 13 semantic behaviors, 42 semantic annotations conform`` or a count."""
        n = len(self.files)
        files = f"{n} file{'s' if n != 1 else ''}"
        sbs = f"{self.semantic_behaviors} semantic behavior{'s' if self.semantic_behaviors != 1 else ''}"
        sas = f"{self.semantic_annotations} semantic annotation{'s' if self.semantic_annotations != 1 else ''}"
        if self.conforms:
            extra = f" ({len(self.warnings)} warning{'s' if len(self.warnings) != 1 else ''})" if self.warnings else ""
            return f"OK: {files}, {sbs}, {sas} conform{extra}"
        ne, nw = len(self.errors), len(self.warnings)
        text = f"NOT OK: {ne} error{'s' if ne != 1 else ''}"
        if nw:
            text += f", {nw} warning{'s' if nw != 1 else ''}"
        return text + f" in {files} ({sbs}, {sas})"

    def to_text(self) -> str:
        """Human-readable report: one entry per problem (where, what, fix), then the summary line."""
        lines = []
        for p in self.problems:
            tag = "" if p.severity == "error" else f"[{p.severity}] "
            lines.append(tag + str(p))
        lines.append(self.summary())
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The report as plain JSON-serialisable data."""
        return {
            "conforms": self.conforms,
            "files": list(self.files),
            "semantic_behaviors": self.semantic_behaviors,
            "semantic_annotations": self.semantic_annotations,
            "errors": len(self.errors),
            "warnings": len(self.warnings),
            "problems": [p.to_dict() for p in self.problems],
        }

    def to_json(self) -> str:
        """The same report as JSON (see :meth:`to_dict`)."""
        return json.dumps(self.to_dict(), indent=2)


# ------------------------------------------------------------------------------------------------------
# Where things come from: node -> file, line; readable node names
# ------------------------------------------------------------------------------------------------------

class _Where:
    """Maps graph nodes to the file that defines them, a best-effort line number and a readable name."""

    def __init__(self, parts: list[tuple[str, Graph]], n_bundled: int, graph: Graph):
        self.graph = graph
        self.app_files = [name for name, _ in parts[n_bundled:]]
        self.bundled_files = [name for name, _ in parts[:n_bundled]]
        self.subject_file: dict[Any, str] = {}
        self.object_file: dict[Any, str] = {}
        for name, g in parts[n_bundled:] + parts[:n_bundled]:
            for s in g.subjects(unique=True):
                self.subject_file.setdefault(s, name)
            for o in g.objects(unique=True):
                if not isinstance(o, Literal):
                    self.object_file.setdefault(o, name)
        self.bundled_subjects: set[Any] = set()
        for _, g in parts[:n_bundled]:
            self.bundled_subjects.update(g.subjects(unique=True))
        self._texts: dict[str, list[str]] = {}
        self._indexes: dict[str, tuple[list[dict[str, int]], dict[str, int]]] = {}

    def owner(self, node: Any) -> tuple[Any, list[Any]]:
        """The nearest IRI that leads to ``node`` through blank nodes, and the predicates on the way."""
        path: list[Any] = []
        current = node
        for _ in range(8):
            if not isinstance(current, BNode):
                break
            ref = next(iter(self.graph.subject_predicates(current)), None)
            if ref is None:
                break
            current, pred = ref
            path.insert(0, pred)
        return current, path

    def name(self, node: Any) -> str:
        """Readable name: ``SB_2``, ``kg:EB_drive``, or ``L1 (geo:hasGeometry)`` for a blank node."""
        if isinstance(node, Literal):  # a literal where a node was expected: name the subject that uses it
            user = next(iter(self.graph.subjects(None, node)), None)
            return self.name(user) if user is not None else short(node)
        if isinstance(node, BNode):
            owner, path = self.owner(node)
            if isinstance(owner, BNode):
                return "(anonymous node)"
            inner = [short(p) for p in path if p not in (RDF.rest,)]
            return f"{short(owner)} ({' / '.join(inner)})" if inner else short(owner)
        return short(node)

    def file(self, node: Any) -> str | None:
        """The (first) file in which ``node`` is a subject, else one in which it is referred to."""
        if isinstance(node, Literal):
            node = next(iter(self.graph.subjects(None, node)), node)
        if isinstance(node, BNode):
            f = self.subject_file.get(node)
            if f:
                return f
            node = self.owner(node)[0]
        return self.subject_file.get(node) or self.object_file.get(node)

    def line(self, file: str | None, node: Any) -> int | None:
        """Best-effort line of ``node``'s definition in ``file`` (its @id / id / Turtle subject)."""
        if not file:
            return None
        if isinstance(node, Literal):
            node = next(iter(self.graph.subjects(None, node)), node)
        if isinstance(node, BNode):
            node = self.owner(node)[0]
            if isinstance(node, BNode):
                return None
        if not isinstance(node, URIRef):
            return None
        text_node = str(node)
        local = text_node
        for ns in (str(APP), str(KG)):
            if text_node.startswith(ns):
                local = text_node[len(ns):]
                break
        if not local:
            return None
        by_pattern, words = self._index(file)
        ids, geo_ids, subjects, iris = by_pattern
        for hit in (ids.get(local), geo_ids.get(local), subjects.get(local), iris.get(text_node), iris.get(local)):
            if hit is not None:
                return hit
        if _WORD.fullmatch(local):
            return words.get(local)
        rx = re.compile(rf"(?<![\w\-]){re.escape(local)}(?![\w\-])")  # a name with '.' or other characters
        for i, line in enumerate(self._lines(file), 1):
            if rx.search(line):
                return i
        return None

    def _index(self, file: str) -> tuple[list[dict[str, int]], dict[str, int]]:
        """First line of every name per :data:`_LINE_PATTERNS`, and of every word: built once per file, so
        that a report with thousands of problems costs one pass over the file, not one per problem."""
        if file not in self._indexes:
            by_pattern: list[dict[str, int]] = [{} for _ in _LINE_PATTERNS]
            words: dict[str, int] = {}
            for i, line in enumerate(self._lines(file), 1):
                for rx, found in zip(_LINE_PATTERNS, by_pattern):
                    for m in rx.finditer(line):
                        found.setdefault(m.group(1), i)
                for w in _WORD.findall(line):
                    words.setdefault(w, i)
            self._indexes[file] = (by_pattern, words)
        return self._indexes[file]

    def _lines(self, file: str) -> list[str]:
        if file not in self._texts:
            try:
                text = Path(file).read_text(encoding="utf-8-sig")
                self._texts[file] = io.normalise_newlines(text).split("\n")  # lines as io counts them
            except (OSError, UnicodeDecodeError):
                self._texts[file] = []
        return self._texts[file]

    def problem(self, node: Any, message: str, fix: str = "", *, severity: str = "error", source: str = "",
                file: str | None = None) -> Problem:
        f = file or self.file(node)
        return Problem(file=f, node=self.name(node) if node is not None else None, message=message, fix=fix,
                       line=self.line(f, node) if node is not None else None, severity=severity, source=source)


#: how a term is named in a report (kgcop.knowledge.names.display: application names bare, ``kg:X``, ...)
short = display


# ------------------------------------------------------------------------------------------------------
# RDF helpers
# ------------------------------------------------------------------------------------------------------

class _NotAList(Exception):
    pass


class _TooLong(_NotAList):
    """A list with more than :data:`_LIST_LIMIT` items."""


def read_list(g: Graph, head: Any) -> list[Any]:
    """Items of the RDF list at ``head``; raises _NotAList for a non-list, a broken or a cyclic list."""
    items: list[Any] = []
    seen: set[Any] = set()
    node = head
    while node != RDF.nil:
        if len(items) > _LIST_LIMIT:
            raise _TooLong(node)
        if isinstance(node, Literal) or node in seen:
            raise _NotAList(node)
        seen.add(node)
        first = list(g.objects(node, RDF.first))
        rest = list(g.objects(node, RDF.rest))
        if len(first) != 1 or len(rest) != 1:
            raise _NotAList(node)
        items.append(first[0])
        node = rest[0]
    return items


def _one(g: Graph, s: Any, p: Any) -> Any:
    values = list(g.objects(s, p))
    return values[0] if len(values) == 1 else None


@lru_cache(maxsize=1)
def _shapes() -> Graph:
    return io.load_bundled(resources.shapes_path())


def _did_you_mean(term: Any, known: Iterable[str]) -> str:
    """``"; did you mean X?"`` when ``term``'s local name is close to one of ``known``, else ``""``."""
    if not isinstance(term, URIRef):
        return ""
    local = kgraph.local_name(term)
    candidates = {k.lower(): k for k in known}
    match = difflib.get_close_matches(local.lower(), list(candidates), n=1, cutoff=0.7)
    if match and candidates[match[0]] != local:
        return f"; did you mean {candidates[match[0]]}?"
    return ""


# ------------------------------------------------------------------------------------------------------
# Checks
# ------------------------------------------------------------------------------------------------------

class _Checker:
    """All checks of one validation run; each appends :class:`Problem` objects to ``problems``."""

    def __init__(self, parts: list[tuple[str, Graph]], n_bundled: int, g: Graph,
                 layers: Sequence[maps.MapLayer] = ()):
        self.parts = parts
        self.n_bundled = n_bundled
        self.g = g
        self.layers = list(layers)
        self.layer_ids = maps.layer_sa_ids(self.layers)
        self.where = _Where(parts, n_bundled, g)
        self.problems: list[Problem] = []
        self.known_kg = {kgraph.local_name(s) for s in self.where.bundled_subjects
                         if isinstance(s, URIRef) and str(s).startswith(str(KG))}
        self.app_names = {str(s)[len(str(APP)):] for _, part in parts[n_bundled:] for s in part.subjects(unique=True)
                          if isinstance(s, URIRef) and str(s).startswith(str(APP))}

    def add(self, node: Any, message: str, fix: str = "", **kw: Any) -> None:
        self.problems.append(self.where.problem(node, message, fix, **kw))

    # -- SHACL ---------------------------------------------------------------------------------------
    def shacl(self) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, results, _ = pyshacl.validate(
                self.g, shacl_graph=_shapes(), inference="none", abort_on_first=False, allow_warnings=True,
                advanced=False, meta_shacl=False, do_owl_imports=False, inplace=True,
            )
        for r in results.objects(None, SH.result):  # top-level results only, not nested sh:detail
            focus = results.value(r, SH.focusNode)
            value = results.value(r, SH.value)
            if (isinstance(value, URIRef) and results.value(r, SH.resultPath) in _ARGUMENT_PATHS
                    and short_id(value) in self.layer_ids):
                continue   # a map SA of a GeoJSON map (a layer, not in this graph) named directly
            text = str(results.value(r, SH.resultMessage) or "does not conform to the kgcop shapes")
            message, _, fix = text.partition(" Fix: ")
            if value is not None and value != focus and not isinstance(value, BNode):
                known = self.app_names if str(value).startswith(str(APP)) else self.known_kg
                message = message.rstrip(".") + f" (found: {short(value)}{_did_you_mean(value, known)})."
            sev = results.value(r, SH.resultSeverity)
            severity = "error" if sev in (None, SH.Violation) else kgraph.local_name(sev).lower()
            shape = results.value(r, SH.sourceShape)
            self.add(focus, message, fix, severity=severity,
                     source=short(shape) if isinstance(shape, URIRef) else "shacl")

    # -- files that give kgcop nothing ----------------------------------------------------------------------
    def empty_files(self) -> None:
        for name, part in self.parts[self.n_bundled:]:
            if not len(part):
                self.add(None, "the file holds no statements (only prefixes, comments, or an empty @graph or "
                               "features list)", "check that you named the right file", file=name)
            elif not any(isinstance(t, URIRef) and str(t).startswith(str(KG)) for triple in part for t in triple):
                self.add(None, f"none of the {len(part)} statement(s) of the file uses the kgcop vocabulary "
                               f"<{KG}>, so kgcop would ignore all of them",
                         f"check the namespace: @prefix kg: <{KG}> (https, ending in #) in Turtle, or "
                         f'"@context": "{resources.CONTEXT_IRI}" in JSON-LD', file=name)

    # -- unknown kg: terms ----------------------------------------------------------------------------
    def unknown_terms(self) -> None:
        known = self.known_kg
        for name, part in self.parts[self.n_bundled:]:
            reported: set[tuple[Any, Any]] = set()
            for s, p, o in part:
                if isinstance(s, URIRef) and str(s).startswith(str(KG)) and (s, None) not in reported:
                    reported.add((s, None))
                    if kgraph.local_name(s) in known:
                        msg = f"redefines {short(s)}, which belongs to the kgcop vocabulary"
                    else:
                        msg = f"defines {short(s)} in the kgcop namespace, which is reserved"
                    self.add(s, msg, "name your own entities without the kg: prefix (relative names are fine)",
                             file=name)
                if (isinstance(p, URIRef) and str(p).startswith(str(KG)) and kgraph.local_name(p) not in known
                        and (s, p) not in reported):
                    reported.add((s, p))
                    self.add(s, f"unknown key {kgraph.local_name(p)!r} (not in the kgcop vocabulary"
                                f"{_did_you_mean(p, known)})",
                             "correct the spelling; keys are the paper's (execute_EB, intention_type, ...)",
                             file=name)
                if (isinstance(o, URIRef) and str(o).startswith(str(KG)) and kgraph.local_name(o) not in known
                        and (o, p) not in reported):
                    if p == RDF.type:
                        reported.add((o, p))
                        self.add(s, f"unknown class {kgraph.local_name(o)!r}{_did_you_mean(o, known)}",
                                 "use a kgcop class (Lane, Wall, Pillar, Goal, ...) or your own class declared "
                                 "rdfs:subClassOf one", file=name)
                    elif p not in _SHAPE_CHECKED:
                        reported.add((o, p))
                        self.add(s, f"unknown name {short(o)} as value of {short(p)}{_did_you_mean(o, known)}",
                                 "use a name defined by the kgcop ontology", file=name)

    # -- parameter values ------------------------------------------------------------------------------
    def _check_values(self, holder: Any, prop: Any, types: list[Any], values_head: Any | None,
                      owner_label: str) -> None:
        g = self.g
        labels = [str(g.value(t, RDFS.label) or kgraph.local_name(t)) for t in types]
        example = "[" + ", ".join(_EXAMPLES.get(str(g.value(t, KG.quantity_kind)), "?") for t in types) + "]"
        key = kgraph.local_name(prop)
        if values_head is None:
            if types:
                self.add(holder, f"{key} is missing: {owner_label} expects {len(types)} value(s) "
                                 f"({', '.join(labels)})", f"add {key}: {example}")
            return
        try:
            values = read_list(g, values_head)
        except _TooLong:
            self.add(holder, f"{key} has more than {_LIST_LIMIT} items, but {owner_label} expects "
                             f"{len(types) or 'no'} value(s)", f"write {key}: {example if types else '[]'}")
            return
        except _NotAList:
            self.add(holder, f"{key} is not a list", f"write {key} as a list, e.g. {example}")
            return
        if len(values) != len(types):
            expected = f"{len(types)} value(s) ({', '.join(labels)})" if types else "no values"
            self.add(holder, f"{key} has {len(values)} value(s) but {owner_label} expects {expected}",
                     f"write {key}: {example if types else '[]'}")
            return
        for i, (ptype, value) in enumerate(zip(types, values), 1):
            err = self._check_value(ptype, value)
            if err:
                message, fix, severity = err
                self.add(holder, f"{key} position {i} ({labels[i - 1]}): {message}", fix, severity=severity)

    def _check_value(self, ptype: Any, value: Any, *, tokens_allowed: bool = True) -> tuple[str, str, str] | None:
        g = self.g
        kind = str(g.value(ptype, KG.quantity_kind) or "")
        tokens = {str(t) for t in g.objects(ptype, KG.accepted_token)} if tokens_allowed else set()
        if kind == "vector2":
            if isinstance(value, Literal) and str(value) in tokens:
                return None
            hint = "write two numbers, e.g. [1, 0]" + (f", or one of: {', '.join(sorted(tokens))}" if tokens else "")
            if isinstance(value, Literal):
                text = str(value)[:200]
                near = difflib.get_close_matches(text, sorted(tokens), n=1, cutoff=0.6)
                if near:
                    return f"{short(value)} is not a direction; did you mean {near[0]!r}?", hint, "error"
                elsewhere = sorted(short(t) for t in g.subjects(KG.accepted_token, Literal(text)) if t != ptype)
                if elsewhere:
                    return (f"{short(value)} is accepted for {', '.join(elsewhere)}, not for "
                            f"{short(ptype)}"), hint, "error"
                return f"{short(value)} is not a direction", hint, "error"
            try:
                items = read_list(g, value)
            except _NotAList:
                return "not a list of two numbers", hint, "error"
            nums = [i.toPython() for i in items if isinstance(i, Literal)]
            err = vector_problem(len(items), nums)
            return None if err is None else (err, hint, "error")
        if kind not in units.KINDS:
            return None  # unknown kind: the shapes report the parameter type itself
        if not isinstance(value, Literal):
            hint = (f"write a number in {units.si_unit(kind)} or \"<number> <unit>\" "
                    f"({', '.join(units.KINDS[kind])})")
            return "not a number", hint, "error"
        try:
            si = units.to_si(value, kind)
        except InvalidInput as exc:
            return exc.problem.message, exc.problem.fix, "error"
        if kind == "length" and abs(si) >= MAX_COORDINATE:  # areas that large overflow the geometry
            return (f"{si:g} m is beyond the map bound of {MAX_COORDINATE:g} m",
                    "write the length in metres (plain numbers are SI)", "error")
        lo_inc = g.value(ptype, KG.minimum_inclusive)
        lo_exc = g.value(ptype, KG.minimum_exclusive)
        unit = units.si_unit(kind)
        if lo_inc is not None and si < float(lo_inc):
            return (f"{short(value)} is below the minimum {float(lo_inc):g} {unit}",
                    f"use a value >= {float(lo_inc):g} {unit}", "error")
        if lo_exc is not None and si <= float(lo_exc):
            return (f"{short(value)} must be greater than {float(lo_exc):g} {unit}",
                    f"use a value > {float(lo_exc):g} {unit}", "error")
        if kind == "angular_speed" and not isinstance(value.toPython(), str) and si > 2 * math.pi:
            message = (f"{short(value)} is read as {si:g} rad/s (plain numbers are SI), more than a full turn per "
                       "second")
            return message, f"if you meant degrees per second write \"{value} deg/s\"", "warning"
        return None

    def eb_parameters(self) -> None:
        g = self.g
        for sb in sorted(set(g.subjects(RDF.type, KG.SemanticBehavior)), key=str):
            eb = _one(g, sb, KG.execute_EB)
            if eb is None or g.value(eb, KG.EB_type) is None:
                continue
            types_head = _one(g, eb, KG.EB_parameter_type)
            if types_head is None:
                continue
            try:
                types = read_list(g, types_head)
            except _NotAList:
                continue
            heads = list(g.objects(sb, KG.EB_parameter_value))
            if len(heads) > 1:
                continue  # reported by the shapes
            self._check_values(sb, KG.EB_parameter_value, types, heads[0] if heads else None,
                               f"{short(eb)} ({g.value(eb, KG.EB_type)!s})")

    def tsq_parameters(self) -> None:
        g = self.g
        done: set[Any] = set()
        for sb in sorted(set(g.subjects(RDF.type, KG.SemanticBehavior)), key=str):
            ae = _one(g, sb, KG.description_geometry_BA)
            if ae is None:
                continue
            sb_vals = list(g.objects(sb, KG.transformation_parameter_value))
            ae_vals = list(g.objects(ae, KG.transformation_parameter_value))
            if sb_vals and ae_vals:
                self.add(sb, "transformation_parameter_value is given both on the semantic behavior and on its "
                             f"area of execution {short(ae)}", "keep it in one place (preferably on the area of "
                             "execution)")
                continue
            if sb_vals:
                self._check_tsq(ae, sb, sb_vals)
            elif ae not in done:
                done.add(ae)
                self._check_tsq(ae, ae, ae_vals)
        for ae in sorted(set(g.subjects(RDF.type, KG.AreaOfExecution)) - done, key=str):
            if not any(g.subjects(KG.description_geometry_BA, ae)):
                self._check_tsq(ae, ae, list(g.objects(ae, KG.transformation_parameter_value)))

    def _check_tsq(self, ae: Any, holder: Any, heads: list[Any]) -> None:
        g = self.g
        tsq = _one(g, ae, KG.transformation_query)
        if tsq is None or g.value(tsq, KG.transformation_type) is None or len(heads) > 1:
            return
        types_head = _one(g, tsq, KG.transformation_parameter_type)
        if types_head is None:
            return
        try:
            types = read_list(g, types_head)
        except _NotAList:
            return
        self._check_values(holder, KG.transformation_parameter_value, types, heads[0] if heads else None,
                           f"{short(tsq)}")

    # -- filtered SA cycles ----------------------------------------------------------------------------
    def cycles(self) -> None:
        g = self.g
        nodes = set(g.subjects(RDF.type, KG.FilteredSA))
        edges = {n: [o for p in (KG.first_argument, KG.second_argument) for o in g.objects(n, p) if o in nodes]
                 for n in nodes}
        color: dict[Any, int] = {}
        reported: set[frozenset[Any]] = set()
        for start in sorted(nodes, key=str):
            if color.get(start):
                continue
            stack: list[tuple[Any, Iterator[Any]]] = [(start, iter(edges[start]))]
            path = [start]
            color[start] = 1
            while stack:
                node, it = stack[-1]
                nxt = next(it, None)
                if nxt is None:
                    color[node] = 2
                    stack.pop()
                    path.pop()
                    continue
                if color.get(nxt) == 1:
                    cycle = path[path.index(nxt):]
                    key = frozenset(cycle)
                    if key not in reported:
                        reported.add(key)
                        loop = " -> ".join(short(c) for c in cycle + [nxt])
                        self.add(nxt, f"filtered-SA chain is cyclic ({loop}), so it never reaches a semantic "
                                      "annotation", "make the innermost first_argument/second_argument an SA entity "
                                      "(with SA_type) or a map SA")
                elif not color.get(nxt):
                    color[nxt] = 1
                    path.append(nxt)
                    stack.append((nxt, iter(edges[nxt])))

    # -- structure the loaders refuse: geometry without area, filtered-SA expressions beyond the bounds -----
    def structure(self) -> None:
        self.no_area: set[str] = set()   # map SAs already reported for having no area
        for f in checks.areal_geometry(self.g) + checks.filter_expressions(self.g):
            self.add(f.node, f.message, f.fix, source="structure")
            self.no_area.add(f.subject or short(f.node))

    # -- geometry ----------------------------------------------------------------------------------------
    def geometry(self) -> None:
        g = self.g
        for sa in sorted(set(g.subjects(GEO.hasGeometry, None)), key=str):
            if (sa, RDF.type, KG.SemanticAnnotation) not in g:
                unknown = [t for t in g.objects(sa, RDF.type) if str(t).startswith(str(KG))]
                if not unknown:
                    self.add(sa, "has a geometry but no semantic annotation class, so no behavior will use it",
                             "type it with an SA class, e.g. `a kg:Lane` (Turtle) or \"SA_type\": \"Lane\" (GeoJSON)")
            for geom in g.objects(sa, GEO.hasGeometry):
                for wkt in g.objects(geom, GEO.asWKT):
                    err = check_wkt(str(wkt))
                    if err:
                        self.add(sa, err[0], err[1], source="geometry")
                for gj in g.objects(geom, GEO.asGeoJSON):
                    try:
                        wkt_text = io.geojson_to_wkt(json.loads(str(gj)))
                    except (TypeError, ValueError, RecursionError) as exc:
                        self.add(sa, f"geometry is not valid GeoJSON: {exc}",
                                 'write a GeoJSON geometry such as {"type": "Polygon", "coordinates": '
                                 "[[[0, 0], [4, 0], [4, 2], [0, 2], [0, 0]]]}", source="geometry")
                        continue
                    err = check_wkt(wkt_text)
                    if err:
                        self.add(sa, err[0], err[1], source="geometry")
                    else:
                        self.add(sa, "geometry is given as geo:asGeoJSON; kgcop reads geo:asWKT",
                                 f'write geo:asWKT "{wkt_text}"^^geo:wktLiteral (or put the map in a .geojson file)',
                                 source="geometry")

    # -- lane direction -----------------------------------------------------------------------------------
    def directions(self) -> None:
        g = self.g
        for s, head in g.subject_objects(KG.direction):   # a lane's own direction: two numbers, no token
            err = self._check_value(KG.Direction, head, tokens_allowed=False)
            if err:
                self.add(s, f"direction: {err[0]}", err[1])

    # -- GeoJSON map layers (read beside the graph: kgcop.knowledge.maps) ------------------------------------
    def _layer_problem(self, layer: maps.MapLayer, i: int | None, message: str, fix: str = "", *,
                       severity: str = "error", source: str = "map") -> None:
        node = None if i is None else URIRef(str(APP) + layer.ids[i]) if _SIMPLE_ID.fullmatch(layer.ids[i]) \
            else layer.ids[i]
        if isinstance(node, URIRef):
            self.problems.append(Problem(file=layer.file, node=layer.ids[i], message=message, fix=fix,
                                         line=self.where.line(layer.file, node), severity=severity, source=source))
        else:
            self.problems.append(Problem(file=layer.file, node=node, message=message, fix=fix, severity=severity,
                                         source=source))

    def map_layers(self) -> None:
        """The checks of GeoJSON maps: the map format's JSON Schema, geometry (as the RDF reading checks it),
        classes against the vocabulary, displaceable values, directions, unknown keys, ids defined twice, and
        the areas physical SAs and area-preserving SBs need."""
        if not self.layers:
            return
        vocabulary = None
        try:
            from kgcop.knowledge.compiler import Compiler
            vocabulary = Compiler(self.g).vocabulary
        except KgcopError as exc:   # the graph's vocabulary itself is broken: reported by the other checks
            self.add(None, f"the SA classes could not be read, so the maps' classes are not checked: "
                           f"{exc.problem.message}", exc.problem.fix)
        graph_sas = {short_id(s) for s in self.g.subjects(GEO.hasGeometry, None)}
        defined: dict[str, str] = {}
        sas: list[Any] = []
        files: list[str] = []
        classes: list[str] = []
        self.layer_sas: dict[str, tuple[maps.MapLayer, int, Any]] = {}
        for layer in self.layers:
            if not len(layer):
                self._layer_problem(layer, None, "the file holds no statements (only prefixes, comments, or an empty "
                                                 "@graph or features list)", "check that you named the right file")
                continue
            geometry_bad = set(layer.geometry_problems)
            direction_bad: set[int] = set()
            for i, ann in enumerate(layer.annotations):
                if "direction" in ann:
                    items = ann["direction"]
                    err = vector_problem(len(items), items)
                    if err:
                        direction_bad.add(i)
                        self._layer_problem(layer, i, f"direction: {err}", 'write "direction": [1, 0] (two numbers, '
                                                                          "map frame)")
            self._schema(layer, geometry_bad, direction_bad)
            self._unknown_keys(layer)
            for i, sid in enumerate(layer.ids):
                other = defined.get(sid)
                if other is not None or sid in graph_sas:
                    self._layer_problem(layer, i, "semantic annotation has more than one geometry (or two map files "
                                                  f"define an SA with this id: {other or 'an RDF map'} and this one)",
                                        "give every SA a unique id")
                defined.setdefault(sid, layer.file)
            if vocabulary is None:
                for i, (message, fix) in sorted(layer.geometry_problems.items()):
                    self._layer_problem(layer, i, message, fix, source="geometry")
                continue
            skip = direction_bad

            def report(lay: maps.MapLayer, i: int, message: str, fix: str, severity: str = "error",
                       skip: set[int] = skip) -> None:
                if i in skip and message.startswith(f"map SA {lay.ids[i]}: direction"):
                    return
                self._layer_problem(lay, i, message, fix, severity=severity,
                                    source="geometry" if i in lay.geometry_problems else "map")

            start = len(classes)
            got = maps.layer_sas(layer, vocabulary, report=report, resolved=classes)
            sas.extend(got)
            files.extend([layer.file] * len(got))
            index = layer.index()
            for sa, _cls in zip(got, classes[start:]):
                self.layer_sas[sa.id] = (layer, index[sa.id], sa)
        by_file = {layer.file: layer for layer in self.layers}
        for f in checks.layer_areal_geometry(self.g, sas, files, classes):
            self.no_area.add(f.subject or short_id(f.node))
            if f.file is not None:
                layer = by_file[f.file]
                self._layer_problem(layer, layer.index()[short_id(f.node)], f.message, f.fix, source="structure")
            else:
                self.add(f.node, f.message, f.fix, source="structure")

    def _schema(self, layer: maps.MapLayer, geometry_bad: set[int], direction_bad: set[int]) -> None:
        """The map format's JSON Schema (kgcop/schemas/map.schema.json) on the parsed file; what the geometry
        and direction checks already report for a feature is not repeated."""
        if layer.document is None:
            return
        for i, path, message in maps.schema_errors(layer.document):
            if i is not None and path[:1] == ("geometry",) and i in geometry_bad:
                continue
            if i is not None and path[:2] == ("properties", "direction") and i in direction_bad:
                continue
            where = ".".join(str(p) for p in path) or "the feature" if i is not None else \
                ".".join(str(p) for p in path) or "the file"
            message = message if len(message) <= 200 else message[:197] + "..."
            self._layer_problem(layer, i, f"{where}: {message} (the map format's JSON Schema)",
                                "see the map format: docs/map-format.md (schema: kgcop/schemas/map.schema.json)",
                                source="schema")

    def _unknown_keys(self, layer: maps.MapLayer) -> None:
        """Property keys outside the map format and the kgcop vocabulary: one problem per key and file."""
        users: dict[str, list[int]] = defaultdict(list)
        for i, keys in layer.extra_keys.items():
            for key in keys:
                users[key].append(i)
        for key in sorted(users):
            feats = users[key]
            more = f" (and {len(feats) - 1} more feature{'s' if len(feats) > 2 else ''})" if len(feats) > 1 else ""
            self._layer_problem(layer, feats[0], f"unknown key {key!r} (not in the kgcop vocabulary"
                                                 f"{_did_you_mean(KG[key], self.known_kg)}){more}",
                                "correct the spelling; the map format's keys are id, SA_type, displaceable, direction "
                                "and label (docs/map-format.md)")

    # -- what the behaviors need from the map, said before the robot runs ----------------------------------
    def usage(self) -> None:
        """Answers at validate time to what would otherwise show only at run time: an SB that resolves
        ``toward_destination`` on lanes without a ``direction`` (without a destination they get no area), and
        goals drawn without an area (a robot cannot stop inside a point)."""
        g = self.g
        self.layer_sas = getattr(self, "layer_sas", {})
        destination = checks.subclasses(g, [KG.Destination])
        token = TOWARD_DESTINATION
        for sb in sorted(set(g.subjects(KG.execute_EB, None)), key=str):
            ae = _one(g, sb, KG.description_geometry_BA)
            if ae is None:
                continue
            lists = [h for h in (_one(g, sb, KG.EB_parameter_value), _one(g, ae, KG.transformation_parameter_value),
                                 _one(g, sb, KG.transformation_parameter_value)) if h is not None]
            uses = False
            for head in lists:
                try:
                    uses |= any(isinstance(v, Literal) and str(v) == token for v in read_list(g, head))
                except _NotAList:
                    continue
            target = _one(g, ae, KG.execute_transformation_on)
            if not uses or target is None:
                continue
            leaves = self._leaves(target)
            if any(c in destination for leaf in leaves for c in g.objects(leaf, KG.SA_type)):
                continue   # without a destination the filter yields nothing: no direction is needed then
            end, seen = target, set()
            while end not in seen and len(seen) <= checks.MAX_FILTER_DEPTH:
                seen.add(end)
                nxt = _one(g, end, KG.first_argument)
                if nxt is None:
                    break
                end = nxt
            missing = self._without_direction(end)
            if missing:
                shown = ", ".join(missing[:5]) + (f" and {len(missing) - 5} more" if len(missing) > 5 else "")
                eb = g.value(_one(g, sb, KG.execute_EB) or KG.EB_drive, KG.EB_type) or "drive"
                self.add(sb, f"{short(sb)} resolves {token!r} on {len(missing)} SA(s) without a direction ({shown}): "
                             f"while no goal is the destination (kgcop behavior-map without --goal; a scenario before "
                             f"its first goal) they get no {eb} area, so a robot there has no drive direction",
                         'give each lane its driving direction ("direction": [1, 0] in its GeoJSON properties, '
                         "kg:direction ( 1 0 ) in Turtle), or filter the SB on the destination "
                         "(Contains(Lane, Destination))", severity="warning", source="usage")
        self._goals_without_area()

    def _leaves(self, target: Any) -> list[Any]:
        out, stack, seen = [], [target], set()
        while stack and len(seen) <= checks.MAX_FILTER_NODES:
            node = stack.pop()
            if node in seen:
                continue
            seen.add(node)
            args = [o for p in (KG.first_argument, KG.second_argument) for o in self.g.objects(node, p)]
            if args:
                stack.extend(args)
            else:
                out.append(node)
        return out

    def _without_direction(self, end: Any) -> list[str]:
        """Ids of the map SAs an SB whose first_argument chain ends at ``end`` is applied to that have no
        direction annotation (layers and RDF maps)."""
        g = self.g
        if isinstance(end, URIRef) and short_id(end) in self.layer_sas:
            layer, i, _ = self.layer_sas[short_id(end)]
            return [] if "direction" in layer.annotations[i] else [layer.ids[i]]
        if (end, GEO.hasGeometry, None) in g:
            return [] if (end, KG.direction, None) in g else [short(end)]
        classes = {str(c) for c in g.objects(end, KG.SA_type)}
        if not classes:
            return []
        out = [sid for sid, (layer, i, sa) in self.layer_sas.items()
               if sa.classes & classes and "direction" not in layer.annotations[i]]
        wanted = checks.subclasses(g, [URIRef(c) for c in classes])
        for sa in set(g.subjects(GEO.hasGeometry, None)):
            if any(t in wanted for t in g.objects(sa, RDF.type)) and (sa, KG.direction, None) not in g:
                out.append(short(sa))
        return sorted(out)

    def _goals_without_area(self) -> None:
        """Goals drawn as points or lines: a warning (an error already when an area-preserving SB targets them)."""
        reported = getattr(self, "no_area", set())
        goal = str(KG.Goal)
        fix = ("draw the goal as a polygon, the area the robot is to stop in (e.g. 1.5 m along the lane, the "
               "lane's width)")

        def message(sid: str, drawn: str) -> str:
            return (f"goal {sid} is drawn as {drawn}, which has no area: a robot cannot stop inside it, so kgcop "
                    "simulate never counts it reached and a stop SB that keeps the destination's area "
                    "(SQ_EqualArea) yields nothing for it")

        goals = sorted(sid for sid, (_, _, sa) in self.layer_sas.items() if goal in sa.classes)
        for sid in goals:
            layer, i, sa = self.layer_sas[sid]
            if not checks._has_area(sa.geometry) and sid not in reported:
                self._layer_problem(layer, i, message(sid, checks._drawn_as(sa.geometry)), fix, severity="warning",
                                    source="usage")
        goals = checks.subclasses(self.g, [KG.Goal])
        arealess = checks._arealess(self.g)     # map SAs of the graph whose geometry parses and has no area
        for node in sorted(arealess, key=str):
            if short(node) not in reported and any(t in goals for t in self.g.objects(node, RDF.type)):
                self.add(node, message(short(node), checks._drawn_as(arealess[node])), fix, severity="warning",
                         source="usage")

    # -- lane-relative directions (AreaInDirection "against_lane_direction") that the map cannot resolve ------
    def lane_tokens(self) -> None:
        """A warning per SA that an SB's filter selects and whose lane-relative AreaInDirection direction
        cannot be resolved (the SA lies on no lane, or its lane has no direction): it gets no BA from that
        SB. Needs the map: skipped when the files hold no map SA, or when the knowledge does not compile
        (the other checks say why)."""
        from kgcop.errors import KgcopError
        from kgcop.knowledge.compiler import Compiler
        from kgcop.knowledge.control import default_spec
        from kgcop.runtime.behavior_map import BehaviorMap
        from kgcop.runtime.compiled import LANE_TOKENS, Knowledge

        g = self.g
        if not any((None, RDF.first, Literal(t)) in g for t in LANE_TOKENS):
            return
        layers = tuple(layer for layer in self.layers if len(layer))
        if not layers and not any(next(part.subjects(GEO.hasGeometry, None), None) is not None
                                  for _, part in self.parts[self.n_bundled:]):
            return
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                c = Compiler(g, maps=layers)   # the SAs of GeoJSON map layers with those of RDF maps
                plans = {}
                for sb in c.sb_list():
                    try:
                        plan = c.compile(sb)
                    except KgcopError:
                        continue  # reported by the other checks
                    if any(getattr(v, "name", None) in LANE_TOKENS for v in plan.tsq_parameters):
                        plans[plan.sb] = (plan, sb)
                if not plans:
                    return
                knowledge = Knowledge(vocabulary=c.vocabulary, sas=tuple(c.map_sas()),
                                      plans={k: p for k, (p, _) in plans.items()}, control=default_spec(),
                                      priority=())
                found = BehaviorMap(knowledge).lane_token_problems()
            except (KgcopError, ValueError, TypeError):
                return
        for sb_id, _sa_id, message, fix in found:
            self.add(plans[sb_id][1], message, fix, severity="warning")

    # -- priority between intentions ----------------------------------------------------------------------
    def priority(self) -> None:
        g = self.g
        user, default = kgraph.priority_nodes(g)
        for extra in user[1:]:
            self.add(extra, f"a second priority between intentions (besides {short(user[0])}); kgcop needs "
                            "exactly one", "keep one kg:PriorityBetweenIntentions and delete the others")
        chosen = user[0] if user else (default[0] if default else None)
        if chosen is not None:
            head = _one(g, chosen, KG.priority_order)
            if head is None:
                return  # reported by the shapes
            try:
                items = read_list(g, head)
            except _TooLong:
                n_intentions = len(set(g.subjects(RDF.type, KG.Intention)))
                self.add(chosen, f"priority_order has more than {_LIST_LIMIT} items, but it lists the "
                                 f"{n_intentions} intentions, each once",
                         "write priority_order ( kg:NoDamage kg:CompleteTask kg:Safety kg:Progress ), highest first")
                return
            except _NotAList:
                self.add(chosen, "priority_order is not a list", "write priority_order ( kg:NoDamage kg:Safety ... )")
                return
            names = [short(i) for i in items]
        else:
            items = [KG[n] for n in kgraph.FALLBACK_PRIORITY]
            names = list(kgraph.FALLBACK_PRIORITY)
        seen: set[Any] = set()
        for item in items:
            if item in seen and chosen is not None:
                self.add(chosen, f"priority_order names {short(item)} twice", "list every intention exactly once")
            seen.add(item)
        users: dict[Any, list[Any]] = defaultdict(list)
        for sb in g.subjects(RDF.type, KG.SemanticBehavior):
            for i in g.objects(sb, KG.intention_type):
                if (i, RDF.type, KG.Intention) in g:
                    users[i].append(sb)
        for intention in sorted(set(users) - set(items), key=str):
            sbs = ", ".join(short(s) for s in sorted(users[intention], key=str))
            if user:
                self.add(chosen, f"priority_order omits {short(intention)}, the intention of {sbs}",
                         f"add {short(intention)} to priority_order at the place of its importance")
            else:
                which = f"the default priority {short(chosen)}" if chosen is not None else "the default priority"
                self.add(min(users[intention], key=str),
                         f"intention {short(intention)} (used by {sbs}) is not in {which} ({', '.join(names)})",
                         "add a kg:PriorityBetweenIntentions whose priority_order lists every intention you use")

    # -- displaceable values that contradict the class default (warning) ----------------------------------
    def displaceable_defaults(self) -> None:
        g = self.g
        for name, part in self.parts[self.n_bundled:]:
            for ent, d in part.subject_objects(KG.displaceable):
                cls = _one(part, ent, KG.SA_type)
                if cls is None or not isinstance(d, Literal):
                    continue
                defaults = {v.toPython() for sup in g.objects(cls, RDFS.subClassOf)
                            for v in g.objects(sup, OWL.hasValue) if (sup, OWL.onProperty, KG.displaceable) in g}
                if len(defaults) == 1 and d.toPython() not in defaults:
                    default = defaults.pop()
                    self.add(ent, f"displaceable is {str(d).lower()}, but map SAs of class {short(cls)} are "
                                  f"{'displaceable' if default else 'not displaceable'}; Algorithm 1 will treat "
                                  f"behaviors on this entity as {'continuous' if d.toPython() else 'non-continuous'}",
                             f"write displaceable: {str(default).lower()} unless you mean it",
                             severity="warning", file=name)


def vector_problem(n_items: int, nums: Sequence[Any]) -> str | None:
    """Why ``n_items`` list items whose values (the literals among them) are ``nums`` are not a direction
    (two finite numbers, not too short); None when they are one."""
    if n_items != 2 or len(nums) != 2 or not all(
            isinstance(n, (int, float, Decimal)) and not isinstance(n, bool) for n in nums):
        return f"{n_items} item(s) instead of two numbers"
    if not all(_finite(n) for n in nums):
        return "NaN or infinite component"
    if nums[0] == 0 and nums[1] == 0:
        return "the zero vector has no direction"
    if math.hypot(float(nums[0]), float(nums[1])) < units.MIN_DIRECTION_NORM:
        return (f"[{nums[0]}, {nums[1]}] is too short to have a direction (its length is below "
                f"{units.MIN_DIRECTION_NORM:g})")
    return None


def _finite(n: Any) -> bool:
    """Whether a number is finite as a float (an integer beyond the float range is not)."""
    try:
        return math.isfinite(float(n))
    except OverflowError:
        return False


def check_wkt(text: str) -> tuple[str, str] | None:
    """Why a WKT string is not a usable SA geometry, as ``(message, fix)``; None when it is fine.

    Checks: parseable, no CRS prefix (one metric map frame), not nested deeper than a MULTIPOLYGON, no
    NaN/inf, coordinates within :data:`MAX_COORDINATE`, not empty; polygons need at least 3 distinct vertices
    per ring, no self-intersection (GEOS validity) and a non-zero area.
    """
    fix_poly = 'write e.g. "POLYGON ((0 0, 4 0, 4 2, 0 2, 0 0))" (metres, map frame, first vertex repeated last)'
    stripped = text.strip()
    if stripped.startswith("<"):
        return ("WKT starts with a coordinate reference system IRI; kgcop maps use one metric map frame",
                "remove the <...> prefix and write coordinates in metres")
    if re.search(r"(?i)\b(nan|inf|infinity)\b", stripped):
        return "geometry has NaN or infinite coordinates", "replace them with finite numbers (metres)"
    if io.wkt_nesting(stripped) > _MAX_WKT_DEPTH:
        return ("geometry is nested too deeply for a map geometry (e.g. GEOMETRYCOLLECTIONs inside one another)",
                "use a POLYGON, MULTIPOLYGON, LINESTRING or POINT")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            geom = shapely.wkt.loads(stripped)
        except (shapely.errors.ShapelyError, ValueError, TypeError) as exc:
            return f"geometry is not valid WKT: {str(exc).split(': ', 1)[-1]}", fix_poly
    if geom.is_empty:
        return "geometry is empty", fix_poly
    coords = shapely.get_coordinates(geom)
    if not all(math.isfinite(v) for v in coords.ravel()):
        return "geometry has NaN or infinite coordinates", "replace them with finite numbers (metres)"
    if (abs(coords) >= MAX_COORDINATE).any():
        return (f"geometry has coordinates of {MAX_COORDINATE:.0e} m or more",
                "write coordinates in metres in the map frame")
    if geom.geom_type in ("Polygon", "MultiPolygon"):
        polys = list(geom.geoms) if geom.geom_type == "MultiPolygon" else [geom]
        for poly in polys:
            for ring in [poly.exterior, *poly.interiors]:
                if len({tuple(c) for c in ring.coords}) < 3:
                    return "area has fewer than 3 distinct vertices", fix_poly
                if shapely.Polygon(ring).convex_hull.area <= 0:  # GEOS calls this a self-intersection
                    return "area is zero (its vertices are collinear)", fix_poly
        if not geom.is_valid:
            reason = shapely.is_valid_reason(geom)
            m = re.match(r"(.*?)\[([-\d.e+]+) ([-\d.e+]+)\]", reason)
            if m and "elf-intersection" in m.group(1):
                return (f"polygon is self-intersecting at ({m.group(2)}, {m.group(3)})",
                        "reorder the vertices so that the boundary does not cross itself")
            return f"polygon is invalid: {reason}", fix_poly
    elif geom.geom_type == "GeometryCollection":
        return "geometry collections are not supported", "use a POLYGON, MULTIPOLYGON, LINESTRING or POINT"
    elif geom.geom_type in ("LineString", "MultiLineString"):
        lines = list(geom.geoms) if geom.geom_type == "MultiLineString" else [geom]
        if any(len({tuple(c) for c in ln.coords}) < 2 for ln in lines):
            return "line has fewer than 2 distinct vertices", "give the line at least two different points"
    return None


# ------------------------------------------------------------------------------------------------------
# Entry point
# ------------------------------------------------------------------------------------------------------

def _sort_key(files: list[str]) -> Any:
    order = {f: i for i, f in enumerate(files)}

    def key(p: Problem) -> tuple[int, int, str, str]:
        return (order.get(p.file or "", len(order)), p.line or 0, p.node or "", p.message)
    return key


def validate(paths: Iterable[str | os.PathLike[str]], *, origin: tuple[float, float] | None = None) -> Report:
    """Validate application files together (maps, behaviors, priorities) and return a :class:`Report`.

    RDF files (Turtle, JSON-LD: behaviors, priorities, RDF maps) are checked with the bundled SHACL shapes
    and the Python checks below; GeoJSON maps are read as map layers (:mod:`kgcop.knowledge.maps`) and
    checked against the map format's JSON Schema and with the same geometry, class and area checks, without
    a detour through RDF. ``origin`` = (lat, lon) is the local origin for maps in geographic coordinates.

    Raises :class:`kgcop.errors.UnreadableInput` / :class:`kgcop.errors.UnsafeInput` when a file cannot be
    read, cannot be parsed (with line and column) or is refused by the safe loader.
    """
    files: list[str] = []
    seen: set[str] = set()
    for p in paths:  # the same file named twice is validated once
        key = os.path.realpath(p)
        if key not in seen:
            seen.add(key)
            files.append(str(p))
    if not files:
        raise UnreadableInput("no files to validate", fix="name at least one .ttl, .jsonld, .json or .geojson file")
    bundled = kgraph.bundled_parts()
    app_parts, layers = kgraph.read_parts(files, origin=origin, keep_documents=True)
    kgraph.check_schema_size(app_parts)
    parts = bundled + app_parts
    g = kgraph.merge(parts)
    try:
        kgraph.expand(g)
    except kgraph.InferenceTooLarge as exc:
        raise exc.locate(files) from None
    with paused_gc():   # a large map is hundreds of thousands of objects; see kgcop.perf
        return _validate(files, parts, len(bundled), g, layers)


def _validate(files: list[str], parts: list[tuple[str, Graph]], n_bundled: int, g: Graph,
              layers: Sequence[maps.MapLayer]) -> Report:
    bundled = parts[:n_bundled]
    checker = _Checker(parts, n_bundled, g, layers)
    checker.empty_files()
    checker.unknown_terms()
    checker.shacl()
    checker.eb_parameters()
    checker.tsq_parameters()
    checker.cycles()
    checker.structure()
    checker.geometry()
    checker.directions()
    checker.map_layers()
    checker.usage()
    checker.lane_tokens()
    checker.priority()
    checker.displaceable_defaults()
    unique: dict[tuple[Any, ...], Problem] = {}
    for p in checker.problems:
        unique.setdefault((p.file, p.node, p.message, p.severity), p)
    problems = sorted(unique.values(), key=_sort_key(files + checker.where.bundled_files))
    app_subjects: set[Any] = set()
    for _, part in parts[len(bundled):]:
        app_subjects.update(part.subjects(unique=True))
    n_sb = sum(1 for s in set(g.subjects(RDF.type, KG.SemanticBehavior)) if s in app_subjects)
    sa_nodes = {s for s in set(g.subjects(RDF.type, KG.SemanticAnnotation)) if s in app_subjects}
    n_sa = len({short_id(s) for s in sa_nodes} | maps.layer_sa_ids(layers))
    return Report(files=files, problems=problems, semantic_behaviors=n_sb, semantic_annotations=n_sa)


__all__ = ["MAX_COORDINATE", "Report", "check_wkt", "read_list", "short", "validate", "vector_problem"]
