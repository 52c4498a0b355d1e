"""Algorithm 3 of the paper (§4.2.5): from the relevant BAs' objectives and constraints to the COP.

:func:`generate_cop` implements lines 7-9 on the terms of :meth:`ControlSpec.control_terms` (line 5):

* **line 7** — objectives are grouped by ``input_type``; per input type the objectives of the highest
  intention priority are kept (the ``f_i``). *Ties*: all objectives of that highest priority are kept and
  summed (Eq. 1: f is a sum of input-specific objectives). Objectives of the same input type and lower
  priority are dismissed (``f_i,dis``). An objective without an input type competes with nothing.
* **line 8** — a dismissed objective adds its replacement constraint where one is specified
  (``constraint_replacement_fid``): AlignDirection -> MaxAngleDiff 60°. The replacement carries the
  replacement parameters first and then the dismissed objective's own parameters that are not among them
  (MaxAngleDiff needs AlignDirection's direction vector), the objective's intention and its source BA.
* **line 9** — constraints are grouped by ``function_id``; per function_id only those of the highest
  intention priority are kept (hard constraints excepted, below). "Duplicates" are read safely: the kept
  constraints of one function_id are *merged* by the function's merge rule, never thrown away blindly.
  Speed limits keep the most restrictive (smallest) value; every other function (NoEnterArea,
  MaxAngleDiff, Standstill, ...) keeps every distinct constraint and drops only exact duplicates (same
  parameters and same area). :func:`register_merge_rule` adds a rule for a new function_id.
* **hard constraints** (deviation from a literal line 9, for safety): a function_id registered with
  ``across_intentions=True`` — ``NoEnterArea`` — is not filtered by intention at all. Every distinct
  no-enter area is kept whatever its intention and the priority order, so a no-enter BA injected with
  ``CompleteTask`` is not dropped because the walls' no-enter areas are ``NoDamage`` (nor the walls' because
  it ranks higher). A no-enter area is therefore never ignored.

Priority is a sequence of intention names, highest first. An intention that is not listed ranks below all
listed ones (and ties with other unlisted intentions).

**Fates** (for explanations, not for control): ``generate_cop(..., explain=True)`` also records, per input
term, what lines 7-9 did with it as a :class:`Fate` — kept; dismissed by which higher-intention terms;
replaced by which constraint; merged with which duplicate or more restrictive constraint. The COP itself is
the same with or without it. Every COP keeps references to its input terms (:attr:`COP.inputs`), so
:meth:`COP.explained` can recompute the fates of a COP made on the per-tick path, which never pays for them.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from shapely.geometry.base import BaseGeometry

from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.spec import ControlSpec, Term

#: function_id -> merge rule: the kept constraints of one function_id and the winning intention -> merged.
MergeRule = Callable[[list[Term]], list[Term]]
_MERGE_RULES: dict[str, MergeRule] = {}
#: function_ids whose constraints are kept whatever their intention (hard constraints)
_ACROSS_INTENTIONS: set[str] = set()


def register_merge_rule(function_id: str, rule: MergeRule, *, across_intentions: bool = False) -> None:
    """Register how constraints of ``function_id`` with the same (winning) intention merge. Refuses a
    second rule for the same function_id. ``across_intentions=True`` makes it a hard constraint: line 9
    does not filter it by intention, the rule merges the constraints of every intention."""
    if function_id in _MERGE_RULES:
        raise ValueError(f"a merge rule for {function_id!r} is already registered")
    _MERGE_RULES[function_id] = rule
    if across_intentions:
        _ACROSS_INTENTIONS.add(function_id)


def merge_distinct(terms: list[Term]) -> list[Term]:
    """Keep every distinct constraint (first of each group of exact duplicates, in input order)."""
    seen: set[Any] = set()
    out = []
    for t in terms:
        k = t.key()
        if k not in seen:
            seen.add(k)
            out.append(t)
    return out


def merge_most_restrictive(terms: list[Term]) -> list[Term]:
    """Keep the one constraint with the smallest first parameter (a speed limit); first wins ties."""
    return [min(terms, key=lambda t: float(t.parameter_value[0]))] if terms else []


register_merge_rule("SpeedLimitTrans", merge_most_restrictive)
register_merge_rule("SpeedLimitRot", merge_most_restrictive)
register_merge_rule("NoEnterArea", merge_distinct, across_intentions=True)


@dataclass(frozen=True, eq=False)
class Fate:
    """What Algorithm 3 did with one term (§4.2.5).

    ``kind`` is ``"objective"``, ``"constraint"`` or ``"replacement"`` (a constraint added at line 8 for a
    dismissed objective, which is then ``origin``). ``fate`` is ``"kept"``, ``"dismissed"`` (line 7 for an
    objective: a higher-intention objective of the same input type; line 9 for a constraint: a
    higher-intention constraint of the same function_id), ``"replaced"`` (a dismissed objective whose
    replacement constraint is ``replacement``) or ``"merged"`` (line 9: a constraint of the winning
    intention folded into ``by`` — an exact duplicate, or a less restrictive speed limit). ``by`` holds the
    terms that won against it; ``line`` the line of Algorithm 3 that decided.
    """

    term: Term
    kind: str
    fate: str
    line: int
    by: tuple[Term, ...] = ()
    replacement: Term | None = None
    origin: Term | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable: the term, its fate, and the winners / replacement / origin by source BA."""
        def ref(t: Term) -> dict[str, Any]:
            return {"function_id": t.function_id, "intention_type": t.intention_type, "source_ba": t.source_ba,
                    "parameter_value": t.to_dict()["parameter_value"]}
        d: dict[str, Any] = {"kind": self.kind, "fate": self.fate, "line": self.line, "term": self.term.to_dict(),
                             "by": [ref(t) for t in self.by]}
        if self.replacement is not None:
            d["replacement"] = ref(self.replacement)
        if self.origin is not None:
            d["origin"] = ref(self.origin)
        return d


@dataclass(frozen=True)
class COP:
    """The constraint-based optimisation problem of Eq. 1, as a plain value.

    ``objectives`` are the kept input-specific objectives f_i, ``constraints`` the resolved constraints,
    ``priority`` the intention order used (highest first). ``dismissed`` lists the dismissed objectives
    f_i,dis (informative; they are not part of the problem), ``relevant_bas`` the ids of the relevant BAs.
    ``fates`` is filled by ``generate_cop(..., explain=True)`` only (see :class:`Fate`); ``inputs`` holds the
    objectives and constraints Algorithm 3 started from (line 5), for :meth:`explained`.
    """

    objectives: tuple[Term, ...]
    constraints: tuple[Term, ...]
    priority: tuple[str, ...]
    dismissed: tuple[Term, ...] = ()
    relevant_bas: tuple[str, ...] = field(default=())
    fates: tuple[Fate, ...] = field(default=(), compare=False, repr=False)
    inputs: tuple[tuple[Term, ...], tuple[Term, ...]] | None = field(default=None, compare=False, repr=False)

    def explained(self) -> COP:
        """This COP with :attr:`fates` (recomputed from :attr:`inputs`; the same objectives and constraints).
        A COP that was not made by :func:`generate_cop` has no inputs: it is returned as is."""
        if self.fates or self.inputs is None:
            return self
        return generate_cop(*self.inputs, self.priority, self.relevant_bas, explain=True)

    @property
    def function_ids(self) -> tuple[str, ...]:
        """Function ids of objectives then constraints, in order (repeated ids kept)."""
        return tuple(t.function_id for t in (*self.objectives, *self.constraints))

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form: priority, relevant BA ids, objectives, constraints, dismissed objectives."""
        return {
            "priority": list(self.priority),
            "relevant_bas": list(self.relevant_bas),
            "objectives": [t.to_dict() for t in self.objectives],
            "constraints": [t.to_dict() for t in self.constraints],
            "dismissed_objectives": [t.to_dict() for t in self.dismissed],
            **({"fates": [f.to_dict() for f in self.fates]} if self.fates else {}),
        }

    def __str__(self) -> str:
        lines = [f"COP  (priority: {' > '.join(self.priority)})",
                 f"relevant BAs: {', '.join(self.relevant_bas) if self.relevant_bas else '(none)'}",
                 "objectives:"]
        lines += [f"  {t.describe()}" for t in self.objectives] or ["  (none)"]
        lines.append("constraints:")
        lines += [f"  {t.describe()}" for t in self.constraints] or ["  (none)"]
        if self.dismissed:
            lines.append("dismissed objectives:")
            lines += [f"  {t.describe()}" for t in self.dismissed]
        return "\n".join(lines)


def rank(priority: Sequence[str]) -> Callable[[str], int]:
    """Rank function of a priority list: 0 for the highest; unlisted intentions rank len(priority)."""
    index = {name: i for i, name in enumerate(priority)}
    lowest = len(index)
    return lambda intention: index.get(intention, lowest)


def replacement_constraint(objective: Term) -> Term | None:
    """Algorithm 3, line 8: the replacement constraint of a dismissed objective, or None."""
    if not objective.constraint_replacement_fid:
        return None
    ptypes = list(objective.constraint_replacement_par_type)
    values = list(objective.constraint_replacement_par_value)
    for t, v in zip(objective.parameter_type, objective.parameter_value):
        if t not in ptypes:
            ptypes.append(t)
            values.append(v)
    return Term(function_id=objective.constraint_replacement_fid, parameter_type=tuple(ptypes),
                parameter_value=tuple(values), intention_type=objective.intention_type,
                source_ba=objective.source_ba, area=objective.area)


def generate_cop(objectives: Iterable[Term], constraints: Iterable[Term], priority: Sequence[str],
                 relevant_bas: Sequence[str] = (), *, explain: bool = False) -> COP:
    """Algorithm 3, lines 7-9, on the terms of the relevant BAs; see the module docstring for the rules.
    ``explain=True`` also records the :class:`Fate` of every term (``COP.fates``)."""
    priority = tuple(priority)
    r = rank(priority)
    objectives = list(objectives)
    constraints = list(constraints)
    inputs = (tuple(objectives), tuple(constraints))

    # line 7: per input type keep the objectives of the highest intention priority
    best: dict[str, int] = {}
    for o in objectives:
        if o.input_type is not None:
            best[o.input_type] = min(best.get(o.input_type, r(o.intention_type)), r(o.intention_type))
    kept, dismissed = [], []
    for o in objectives:
        if o.input_type is None or r(o.intention_type) == best[o.input_type]:
            kept.append(o)
        else:
            dismissed.append(o)
    # line 8: replacement constraints of the dismissed objectives
    replaced: dict[int, Term] = {}
    for o in dismissed:
        c = replacement_constraint(o)
        if c is not None:
            constraints.append(c)
            replaced[id(o)] = c
    # line 9: per function_id keep the highest intention, then merge duplicates safely
    groups: dict[str, list[Term]] = {}
    for c in constraints:
        groups.setdefault(c.function_id, []).append(c)
    resolved: list[Term] = []
    winners_of: dict[str, list[Term]] = {}
    for fid, group in groups.items():
        top = min(r(c.intention_type) for c in group)
        winners = group if fid in _ACROSS_INTENTIONS else [c for c in group if r(c.intention_type) == top]
        winners_of[fid] = winners
        resolved.extend(_MERGE_RULES.get(fid, merge_distinct)(winners))
    fates = _fates(objectives, kept, replaced, constraints, winners_of, resolved) if explain else ()
    return COP(objectives=tuple(kept), constraints=tuple(resolved), priority=priority,
               dismissed=tuple(dismissed), relevant_bas=tuple(relevant_bas), fates=fates, inputs=inputs)


def _fates(objectives: list[Term], kept: list[Term], replaced: dict[int, Term], constraints: list[Term],
           winners_of: dict[str, list[Term]], resolved: list[Term]) -> tuple[Fate, ...]:
    """The :class:`Fate` of every term of one run of lines 7-9 (objectives first, then constraints with the
    replacement constraints last, each in input order)."""
    kept_ids = {id(o) for o in kept}
    origin = {id(c): o for o in objectives if (c := replaced.get(id(o))) is not None}
    out: list[Fate] = []
    for o in objectives:
        if id(o) in kept_ids:
            out.append(Fate(o, "objective", "kept", 7))
            continue
        by = tuple(k for k in kept if k.input_type == o.input_type)
        rep = replaced.get(id(o))
        out.append(Fate(o, "objective", "replaced" if rep is not None else "dismissed", 8 if rep is not None else 7,
                        by=by, replacement=rep))
    resolved_ids = {id(c) for c in resolved}
    for c in constraints:
        kind = "replacement" if id(c) in origin else "constraint"
        fid = c.function_id
        survivors = tuple(k for k in resolved if k.function_id == fid)
        if id(c) in resolved_ids:
            fate, by = "kept", ()
        elif all(w is not c for w in winners_of[fid]):
            fate, by = "dismissed", survivors
        else:
            same = tuple(k for k in survivors if k.key() == c.key())
            fate, by = "merged", same or survivors
        out.append(Fate(c, kind, fate, 9, by=by, origin=origin.get(id(c))))
    return tuple(out)


def build_cop(bas: Iterable[BehaviorArea], robot_footprint: BaseGeometry, lookahead_region: BaseGeometry,
              priority: Sequence[str] | None, spec: ControlSpec,
              proximity_region: BaseGeometry | None = None) -> COP:
    """Algorithm 3 end to end: monitors (line 4), control specifications (line 5), lines 7-9.

    ``robot_footprint``, ``lookahead_region`` and ``proximity_region`` are the monitor regions (shapely,
    map frame, m; see :meth:`~kgcop.runtime.spec.ControlSpec.monitor`);
    ``priority`` (None: the spec's ``kg:default_priority``) and ``spec`` come from the compiled knowledge.
    """
    relevant = spec.monitor(bas, robot_footprint, lookahead_region, proximity_region)
    objectives, constraints = spec.control_terms(relevant)
    return generate_cop(objectives, constraints, spec.default_priority if priority is None else priority,
                        relevant_bas=[ba.id for ba in relevant])
