"""Analysis of a composition of semantic behaviors, before the robot moves and for every command it sends.

* :mod:`kgcop.analysis.explain` — why this command: the chain from behavior areas through Algorithm 3 to
  the MPC solution, told like the paper's §4.2.5 (``kgcop explain``, ``kgcop simulate --explain``).
* :mod:`kgcop.analysis.composability` — where does this composition work: poses sampled over the drivable
  region, each classified (progress, zero input, infeasible, no drive area, ...), regions, conflicts and
  reachability of the goal (``kgcop analyze``).
* :mod:`kgcop.analysis.consistency` — semantic consistency checks that need no solver.

The explanation is runtime-side (no RDF library); the composability analysis loads the application through
:mod:`kgcop.assembly` and so uses the knowledge layer, like every command.
"""
from __future__ import annotations

from typing import Any

_EXPORTS = {
    "Explanation": "kgcop.analysis.explain",
    "explain_step": "kgcop.analysis.explain",
    "explain_controller": "kgcop.analysis.explain",
    "AnalysisSettings": "kgcop.analysis.composability",
    "analyze": "kgcop.analysis.composability",
    "Analysis": "kgcop.analysis.composability",
}

__all__ = ["Analysis", "AnalysisSettings", "Explanation", "analyze", "explain_controller", "explain_step"]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        import importlib
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'kgcop.analysis' has no attribute {name!r}")
