"""Why this command? The chain from behavior areas to one control command, as the paper's §4.2.5 tells it.

:func:`explain_step` takes what one :meth:`kgcop.runtime.safety.Controller.step` saw and decided — the
robot pose, the behavior areas it was given, the COP (with the :class:`~kgcop.runtime.cop.Fate` of every
term, recomputed from the COP's inputs: the per-tick path never pays for it) and the MPC result — and
returns an :class:`Explanation`:

* the **command** (v, ω and, for a holonomic robot, v_y) and the solver's verdict;
* every **relevant BA** (Algorithm 3, line 4): its SB, the SAs it came from, the monitor that selected it;
* every **objective and constraint** (line 5): function id, parameters in SI, intention, source BA, and
  its fate in lines 7-9 (kept / dismissed by which higher-intention term / replaced by which constraint /
  merged with which duplicate), and at the solution whether it was active — a speed limit the plan
  reaches, a no-enter area the predicted footprint touches (its clearance), a MaxAngleDiff bound the
  heading reaches — and the objective terms' values.

:meth:`Explanation.to_text` reads like the paper's worked example ("Safety is more important than
Progress; thus f_ω = objective_3 with f_ω,dis = objective_1 at line 7 ..."); :meth:`Explanation.to_dict`
is the same as plain JSON (``kgcop explain --format json``, one line per tick in ``explain.jsonl`` of
``kgcop simulate --explain``).

The objective values are recomputed on the predicted trajectory with the MPC's weights (numpy, no
CasADi): AlignDirection ``w_align Σ (1 - cos e_k)``, MaximizeTranslationalSpeed ``-w_speed Σ γ^k v_k /
v_max``, AvoidArea ``w_avoid Σ hinge(r + margin - s_k)²`` with the exact signed distance ``s_k`` (the MPC
uses its linearisation). Units: m, m/s, rad/s, rad (degrees in the text where the paper uses them).
This module is runtime-side: it imports no RDF library.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Self

import numpy as np
import shapely

from kgcop.runtime.behavior_area import BehaviorArea
from kgcop.runtime.cop import COP, Fate
from kgcop.runtime.mpc import MPCResult, MPCSettings, RobotLimits
from kgcop.runtime.spec import MONITOR_FSQS, PROXIMITY, ControlSpec, Term, _holds_centre

__all__ = ["BAExplanation", "ExplainWriter", "Explanation", "TermExplanation", "explain_controller", "explain_step"]

#: a speed / rate limit counts as binding when the plan comes this close to it (m/s, rad/s)
LIMIT_TOL = 1e-3
#: a no-enter area counts as binding when the predicted footprint comes this close to it (m)
CLEARANCE_TOL = 0.02
#: a MaxAngleDiff bound counts as binding when the heading error comes this close to it (rad)
ANGLE_TOL = 0.01

_INPUT_SYMBOL = {"translational velocity": "f_v", "rotational velocity": "f_ω"}


@dataclass
class BAExplanation:
    """A relevant BA: its paper fields that matter here and where it came from."""

    id: str
    EB_type: str
    intention_type: str
    semantic_behavior: str | None
    source_sas: tuple[str, ...]
    #: the monitor that selected it (its §4.2.3 text), or why it is relevant without one
    selected_by: str
    parameters: dict[str, Any] = field(default_factory=dict)
    label: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "EB_type": self.EB_type, "intention_type": self.intention_type,
                "semantic_behavior": self.semantic_behavior, "label": self.label,
                "source_sas": list(self.source_sas), "selected_by": self.selected_by,
                "parameters": _plain(self.parameters)}


@dataclass
class TermExplanation:
    """One objective or constraint of line 5 (or a replacement constraint of line 8) and what became of it."""

    name: str                       # objective_1 / const3, numbered as in §4.2.5
    kind: str                       # objective | constraint | replacement
    function_id: str
    parameter_type: tuple[str, ...]
    parameter_value: tuple[Any, ...]
    intention_type: str
    input_type: str | None
    source_ba: str | None
    fate: str                       # kept | dismissed | replaced | merged
    line: int
    by: tuple[str, ...] = ()        # names of the terms that won against it
    replacement: str | None = None  # name of the replacement constraint (objectives)
    origin: str | None = None       # name of the dismissed objective (replacement constraints)
    constraint_replacement_fid: str | None = None
    constraint_replacement_par_value: tuple[Any, ...] = ()
    #: at the solution: True / False for terms in the COP when the solver ran, else None
    active: bool | None = None
    #: objectives: the term's value at the solution; constraints: the measured quantity (see ``detail``)
    value: float | None = None
    detail: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "kind": self.kind, "function_id": self.function_id,
                "parameter_type": list(self.parameter_type), "parameter_value": _plain(self.parameter_value),
                "intention_type": self.intention_type, "input_type": self.input_type, "source_ba": self.source_ba,
                "fate": self.fate, "line": self.line, "by": list(self.by), "replacement": self.replacement,
                "origin": self.origin, "constraint_replacement_fid": self.constraint_replacement_fid,
                "constraint_replacement_par_value": _plain(self.constraint_replacement_par_value),
                "active": self.active, "value": self.value, "detail": self.detail}


@dataclass
class Explanation:
    """Why one command: see the module docstring. Every field is a plain value."""

    pose: tuple[float, float, float]
    priority: tuple[str, ...]
    command: dict[str, float]
    kinematics: str
    solver: dict[str, Any]
    bas: list[BAExplanation]
    objectives: list[TermExplanation]
    constraints: list[TermExplanation]
    cop_objectives: list[str]
    cop_constraints: list[str]
    destination: str | None = None
    t: float | None = None
    notes: list[str] = field(default_factory=list)
    parameter_kinds: Mapping[str, str] = field(default_factory=dict, repr=False)

    # -- queries -------------------------------------------------------------------------------------
    def term(self, name: str) -> TermExplanation:
        """The term called ``name`` (``objective_1``, ``const3``)."""
        for t in (*self.objectives, *self.constraints):
            if t.name == name:
                return t
        raise KeyError(name)

    def terms(self, function_id: str | None = None, fate: str | None = None) -> list[TermExplanation]:
        """The terms, optionally of one function id and / or fate."""
        return [t for t in (*self.objectives, *self.constraints)
                if (function_id is None or t.function_id == function_id) and (fate is None or t.fate == fate)]

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return {"t": self.t, "robot": {"x": self.pose[0], "y": self.pose[1], "theta": self.pose[2]},
                "destination": self.destination, "priority": list(self.priority), "command": dict(self.command),
                "kinematics": self.kinematics, "solver": dict(self.solver),
                "relevant_bas": [b.to_dict() for b in self.bas],
                "list_objectives": [t.to_dict() for t in self.objectives],
                "list_constraints": [t.to_dict() for t in self.constraints],
                "cop": {"objectives": list(self.cop_objectives), "constraints": list(self.cop_constraints)},
                "notes": list(self.notes)}

    # -- the paper's prose ---------------------------------------------------------------------------
    def to_text(self) -> str:
        """The explanation as text, in the words of §4.2.5."""
        x, y, th = self.pose
        out = [(f"Robot at ({x:.2f}, {y:.2f}) m, heading {math.degrees(th):.0f}°; destination "
                f"{self.destination or '(none)'}; priority {' > '.join(self.priority)}.")]
        c = self.command
        cmd = f"v = {c['v']:.3f} m/s, ω = {c['omega']:.3f} rad/s"
        if self.kinematics == "holonomic":
            cmd = f"v_x = {c['v']:.3f} m/s, v_y = {c['vy']:.3f} m/s, ω = {c['omega']:.3f} rad/s"
        s = self.solver
        verdict = f"solver {s.get('status') or 'not run'}"
        if s.get("iterations"):
            verdict += f", {s['iterations']} iterations"
        if s.get("fallback"):
            verdict += f"; safe stop: {s['fallback']}"
        out.append(f"Command: {cmd} ({verdict}).")
        out.append("")
        out.append(f"Line 4 - the monitors retrieve {len(self.bas)} relevant BA(s) from the behavior map:"
                   if self.bas else "Line 4 - the monitors retrieve no relevant BA: nothing shapes the command.")
        width = max((len(b.id) for b in self.bas), default=0)
        for b in self.bas:
            sb = b.semantic_behavior or "injected"
            if b.label:
                sb += f' "{b.label}"'
            src = f", from {', '.join(b.source_sas)}" if b.source_sas else ""
            out.append(f"  {b.id:<{width}}  {b.EB_type:<8} {b.intention_type:<12} {sb}{src}; {b.selected_by}")
        if self.objectives or self.constraints:
            out.append("Line 5 - their control specifications give")
            objs = [t for t in self.objectives]
            cons = [t for t in self.constraints]
            out.append(f"  list_objectives = [{', '.join(t.name for t in objs)}]")
            for t in objs:
                out.append(f"    {t.name} = {self._struct(t)} ({t.source_ba})")
            out.append(f"  list_constraints = [{', '.join(t.name for t in cons)}]")
            for t in cons:
                src = t.origin if t.kind == "replacement" else t.source_ba
                out.append(f"    {t.name} = {self._struct(t)} ({src})")
            out.extend(self._line7())
            out.extend(self._line8())
            out.extend(self._line9())
            out.append(f"Line 10 - the COP is formulated from the filtered list of objectives = "
                       f"[{', '.join(self.cop_objectives)}] and list of constraints = "
                       f"[{', '.join(self.cop_constraints)}].")
        out.extend(self._solution())
        for n in self.notes:
            out.append(f"Note: {n}")
        return "\n".join(out)

    def _fmt_value(self, ptype: str, v: Any) -> str:
        kind = self.parameter_kinds.get(ptype)
        if isinstance(v, (tuple, list)):
            return "[" + ", ".join(f"{float(c):.3g}" for c in v) + "]"
        if not isinstance(v, (int, float)):
            return str(v)
        if kind == "speed":
            return f"{v:.3g} m/s"
        if kind == "angular_speed":
            return f"{v:.3g} rad/s ({math.degrees(v):.0f} deg/s)"
        if kind == "angle":
            return f"{math.degrees(v):.0f} deg"
        if kind == "length":
            return f"{v:.3g} m"
        return f"{v:.4g}"

    def _struct(self, t: TermExplanation) -> str:
        parts = [f"function_id: {t.function_id}"]
        if t.parameter_type:
            parts.append(f"parameter_type: {list(t.parameter_type)}")
            parts.append("parameter_value: [" + ", ".join(self._fmt_value(p, v) for p, v in
                                                       zip(t.parameter_type, t.parameter_value)) + "]")
        if t.input_type:
            parts.append(f"input_type: {t.input_type}")
        parts.append(f"intention_type: {t.intention_type}")
        if t.kind == "objective":
            if t.constraint_replacement_fid:
                parts.append(f"constraint_replacement_fid: {t.constraint_replacement_fid}")
                if t.constraint_replacement_par_value:
                    parts.append("constraint_replacement_par_value: [" + ", ".join(
                        f"{math.degrees(v):.0f} deg" if isinstance(v, (int, float)) else str(v)
                        for v in t.constraint_replacement_par_value) + "]")
            else:
                parts.append("constraint_replacement_fid: none")
        return "{" + ", ".join(parts) + "}"

    def _line7(self) -> list[str]:
        by_input: dict[str, list[TermExplanation]] = {}
        for t in self.objectives:
            by_input.setdefault(t.input_type or "(no input type)", []).append(t)
        clauses = []
        for inp, terms in by_input.items():
            sym = _INPUT_SYMBOL.get(inp, f"f[{inp}]")
            kept = [t for t in terms if t.fate == "kept"]
            lost = [t for t in terms if t.fate != "kept"]
            kept_txt = " + ".join(t.name for t in kept) or "none"
            if lost:
                hi = sorted({t.intention_type for t in kept})
                lo = sorted({t.intention_type for t in lost})
                clauses.append(f"for the {inp}, {' and '.join(repr(i) for i in hi)} is more important than "
                               f"{' and '.join(repr(i) for i in lo)}; thus {sym} = {kept_txt} with "
                               f"{sym},dis = {', '.join(t.name for t in lost)}")
            else:
                clauses.append(f"for the {inp}, {sym} = {kept_txt}")
        return ["Line 7 - from the list of objectives, the most important input-specific objectives and the "
                "dismissed ones: " + "; ".join(clauses) + "."] if clauses else []

    def _line8(self) -> list[str]:
        dismissed = [t for t in self.objectives if t.fate in ("dismissed", "replaced")]
        if not dismissed:
            return []
        rep = [t for t in dismissed if t.replacement]
        if not rep:
            return [(f"Line 8 - no replacement constraint is specified for "
                     f"{', '.join(t.name for t in dismissed)}: dismissed without replacement.")]
        parts = []
        for t in rep:
            c = self.term(t.replacement)  # type: ignore[arg-type]
            params = ", ".join(f"{p} {self._fmt_value(p, v)}" for p, v in zip(c.parameter_type, c.parameter_value)
                               if not isinstance(v, (tuple, list)))
            parts.append(f"{t.name} is replaced by {c.name} ({c.function_id}{', ' + params if params else ''})")
        none = [t.name for t in dismissed if not t.replacement]
        text = "Line 8 - for the dismissed objectives, replacement constraints are added: " + "; ".join(parts)
        if none:
            text += f"; {', '.join(none)} has no replacement and is dismissed"
        return [text + "."]

    def _line9(self) -> list[str]:
        dis = [t for t in self.constraints if t.fate == "dismissed"]
        mer = [t for t in self.constraints if t.fate == "merged"]
        parts = []
        if dis:
            parts.append("removes the lower-priority intention constraints that refer to the same function_id, "
                         "that is, " + ", ".join(f"{t.name} ({t.intention_type}, by {' and '.join(t.by)})"
                                                 for t in dis))
        if mer:
            why = {"duplicate": "its duplicate", "same limit": "the same limit"}
            parts.append("merges " + ", ".join(
                f"{t.name} into {' and '.join(t.by)} ({why.get(t.detail, 'the more restrictive one')})"
                for t in mer))
        if not parts:
            return ["Line 9 - no constraint is removed: every function_id has one intention and no duplicate."]
        return ["Line 9 - " + "; ".join(parts) + "."]

    def _solution(self) -> list[str]:
        if self.solver.get("status") in (None, ""):
            return ["The solver did not run" + (f" ({self.solver['fallback']})." if self.solver.get("fallback")
                                                else ".")]
        lines = []
        active = [t for t in self.constraints if t.active]
        inactive = [t for t in self.constraints if t.active is False]
        if active:
            lines.append("At the solution the binding constraints are " + "; ".join(
                f"{t.name} ({t.function_id}{': ' + t.detail if t.detail else ''})" for t in active) + ".")
        else:
            lines.append("At the solution no constraint is binding.")
        if inactive:
            lines.append("Not binding: " + "; ".join(
                f"{t.name} ({t.function_id}{': ' + t.detail if t.detail else ''})" for t in inactive) + ".")
        vals = [t for t in self.objectives if t.fate == "kept" and t.value is not None]
        if vals:
            lines.append("Objective terms at the solution: " + ", ".join(
                f"{t.name} ({t.function_id}) = {t.value:.3g}" for t in vals) + ".")
        return lines


# --------------------------------------------------------------------------------------------------------
def explain_step(*, pose: Sequence[float], cop: COP | None, relevant: Sequence[BehaviorArea], spec: ControlSpec,
                 command: Sequence[float], footprint: Any, lookahead: Any, proximity: Any = None,
                 result: MPCResult | None = None,
                 mpc: MPCSettings | None = None, robot: RobotLimits | None = None, fallback: str | None = None,
                 destination: str | None = None, t: float | None = None,
                 labels: Mapping[str, str] | None = None, latched: Iterable[str] = ()) -> Explanation:
    """The :class:`Explanation` of one control step (see the module docstring).

    ``pose`` (x, y, θ) map frame; ``cop`` the step's COP (its fates are recomputed); ``relevant`` the
    relevant BAs (line 4), in the COP's order; ``footprint`` / ``lookahead`` / ``proximity`` the monitor
    regions (``proximity`` None: the footprint grown by the monitors' default proximity distance);
    ``command`` [v, ω, v_y]; ``result`` the MPC result (None when the solver did not run); ``mpc`` the MPC
    settings (weights, radius, model); ``robot`` the platform limits; ``labels`` SB id -> its rdfs:label;
    ``latched`` ids of stop areas kept relevant by the stop latch.
    """
    mpc = mpc or MPCSettings()
    robot = robot or RobotLimits()
    labels = labels or {}
    latched = set(latched)
    if proximity is None:
        proximity = footprint.buffer(PROXIMITY, quad_segs=8)
    regions = {"SA_robot": footprint, "LookAheadRegion": lookahead, "ProximityRegion": proximity}
    bas = [_explain_ba(b, spec, regions, labels, latched) for b in relevant]
    notes: list[str] = []
    objectives: list[TermExplanation] = []
    constraints: list[TermExplanation] = []
    cop_o: list[str] = []
    cop_c: list[str] = []
    if cop is not None:
        full = cop.explained()
        if not full.fates and (cop.objectives or cop.constraints):
            notes.append("this COP was not made by Algorithm 3 (no inputs recorded): fates are not known")
        names: dict[int, str] = {}
        fates = list(full.fates)
        n_o = n_c = 0
        for f in fates:
            if f.kind == "objective":
                n_o += 1
                names[id(f.term)] = f"objective_{n_o}"
            else:
                n_c += 1
                names[id(f.term)] = f"const{n_c}"
        for f in fates:
            te = _explain_term(f, names)
            (objectives if f.kind == "objective" else constraints).append(te)
        kept_ids = {id(t) for t in (*full.objectives, *full.constraints)}
        cop_o = [names[id(t)] for t in full.objectives if id(t) in names]
        cop_c = [names[id(t)] for t in full.constraints if id(t) in names]
        if result is not None:
            by_name = {te.name: te for te in (*objectives, *constraints)}
            for f in fates:
                if id(f.term) in kept_ids:
                    _activity(by_name[names[id(f.term)]], f.term, result, pose, mpc, robot)
    v, om, vy = (float(c) for c in (list(command) + [0.0, 0.0, 0.0])[:3])
    solver = {"status": result.status if result is not None else "", "accepted": None if result is None
              else bool(result.accepted), "iterations": result.iterations if result is not None else 0,
              "cost": _finite(result.cost) if result is not None else None,
              "reason": result.reason if result is not None else "", "fallback": fallback}
    if result is not None and result.limits is not None:
        solver["active_limits"] = result.limits.to_dict()
    return Explanation(pose=(float(pose[0]), float(pose[1]), float(pose[2])), priority=tuple(cop.priority) if cop
                       else (), command={"v": v, "omega": om, "vy": vy}, kinematics=mpc.model, solver=solver,
                       bas=bas, objectives=objectives, constraints=constraints, cop_objectives=cop_o,
                       cop_constraints=cop_c, destination=destination, t=t, notes=notes,
                       parameter_kinds=dict(spec.parameter_kinds))


def explain_controller(controller: Any, pose: Sequence[float], bas: Iterable[BehaviorArea], diag: Mapping[str, Any],
                       *, destination: str | None = None, t: float | None = None,
                       labels: Mapping[str, str] | None = None) -> Explanation:
    """The explanation of the step a :class:`~kgcop.runtime.safety.Controller` has just made.

    ``pose`` the state the step was given, ``bas`` the behavior areas it was given (or any superset: the
    relevant ones are looked up by the ids in ``diag["relevant_bas"]``), ``diag`` its diagnostics. The COP
    and MPC result are the controller's ``last_cop`` / ``last_result``; a COP left from an earlier tick
    (the step failed before Algorithm 3) is not used.
    """
    ids = list(diag.get("relevant_bas", []))
    by_id = {b.id: b for b in bas}
    relevant = [by_id[i] for i in ids if i in by_id]
    cop = controller.last_cop
    notes = []
    if cop is not None and list(cop.relevant_bas) != ids:
        cop = None
        notes.append("Algorithm 3 did not run in this step (see the fallback)")
    if len(relevant) != len(ids):
        notes.append(f"BA(s) {', '.join(i for i in ids if i not in by_id)} are no longer in the behavior map")
    regions = controller.monitor_regions(float(pose[0]), float(pose[1]))
    cmd = diag.get("command") or [controller.last_command.v, controller.last_command.omega,
                                  controller.last_command.vy]
    ex = explain_step(pose=pose, cop=cop, relevant=relevant, spec=controller.spec, command=cmd,
                      footprint=regions.footprint, lookahead=regions.lookahead, proximity=regions.proximity,
                      result=controller.last_result,
                      mpc=controller.settings.mpc, robot=controller.settings.robot, fallback=diag.get("fallback"),
                      destination=destination, t=t, labels=labels, latched=diag.get("latched_stop", ()))
    ex.notes[:0] = notes
    return ex


# --------------------------------------------------------------------------------------------------------
def _explain_ba(ba: BehaviorArea, spec: ControlSpec, regions: Mapping[str, Any], labels: Mapping[str, str],
                latched: set[str]) -> BAExplanation:
    mons = [m for m in spec.monitors if m.eb_type == ba.EB_type]
    selected = ""
    for m in mons:
        hit = bool(MONITOR_FSQS[m.fsq][0](ba.polygon, regions[m.region]))
        if not hit and m.fsq == "Contains" and m.region == "SA_robot":    # the monitors' reading for an
            hit = bool(_holds_centre([ba.polygon], regions["SA_robot"], np.ones(1, dtype=bool))[0])  # area < footprint
        if hit:
            selected = f"monitor {m}"
            break
    if not mons:
        selected = f"no monitor for BA_{ba.EB_type}: always relevant"
    elif not selected:
        selected = "stop latch (kept relevant while it overlaps the footprint)" if ba.id in latched \
            else "relevant although no monitor holds now"
    params = {p: v for p, v in zip(ba.EB_parameter_type, ba.EB_parameter_value)}
    return BAExplanation(id=ba.id, EB_type=ba.EB_type, intention_type=ba.intention_type,
                         semantic_behavior=ba.semantic_behavior, source_sas=tuple(ba.source_sas), selected_by=selected,
                         parameters=params, label=labels.get(ba.semantic_behavior or ""))


def _explain_term(f: Fate, names: Mapping[int, str]) -> TermExplanation:
    t = f.term
    detail = ""
    if f.fate == "merged":
        if any(b.key() == t.key() for b in f.by):
            detail = "duplicate"
        elif any(tuple(b.parameter_value) == tuple(t.parameter_value) for b in f.by):
            detail = "same limit"
        else:
            detail = "less restrictive"
    return TermExplanation(
        name=names[id(t)], kind=f.kind, function_id=t.function_id, parameter_type=tuple(t.parameter_type),
        parameter_value=tuple(t.parameter_value), intention_type=t.intention_type, input_type=t.input_type,
        source_ba=t.source_ba, fate=f.fate, line=f.line, by=tuple(names.get(id(b), b.function_id) for b in f.by),
        replacement=names.get(id(f.replacement)) if f.replacement is not None else None,
        origin=names.get(id(f.origin)) if f.origin is not None else None,
        constraint_replacement_fid=t.constraint_replacement_fid,
        constraint_replacement_par_value=tuple(t.constraint_replacement_par_value), detail=detail)


def _wrap(a: np.ndarray | float) -> Any:
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def _activity(te: TermExplanation, term: Term, res: MPCResult, pose: Sequence[float], s: MPCSettings,
              robot: RobotLimits) -> None:
    """Fill ``active`` / ``value`` / ``detail`` of a term in the COP from the predicted trajectory."""
    U = np.asarray(res.U, dtype=float)
    X = np.asarray(res.X, dtype=float)
    if U.size == 0 or X.size == 0 or not (np.all(np.isfinite(U)) and np.all(np.isfinite(X))):
        return
    holo = U.shape[1] == 3
    speed = np.hypot(U[:, 0], U[:, 1]) if holo else np.abs(U[:, 0])
    omega = np.abs(U[:, -1])
    P = X[1:, :2]
    th = X[1:, 2]
    fid = term.function_id
    if fid == "SpeedLimitTrans":
        lim = float(term.parameter("translational speed limit", math.inf))
        top = float(speed.max())
        te.value = top
        te.active = lim <= robot.v_max + 1e-9 and top >= lim - LIMIT_TOL
        te.detail = f"limit {lim:.3g} m/s, the plan reaches {top:.3g} m/s"
    elif fid == "SpeedLimitRot":
        lim = float(term.parameter("rotational speed limit", math.inf))
        top = float(omega.max())
        te.value = top
        te.active = lim <= robot.omega_max + 1e-9 and top >= lim - LIMIT_TOL
        te.detail = f"limit {lim:.3g} rad/s, the plan reaches {top:.3g} rad/s"
    elif fid == "Standstill":
        te.active = True
        te.value = float(max(speed.max(), omega.max()))
        te.detail = "v = ω = 0 over the horizon"
    elif fid == "NoEnterArea" and term.area is not None:
        d = shapely.distance(term.area, shapely.points(P))
        inside = shapely.contains_xy(term.area, P[:, 0], P[:, 1])
        clearance = float(np.min(np.where(inside, -d, d)) - s.radius)
        te.value = clearance
        te.active = clearance <= CLEARANCE_TOL
        te.detail = f"predicted footprint clearance {clearance:.2f} m"
    elif fid == "MaxAngleDiff":
        dvec = term.parameter("direction vector")
        a = float(term.parameter("angle_diff", math.pi))
        if dvec is not None:
            ref = math.atan2(float(dvec[1]), float(dvec[0]))
            e = np.abs(_wrap(th - ref))
            e0 = abs(float(_wrap(float(pose[2]) - ref)))
            k = np.arange(1, len(th) + 1)
            bound = np.maximum(a, e0 - 0.95 * res.limits.omega * s.dt * k)
            te.value = float(e.max())
            te.active = bool(np.any(e >= bound - ANGLE_TOL))
            te.detail = f"heading error up to {math.degrees(te.value):.0f} deg, bound {math.degrees(a):.0f} deg"
    elif fid == "AlignDirection":
        dvec = term.parameter("direction vector")
        if dvec is not None:
            ref = math.atan2(float(dvec[1]), float(dvec[0]))
            te.value = float(s.w_align * np.sum(1.0 - np.cos(th - ref)))
            te.active = True
            te.detail = f"final heading error {math.degrees(abs(float(_wrap(th[-1] - ref)))):.0f} deg"
    elif fid == "MaximizeTranslationalSpeed":
        gamma = s.speed_discount ** np.arange(len(U))
        te.value = float(-s.w_speed * np.dot(gamma, U[:, 0]) / max(robot.v_max, 1e-3))
        te.active = True
        te.detail = f"first speed {float(U[0, 0]):.3g} m/s"
    elif fid == "CostToGo":
        te.detail = "the guidance field's cost-to-go at the end of the horizon (kgcop's liveness layer, " \
                    "docs/liveness.md; inactive without a field); not recomputed here"
    elif fid == "AvoidArea" and term.area is not None:
        d = shapely.distance(term.area, shapely.points(P))
        inside = shapely.contains_xy(term.area, P[:, 0], P[:, 1])
        sd = np.where(inside, -d, d)
        z = s.radius + s.avoid_margin - sd
        hinge = 0.5 * (z + np.sqrt(z ** 2 + s.avoid_smoothing ** 2))
        te.value = float(s.w_avoid * np.sum(hinge ** 2))
        te.active = bool(np.any(z > 0))
        te.detail = f"closest predicted distance {float(sd.min()):.2f} m"


def _finite(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _plain(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v



class ExplainWriter:
    """An observer for :func:`kgcop.sim.runner.run_scenario` that writes one :class:`Explanation` per tick as
    a JSON line to ``path`` (``kgcop simulate --explain`` -> ``explain.jsonl`` next to ``trajectory.csv``).

    Use it as ``run_scenario(..., observer=writer)`` and :meth:`close` it after the run (or use it as a
    context manager). ``labels`` maps SB ids to their rdfs:label. It never ends the run (returns None).
    """

    def __init__(self, path: Any, labels: Mapping[str, str] | None = None):
        from pathlib import Path
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("w", encoding="utf-8")
        self.labels = dict(labels or {})
        self.lines = 0

    def __call__(self, step: Any) -> None:
        import json
        loop = step.loop
        s = step.before
        diag = step.diag
        bm = loop.behavior_map
        ex = explain_controller(loop.controller, (s.x, s.y, s.theta), bm.bas, diag.controller,
                                destination=bm.destination, t=diag.t, labels=self.labels)
        d = {"tick": step.index, **ex.to_dict()}
        self._file.write(json.dumps(_plain(d), allow_nan=False) + "\n")
        self.lines += 1

    def close(self) -> None:
        """Flush and close the file."""
        self._file.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
