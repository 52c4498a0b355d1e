"""kgcop: behavior adaptation for mobile robots via semantic map compositions of constraint-based controllers.

Reference implementation of Chen et al., Front. Robot. AI 2023. Application developers write semantic
behaviors (SBs) in RDF; kgcop turns them and a semantic map into a behavior map (Algorithms 1-2), selects
the relevant behavior areas with monitors, resolves objectives and constraints by intention priority
(Algorithm 3) and solves the resulting COP as a CasADi MPC.

The public API (names are imported on first use, so ``import kgcop.runtime`` stays free of RDF libraries):

* :func:`assemble` — files + :class:`RobotDescription` -> a ready :class:`ControlLoop`;
* :func:`validate` — SHACL + Python checks of application files -> :class:`Report`;
* :func:`load_application`, :func:`compile_knowledge` — the knowledge layer's two steps;
* the values a caller passes and gets: :class:`RobotState`, :class:`Perception`, :class:`DetectedHuman`,
  :class:`Command`, :class:`TickDiagnostics`, :class:`BehaviorMap`, :class:`BehaviorArea`, :class:`COP`,
  :class:`Knowledge`, and the errors :class:`KgcopError`, :class:`InvalidInput`, :class:`UnreadableInput`.
"""
from __future__ import annotations

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version
from typing import Any

try:
    __version__ = _version("kgcop")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

_EXPORTS = {
    "assemble": "kgcop.assembly",
    "RobotDescription": "kgcop.assembly",
    "validate": "kgcop.knowledge.validate",
    "Report": "kgcop.knowledge.validate",
    "load_application": "kgcop.knowledge.graph",
    "compile_knowledge": "kgcop.knowledge.compiler",
    "ControlLoop": "kgcop.runtime.loop",
    "LoopSettings": "kgcop.runtime.loop",
    "TickDiagnostics": "kgcop.runtime.loop",
    "BehaviorMap": "kgcop.runtime.behavior_map",
    "BehaviorArea": "kgcop.runtime.behavior_area",
    "COP": "kgcop.runtime.cop",
    "Knowledge": "kgcop.runtime.compiled",
    "RobotState": "kgcop.runtime.state",
    "Perception": "kgcop.runtime.state",
    "DetectedHuman": "kgcop.runtime.state",
    "Command": "kgcop.runtime.state",
    "KgcopError": "kgcop.errors",
    "InvalidInput": "kgcop.errors",
    "UnreadableInput": "kgcop.errors",
}

__all__ = [
    "COP",
    "BehaviorArea",
    "BehaviorMap",
    "Command",
    "ControlLoop",
    "DetectedHuman",
    "InvalidInput",
    "KgcopError",
    "Knowledge",
    "LoopSettings",
    "Perception",
    "Report",
    "RobotDescription",
    "RobotState",
    "TickDiagnostics",
    "UnreadableInput",
    "__version__",
    "assemble",
    "compile_knowledge",
    "load_application",
    "validate",
]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        import importlib
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'kgcop' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
