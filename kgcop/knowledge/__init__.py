"""The knowledge layer: files in, compiled knowledge out (load time only).

Safe loading of Turtle / JSON-LD / GeoJSON (:mod:`kgcop.knowledge.io`), the application graph with
inference (:mod:`kgcop.knowledge.graph`), validation with SHACL and Python checks
(:mod:`kgcop.knowledge.validate`), the SB compiler (:mod:`kgcop.knowledge.compiler`) and the control
knowledge loader (:mod:`kgcop.knowledge.control`). Everything here may use rdflib, pyshacl and owlrl; the
result, :class:`kgcop.runtime.compiled.Knowledge`, does not.
"""
from __future__ import annotations

from typing import Any

_EXPORTS = {
    "load_application": "kgcop.knowledge.graph",
    "load_file": "kgcop.knowledge.io",
    "validate": "kgcop.knowledge.validate",
    "Report": "kgcop.knowledge.validate",
    "compile_knowledge": "kgcop.knowledge.compiler",
    "add_behaviors": "kgcop.knowledge.compiler",
    "default_spec": "kgcop.knowledge.control",
    "load_control_spec": "kgcop.knowledge.control",
    "short_id": "kgcop.knowledge.names",
}

__all__ = [
    "Report",
    "add_behaviors",
    "compile_knowledge",
    "default_spec",
    "load_application",
    "load_control_spec",
    "load_file",
    "short_id",
    "validate",
]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        import importlib
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'kgcop.knowledge' has no attribute {name!r}")
