"""How kgcop names RDF terms: one namespace manager with the bound prefixes, one shortener.

* :func:`short_id` is the identifier the runtime uses for a term (an SB, an SA, an intention, an EB type
  individual): application names (``https://w3id.org/kgcop/app/``) and kgcop names bare (``SB_2``, ``L1``,
  ``Progress``); a term of another bound namespace as ``prefix:local`` (``ex:Careful``); anything else as
  the full IRI. Blank nodes as ``_:id``.
* :func:`display` is the form used in messages: application names bare, every other bound namespace as
  ``prefix:local`` (``kg:EB_drive``, ``geo:asWKT``), other IRIs in angle brackets, literals as JSON.

Prefixes are rdflib's :class:`~rdflib.namespace.NamespaceManager` bindings: kgcop's own (``kg``, ``geo``,
``rdf``, ``rdfs``, ``owl``, ``sh``, ``xsd``, ``prov``) nothing else: prefixes declared in
untrusted files never change how kgcop names things.
"""
from __future__ import annotations

import json
from typing import Any

from rdflib import BNode, Graph, Literal, URIRef
from rdflib.namespace import PROV, RDF, RDFS, XSD, NamespaceManager

from kgcop.knowledge.vocab import APP, GEO, KG, OWL, SH

_KG, _APP = str(KG), str(APP)

_BUILTIN = (("kg", KG), ("geo", GEO), ("rdf", RDF), ("rdfs", RDFS), ("owl", OWL), ("sh", SH), ("xsd", XSD),
            ("prov", PROV))


def _fresh() -> NamespaceManager:
    nm = NamespaceManager(Graph(bind_namespaces="none"), bind_namespaces="none")
    for prefix, ns in _BUILTIN:
        nm.bind(prefix, ns, override=True, replace=True)
    return nm


_NM = _fresh()


def namespace_manager() -> NamespaceManager:
    """The namespace manager with kgcop's prefixes (for serialising graphs that kgcop writes)."""
    return _NM


_BOUND = sorted(((str(ns), p) for p, ns in _BUILTIN), key=lambda e: -len(e[0]))


def _curie(text: str) -> str | None:
    """``prefix:local`` for an IRI in a bound namespace, else None. The namespace manager splits valid IRIs;
    a name that is not a valid local name (a typo with a space in a file being refused) still shows under
    its namespace's prefix."""
    try:
        return _NM.curie(text, generate=False)
    except (KeyError, ValueError):
        pass
    for ns, prefix in _BOUND:
        if text.startswith(ns) and len(text) > len(ns):
            return f"{prefix}:{text[len(ns):]}"
    return None


def short_id(term: Any) -> str:
    """The runtime identifier of an RDF term (see the module docstring)."""
    if isinstance(term, BNode):
        return f"_:{term}"
    text = str(term)
    if text.startswith(_APP):
        return text[len(_APP):]
    if text.startswith(_KG):
        return text[len(_KG):]
    if isinstance(term, Literal):
        return text
    return _curie(text) or text


def display(term: Any) -> str:
    """The readable form of an RDF term in a message (see the module docstring)."""
    if isinstance(term, Literal):
        value = term.toPython()
        return json.dumps(value) if isinstance(value, str) else str(term)
    if isinstance(term, BNode):
        return f"_:{term}"
    text = str(term)
    if text.startswith(_APP):
        return text[len(_APP):]
    curie = _curie(text) if isinstance(term, URIRef) else None
    if curie:
        return curie
    return f"<{text}>" if isinstance(term, URIRef) else text


def local_name(term: Any) -> str:
    """The local name of an IRI (after ``#`` or the last ``/``); ``str(term)`` for other terms."""
    text = str(term)
    for sep in ("#", "/"):
        if sep in text:
            text = text.rsplit(sep, 1)[1] or text
            break
    return text


__all__ = ["display", "local_name", "namespace_manager", "short_id"]
