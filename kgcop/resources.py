"""The one place that knows where kgcop's bundled files are.

Everything (ontology, JSON-LD context, SHACL shapes, SPARQL queries, JSON Schemas, bundled data) ships
inside the installed package and is located relative to this module, never relative to the working
directory, and never fetched from the network.
"""
from __future__ import annotations

from importlib.resources import files
from pathlib import Path

_PKG = files("kgcop")

#: IRI under which the bundled JSON-LD context is published; resolved offline to :func:`context_path`.
CONTEXT_IRI = "https://w3id.org/kgcop/context.jsonld"


def _path(*parts: str) -> Path:
    p = Path(str(_PKG.joinpath(*parts)))
    if not p.exists():
        raise FileNotFoundError(f"kgcop resource missing from the installed package: {'/'.join(parts)}")
    return p


def ontology_path() -> Path:
    """The OWL ontology of the interaction layer (Turtle)."""
    return _path("ontology", "kgcop.ttl")


def control_path() -> Path:
    """Control-layer knowledge as data: EB_control specifications, default monitors, default priority."""
    return _path("ontology", "control.ttl")


def context_path() -> Path:
    """The bundled JSON-LD context (the document behind :data:`CONTEXT_IRI`)."""
    return _path("ontology", "context.jsonld")


def lanelet2_classes_path() -> Path:
    """The SA classes of maps imported from Lanelet2 (``kgcop import lanelet2``), Turtle."""
    return _path("ontology", "lanelet2.ttl")


def shapes_path() -> Path:
    """The SHACL shapes graph used by ``kgcop validate``."""
    return _path("shapes", "kgcop-shapes.ttl")


def query_path(name: str) -> Path:
    """A bundled SPARQL query file, e.g. ``query_path("alg1_continuous")``."""
    return _path("queries", f"{name}.rq")


def schema_path(name: str) -> Path:
    """A bundled JSON Schema, e.g. ``schema_path("scenario")``."""
    return _path("schemas", f"{name}.schema.json")


def data_dir() -> Path:
    """The bundled application data (maps, semantic behaviors, scenarios)."""
    return _path("data")
