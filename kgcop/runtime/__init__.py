"""The runtime: compiled knowledge + robot state and perception in, a safe command out (per tick).

Spatial queries on geometry (:mod:`~kgcop.runtime.spatial`), the behavior map evaluator (Algorithm 2,
:mod:`~kgcop.runtime.behavior_map`), monitors and control specifications (:mod:`~kgcop.runtime.spec`),
Algorithm 3 (:mod:`~kgcop.runtime.cop`), the CasADi MPC (:mod:`~kgcop.runtime.mpc`), the safety layer
(:mod:`~kgcop.runtime.safety`) and the control loop (:mod:`~kgcop.runtime.loop`). Nothing in this package
imports an RDF library, reads a file or plots: ``tests/test_architecture.py`` checks it.
"""
from __future__ import annotations

from typing import Any

_EXPORTS = {
    "BehaviorArea": "kgcop.runtime.behavior_area",
    "BehaviorMap": "kgcop.runtime.behavior_map",
    "COP": "kgcop.runtime.cop",
    "Command": "kgcop.runtime.state",
    "ControlLoop": "kgcop.runtime.loop",
    "ControlSpec": "kgcop.runtime.spec",
    "Controller": "kgcop.runtime.safety",
    "DetectedHuman": "kgcop.runtime.state",
    "Knowledge": "kgcop.runtime.compiled",
    "LoopSettings": "kgcop.runtime.loop",
    "Perception": "kgcop.runtime.state",
    "Pose": "kgcop.runtime.state",
    "RobotState": "kgcop.runtime.state",
    "TickDiagnostics": "kgcop.runtime.loop",
    "parse_priority": "kgcop.runtime.priority",
}

__all__ = [
    "COP",
    "BehaviorArea",
    "BehaviorMap",
    "Command",
    "ControlLoop",
    "ControlSpec",
    "Controller",
    "DetectedHuman",
    "Knowledge",
    "LoopSettings",
    "Perception",
    "Pose",
    "RobotState",
    "TickDiagnostics",
    "parse_priority",
]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        import importlib
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'kgcop.runtime' has no attribute {name!r}")
