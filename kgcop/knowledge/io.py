"""Safe loading of application files (Turtle, JSON-LD, GeoJSON) into rdflib graphs.

Application files are untrusted. Loading one never opens a network connection and never opens any file
other than the one named (plus kgcop's own bundled files, such as the JSON-LD context). To guarantee that:

* Only ``.ttl`` (Turtle), ``.jsonld`` / ``.json`` (JSON-LD, or GeoJSON when the JSON is a
  FeatureCollection) and ``.geojson`` are read. RDF/XML (``.rdf``, ``.owl``, ``.xml``) and any content that
  looks like XML are refused: XML parsers can be made to expand entities or fetch external DTDs.
* Files larger than :data:`MAX_FILE_BYTES` are refused before being read, and parsing stops as soon as a
  file yields more than :data:`MAX_STATEMENTS` statements: the byte limit alone does not bound the work
  (3 MB of JSON-LD can hold a list of a million numbers, two million statements). Empty files are refused.
* JSON-LD is parsed with :func:`json.loads` first; every ``@context`` at any depth (including scoped
  contexts inside term definitions and an ``@context`` key inside a context object) must be the bundled context IRI :data:`kgcop.resources.CONTEXT_IRI`,
  ``null`` or an inline object without ``@import``. The bundled IRI is replaced by the bundled context
  document, so rdflib receives a self-contained document and has nothing to fetch. Remote or relative
  contexts are refused.
* Nothing written in a JSON-LD file may vanish on the way into the graph. Named graphs (a nested
  ``{"@id": ..., "@graph": [...]}``, a top-level ``@id`` next to ``@graph``, ``@container: @graph`` terms)
  are merged into the one knowledge graph. What JSON-LD processing would drop without a word is refused,
  naming the node: ``null`` values (and ``@context: null``), keys of keyword form that are no keyword
  (``@comment``), blank-node keys, value objects with other keys or a ``@language`` on a number, ``@nest``
  keys (``properties``, ``relations``) that are not objects, inline contexts that map a term to null or
  change ``@vocab`` / ``@base``; and a node with properties that still yields no statement.
* Lone surrogates (``\ud800`` escapes) in any name or text are refused: they are not characters.
* ``owl:imports`` anywhere is refused (kgcop never follows imports; loading all files yourself is explicit).
* SHACL statements (``sh:`` vocabulary, e.g. ``sh:sparql``) in application files are refused: kgcop
  validates with its bundled shapes only.
* WKT literals nested deeper than :data:`MAX_WKT_NESTING` parentheses are refused: GEOS parses nested
  GEOMETRYCOLLECTIONs recursively and crashes the process (a segmentation fault) on deep ones.
* rdflib's SPARQL engine is configured when this module is imported so that no query can ``LOAD`` a
  graph, read ``FROM`` a remote graph or call a ``SERVICE``.

Relative IRIs resolve against :data:`kgcop.knowledge.vocab.APP`, so files loaded together share one namespace.
"""
from __future__ import annotations

import copy
import errno
import json
import logging
import math
import os
import re
import stat
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path
from typing import Any

import rdflib
import rdflib.plugins.sparql as _sparql
from rdflib import Graph
from rdflib.plugins.parsers.notation3 import BadSyntax
from rdflib.plugins.stores.memory import Memory

from kgcop import resources
from kgcop.errors import UnreadableInput, UnsafeInput
from kgcop.knowledge.names import display
from kgcop.knowledge.vocab import APP, GEO, OWL, SH
from kgcop.perf import paused_gc
from kgcop.runtime.values import MAX_WKT_NESTING, wkt_nesting

#: Largest application file kgcop reads, in bytes (32 MiB). Larger files are refused unread.
MAX_FILE_BYTES: int = 32 * 1024 * 1024

#: Most statements (RDF triples; a list item counts as two) kgcop reads from one application file. A file
#: that holds more is refused while it is parsed, after at most this many statements' work. About 24,000
#: semantic annotations of a GeoJSON map (4 statements each) fit; validating that many takes ~30 s.
MAX_STATEMENTS: int = 100_000

#: Deepest parenthesis nesting of a WKT literal that is read (a MULTIPOLYGON has 3). Far deeper ones crash
#: GEOS; :func:`kgcop.knowledge.validate.check_wkt` reports anything deeper than a MULTIPOLYGON.

#: file extension -> format handled by :func:`load_file`
FORMATS: dict[str, str] = {".ttl": "turtle", ".jsonld": "json-ld", ".json": "json-ld", ".geojson": "geojson"}

_XML_EXTENSIONS = {".rdf", ".owl", ".xml", ".rdfxml", ".owx", ".xsd", ".svg"}

#: The paper's JSON keys whose GeoJSON property values are passed on to the graph unchanged.
_GEOJSON_RESERVED = {"id", "SA_type", "displaceable"}

#: characters no IRI may hold (RFC 3987): spaces, delimiters and control characters
_BAD_IRI_CHARS = re.compile(r'[\s<>"{}|\\^`\x00-\x1f\x7f-\x9f]')

_FIX_CONTEXT = f'use "@context": "{resources.CONTEXT_IRI}" (resolved offline from the kgcop package)'


# ------------------------------------------------------------------------------------------------------
# SPARQL: no remote data, ever.
# ------------------------------------------------------------------------------------------------------

def _refuse_service(ctx: Any, part: Any) -> Any:
    """rdflib custom evaluation hook: refuse ``SERVICE``; let rdflib evaluate everything else."""
    if getattr(part, "name", None) == "ServiceGraphPattern":
        raise UnsafeInput(
            "a SPARQL query uses SERVICE, which would contact a remote endpoint",
            fix="kgcop evaluates queries on the loaded files only; remove the SERVICE clause",
        )
    raise NotImplementedError


def harden_sparql() -> None:
    """Configure rdflib's SPARQL engine so that queries cannot ``LOAD``/``FROM`` remote data or ``SERVICE``.

    Idempotent; called when :mod:`kgcop.knowledge.io` is imported.
    """
    _sparql.SPARQL_LOAD_GRAPHS = False
    _sparql.CUSTOM_EVALS["kgcop_refuse_service"] = _refuse_service


harden_sparql()


# ------------------------------------------------------------------------------------------------------
# Helpers
# ------------------------------------------------------------------------------------------------------

@contextmanager
def _quiet_rdflib() -> Iterator[None]:
    """Silence rdflib's per-literal warnings (ill-typed literals); kgcop reports them itself."""
    logger = logging.getLogger("rdflib.term")
    old = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(old)


def _line_col(text: str, index: int) -> tuple[int, int]:
    """1-based line and column of character ``index`` in ``text``."""
    index = max(0, min(index, len(text)))
    line = text.count("\n", 0, index) + 1
    column = index - (text.rfind("\n", 0, index) + 1) + 1
    return line, column


class _TooManyStatements(Exception):
    """Raised by :class:`_BoundedMemory` from inside a parser; turned into UnreadableInput by the caller."""


class _BoundedMemory(Memory):
    """rdflib's default in-memory store that refuses more than ``limit`` additions while a file is parsed.

    Set ``limit`` to None after parsing: the graph is then an ordinary graph.
    """

    def __init__(self, limit: int | None) -> None:
        super().__init__()
        self.limit = limit
        self.added = 0

    def add(self, triple: Any, context: Any, quoted: bool = False) -> None:
        if self.limit is not None:
            self.added += 1
            if self.added > self.limit:
                raise _TooManyStatements
        super().add(triple, context, quoted)


def _bounded_graph() -> Graph:
    return Graph(store=_BoundedMemory(MAX_STATEMENTS))


def _unbound(graph: Graph) -> Graph:
    """Lift the statement limit of a graph made by :func:`_bounded_graph` once its file is parsed."""
    store = graph.store
    if isinstance(store, _BoundedMemory):
        store.limit = None
    return graph


def _too_many_statements(name: str) -> UnreadableInput:
    return UnreadableInput(
        f"the file holds more than {MAX_STATEMENTS} statements (RDF triples; a list item counts as two), more "
        "than kgcop reads from one file", file=name,
        fix="split the map or behaviors into several smaller files; lists (parameter values, directions) "
            "have a few items")


def _syntax_position(exc: BadSyntax) -> tuple[int, int, str]:
    """Line, column and a note for a Turtle syntax error; rdflib reports errors at the end of input as -1."""
    src = exc._str.decode("utf-8", errors="replace") if isinstance(exc._str, bytes) else str(exc._str)
    if exc._i < 0:
        line, col = _line_col(src, len(src.rstrip()))
        return line, col, " (at the end of the file)"
    line, col = _line_col(src, exc._i)
    return line, col, ""


def normalise_newlines(text: str) -> str:
    """Line ends as ``\\n`` whatever the file used (``\\r\\n``, or a lone ``\\r`` as old Mac editors write):
    Turtle's comments run to the end of a line, so with CR-only line ends the first comment swallowed the
    whole file ("holds no statements"), and line numbers were wrong."""
    return text.replace("\r\n", "\n").replace("\r", "\n")


def _read_text(path: Path) -> str:
    """Read ``path`` as UTF-8 text after the size check; raise UnreadableInput/UnsafeInput. Line ends are
    normalised (:func:`normalise_newlines`)."""
    name = str(path)
    try:
        st = os.stat(path)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            what, fix = "the path is a loop of symbolic links", "point the link at the file itself"
        elif exc.errno == errno.ENOENT:
            dangling = os.path.islink(path)
            what = "the symbolic link points to a missing file" if dangling else "no such file"
            fix = "check the path" + (f" (the link points to {os.readlink(path)})" if dangling else "")
        else:
            what, fix = f"cannot read file: {exc.strerror or exc}", "check the path and permissions"
        raise UnreadableInput(what, file=name, fix=fix) from None
    except ValueError:  # a NUL character in the path
        raise UnreadableInput("the path contains a NUL character", file=repr(name), fix="check the path") from None
    if not stat.S_ISREG(st.st_mode):
        raise UnreadableInput("not a regular file", file=name, fix="check the path")
    size = st.st_size
    if size > MAX_FILE_BYTES:
        raise UnreadableInput(
            f"file is {size} bytes, larger than the limit of {MAX_FILE_BYTES} bytes (32 MiB)",
            file=name, fix="split the map or behaviors into several smaller files",
        )
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise UnreadableInput(f"cannot read file: {exc.strerror}", file=name, fix="check the path and permissions") from None
    if len(data) > MAX_FILE_BYTES:  # the file grew while we looked at it
        raise UnreadableInput(f"file is larger than the limit of {MAX_FILE_BYTES} bytes (32 MiB)", file=name,
                              fix="split it into several smaller files")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        prefix = data[: exc.start].decode("utf-8", errors="replace")
        line, col = _line_col(prefix, len(prefix))
        raise UnreadableInput(f"not valid UTF-8 text (byte 0x{data[exc.start]:02x})", file=name, line=line,
                              column=col, fix="save the file as UTF-8") from None
    text = normalise_newlines(text)
    if not text.strip():
        raise UnreadableInput("the file is empty", file=name,
                              fix="check that you named the right file and that it was saved")
    head = text.lstrip()[:512].lower()
    if head.startswith(("<?xml", "<!doctype", "<rdf:rdf", "<rdf ")) or "<!entity" in head:
        raise UnsafeInput(
            "the file contains XML (RDF/XML or a DTD), which kgcop refuses: XML entity expansion and external "
            "entities can read other files or exhaust memory",
            file=name, fix="convert it to Turtle, e.g. `rdfpipe -i xml -o turtle FILE > FILE.ttl` on a trusted machine",
        )
    return text


def _check_lists(graph: Graph, name: str) -> None:
    """Refuse malformed RDF lists: a cell with several rdf:first/rdf:rest, or a cyclic rdf:rest chain."""
    rest: dict[Any, Any] = {}
    for cell in set(graph.subjects(rdflib.RDF.rest, None)) | set(graph.subjects(rdflib.RDF.first, None)):
        firsts = list(graph.objects(cell, rdflib.RDF.first))
        rests = list(graph.objects(cell, rdflib.RDF.rest))
        if len(firsts) != 1 or len(rests) != 1:
            raise UnreadableInput(
                f"malformed RDF list: a list cell has {len(firsts)} rdf:first and {len(rests)} rdf:rest",
                file=name, node=_node_name(graph, cell),
                fix="write lists as ( a b c ) in Turtle or [a, b, c] in JSON-LD instead of rdf:first/rdf:rest")
        rest[cell] = rests[0]
    done: set[Any] = set()
    for start in rest:
        path: set[Any] = set()
        node = start
        while node in rest and node not in done:
            if node in path:
                raise UnreadableInput("malformed RDF list: its rdf:rest chain loops back on itself", file=name,
                                      fix="write lists as ( a b c ) in Turtle or [a, b, c] in JSON-LD")
            path.add(node)
            node = rest[node]
        done |= path


def _check_graph(graph: Graph, name: str) -> None:
    """Refuse owl:imports, SHACL statements and malformed lists in an application graph."""
    _check_lists(graph, name)
    imports = sorted(graph.subject_objects(OWL.imports), key=lambda so: (isinstance(so[0], rdflib.BNode), str(so)))
    if imports:
        s, o = imports[0]
        raise UnsafeInput(
            f"owl:imports {o} is refused: kgcop never follows imports",
            file=name, node=_node_name(graph, s),
            fix="remove the owl:imports statement and pass the imported file to kgcop explicitly",
        )
    shacl = sorted(((s, p, o) for s, p, o in graph
                    if str(p).startswith(str(SH)) or (p == rdflib.RDF.type and str(o).startswith(str(SH)))),
                   key=lambda t: (isinstance(t[0], rdflib.BNode), str(t)))
    if shacl:
        s, p, o = shacl[0]
        shown = "[ ... ]" if isinstance(o, rdflib.BNode) else _short(o)
        raise UnsafeInput(
            f"SHACL statement ({_short(p)} {shown}) in an application file is refused: kgcop validates "
            "with its bundled shapes only, and user shapes could run arbitrary SPARQL (sh:sparql)",
            file=name, node=_node_name(graph, s), fix="remove the SHACL shapes from this file",
        )


def _node_name(graph: Graph, node: Any) -> str:
    """Readable name of ``node``; a blank node is named by the nearest IRI that refers to it."""
    for _ in range(16):
        if not isinstance(node, rdflib.BNode):
            break
        ref = next(iter(graph.subjects(None, node)), None)
        if ref is None:
            return "(anonymous node)"
        node = ref
    return _short(node) if not isinstance(node, rdflib.BNode) else "(anonymous node)"


def _short(term: Any) -> str:
    return display(term) if isinstance(term, (rdflib.URIRef, rdflib.Literal, rdflib.BNode)) else str(term)


#: the readable form of an RDF term in messages (:func:`kgcop.knowledge.names.display`)
short = display


# ------------------------------------------------------------------------------------------------------
# JSON-LD
# ------------------------------------------------------------------------------------------------------

@lru_cache(maxsize=1)
def _bundled_context() -> dict[str, Any]:
    """The bundled context object (the value of ``@context`` in ontology/context.jsonld)."""
    with open(resources.context_path(), encoding="utf-8") as fh:
        return json.load(fh)["@context"]


@lru_cache(maxsize=1)
def _list_keys() -> frozenset[str]:
    """Terms of the bundled context whose values are ordered lists (``@container: @list``)."""
    return frozenset(k for k, v in _bundled_context().items() if isinstance(v, dict) and v.get("@container") == "@list")


def _json_loads(text: str, name: str) -> Any:
    def no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        obj = dict(pairs)   # in C; only an object with a key given twice is looked at in Python
        if len(obj) != len(pairs):
            seen: set[str] = set()
            for key, _ in pairs:
                if key in seen:
                    raise UnreadableInput(
                        f"key {key!r} appears twice in one JSON object (the second would silently replace the "
                        "first)", file=name, fix=f"merge the two {key!r} entries into one")
                seen.add(key)
        return obj

    def number(lexical: str) -> float:
        value = float(lexical)
        if value == 0.0 and _NONZERO_MANTISSA.match(lexical):   # 1e-400 would silently become 0
            line, col = _line_col(text, m.start()) if (m := re.search(re.escape(lexical), text)) else (None, None)
            raise UnreadableInput(f"the number {lexical} is too small to be represented: it would be read as 0",
                                  file=name, line=line, column=col,
                                  fix="write 0 if you mean zero, else a number of ordinary size (SI units)")
        return value

    # The float hook (a Python call per number) is needed only where a number can underflow to 0: an
    # exponent of three digits or a fraction that starts with hundreds of zeros; else the C parser's float.
    parse_float = number if _MAY_UNDERFLOW.search(text) else float
    try:
        with paused_gc():   # a map's JSON is hundreds of thousands of objects
            return json.loads(text, object_pairs_hook=no_duplicates, parse_float=parse_float)
    except json.JSONDecodeError as exc:
        raise UnreadableInput(f"JSON syntax error: {exc.msg}", file=name, line=exc.lineno, column=exc.colno,
                              fix="fix the JSON syntax at that position") from None
    except ValueError:  # Python refuses to convert integers of more than sys.get_int_max_str_digits() digits
        raise UnreadableInput(f"a number has more than {sys.get_int_max_str_digits()} digits", file=name,
                              fix="write numbers with a few digits (plain numbers are SI: m, m/s, rad/s, rad)") from None
    except RecursionError:
        raise UnreadableInput("JSON nesting is too deep", file=name, fix="flatten the document") from None


def _resolve_context(ctx: Any, name: str, node: str | None = None) -> Any:
    """Return a self-contained copy of the context value ``ctx``; refuse anything that would be fetched, and
    anything that would make keys lose their meaning (see :func:`_check_term_definitions`)."""
    if ctx is None:
        raise UnreadableInput(
            "\"@context\": null resets the context, so the keys of this node would lose their meaning and "
            "JSON-LD would silently drop them", file=name, node=node, fix=_FIX_CONTEXT)
    if isinstance(ctx, str):
        if ctx == resources.CONTEXT_IRI:
            return copy.deepcopy(_bundled_context())
        kind = "remote" if "://" in ctx or ctx.startswith("//") else "relative (another file)"
        raise UnsafeInput(f"@context {ctx!r} is {kind}; kgcop never fetches contexts", file=name, fix=_FIX_CONTEXT)
    if isinstance(ctx, list):
        return [_resolve_context(c, name, node) for c in ctx]
    if isinstance(ctx, dict):
        if "@import" in ctx:
            raise UnsafeInput(f"@import {ctx['@import']!r} in a @context is refused; kgcop never fetches contexts",
                              file=name, fix=_FIX_CONTEXT + " instead of @import")
        _check_term_definitions(ctx, name, node)
        out: dict[str, Any] = {}
        for key, value in ctx.items():
            if key == "@context":  # not JSON-LD 1.1, but rdflib's context processing follows it (and fetches)
                out[key] = _resolve_context(value, name, node)
            elif isinstance(value, dict) and "@context" in value:  # scoped context of a term definition
                value = dict(value)
                value["@context"] = _resolve_context(value["@context"], name, node)
            out[key] = value
        return out
    raise UnreadableInput(f"@context must be a string, object or list, not {type(ctx).__name__}", file=name,
                          fix=_FIX_CONTEXT)


def _check_term_definitions(ctx: dict[str, Any], name: str, node: str | None) -> None:
    """Refuse inline-context entries after which JSON-LD silently drops statements: a term mapped to null
    (``"execute_EB": null`` or ``{"@id": null}``), a term mapped to a blank node (a blank-node predicate),
    a changed ``@vocab`` (keys no longer expand to the kgcop vocabulary) and ``@base`` (relative names no
    longer resolve to the application namespace, or, with null, not at all)."""
    bundled_vocab = _bundled_context().get("@vocab")
    for key, value in ctx.items():
        if key == "@vocab" and value != bundled_vocab:
            raise UnreadableInput(
                f"\"@vocab\": {json.dumps(value)[:80]} in an inline @context: keys would no longer mean kgcop terms, "
                "and JSON-LD drops keys that expand to nothing", file=name, node=node,
                fix="remove @vocab from the inline context; the bundled context already sets it")
        if key == "@base":
            raise UnreadableInput(
                "\"@base\" in an inline @context is refused: relative names would no longer resolve to the "
                "application namespace (with null JSON-LD drops every node they name)", file=name, node=node,
                fix="remove @base; kgcop resolves relative names against its application namespace")
        if key.startswith("@"):
            continue
        target = value.get("@id", value.get("@reverse", "")) if isinstance(value, dict) else value
        if value is None or target is None:
            raise UnreadableInput(
                f"the inline @context maps the term {key!r} to null, so JSON-LD would silently drop every "
                f"statement written with {key!r}", file=name, node=node,
                fix=f"remove the {key!r} entry from the context (or map it to an IRI)")
        if isinstance(target, str) and target.startswith("_:"):
            raise UnreadableInput(
                f"the inline @context maps the term {key!r} to the blank node {target!r}; JSON-LD drops "
                "statements whose property is a blank node", file=name, node=node,
                fix=f"map {key!r} to an IRI such as \"kg:{key}\"")


def _check_id(value: Any, name: str) -> None:
    if not isinstance(value, str) or not value:
        raise UnreadableInput(
            f"@id {json.dumps(value)} is not a name: an @id is a non-empty string, so JSON-LD would silently drop "
            "it or name the document itself", file=name,
            fix='write the name as a string, e.g. "@id": "SB_stop_at_goal"')
    _check_text(value, name, None)
    if _BAD_IRI_CHARS.search(value):
        raise UnreadableInput(
            f"@id {value!r} is not a valid IRI (it contains spaces, control characters or one of <>\"{{}}|\\^`), so JSON-LD would "
            "silently drop the entity", file=name, node=value,
            fix="use letters, digits, '_', '-' and '.' in names, e.g. SB_stop_at_goal")


#: JSON-LD 1.1 keywords. Other keys of the form ``@`` + letters are ignored by JSON-LD processors.
_KEYWORDS = frozenset({
    "@base", "@container", "@context", "@direction", "@graph", "@id", "@import", "@included", "@index", "@json",
    "@language", "@list", "@nest", "@none", "@prefix", "@propagate", "@protected", "@reverse", "@set", "@type",
    "@value", "@version", "@vocab"})
_KEYWORD_FORM = re.compile(r"@[A-Za-z]+")
#: keys a value object may have besides ``@value`` (anything else is dropped)
_VALUE_KEYS = frozenset({"@value", "@language", "@type", "@direction", "@index", "@context"})
_LANGUAGE_TAG = re.compile(r"[A-Za-z]{1,8}(?:-[A-Za-z0-9]{1,8})*")
_SURROGATES = re.compile("[\ud800-\udfff]")
_NONZERO_MANTISSA = re.compile(r"^[^eE]*[1-9]")
#: a JSON number that may be too small for a float (1e-400, 0.000...0001 with hundreds of zeros)
_MAY_UNDERFLOW = re.compile(r"[eE]-\s*0*[1-9][0-9]{2}|\.0{250}")


def _check_text(text: str, name: str, node: str | None) -> None:
    """Refuse a lone surrogate (an unpaired ``\\ud800`` escape): it is not a character and cannot be
    written to a terminal or a file."""
    m = _SURROGATES.search(text)
    if m:
        raise UnreadableInput(
            f"the text {text[:60]!r} contains a lone surrogate "
            f"(\\u{ord(m.group()):04x}), which is not a character", file=name,
            node=None if node is None else node.encode("utf-8", "backslashreplace").decode(),
            fix="remove the \\ud800-\\udfff escape or write the character it was meant to be")


@lru_cache(maxsize=1)
def _nest_keys() -> frozenset[str]:
    """Terms of the bundled context that are aliases of ``@nest`` (``properties``, ``relations``)."""
    return frozenset(k for k, v in _bundled_context().items() if v == "@nest")


def _dropped(name: str, node: str | None, what: str, fix: str) -> UnreadableInput:
    return UnreadableInput(f"{what}, so JSON-LD would silently drop it", file=name, node=node, fix=fix)


def _make_self_contained(doc: Any, name: str, node: str | None = None) -> Any:
    """Walk the whole JSON value, resolve every ``@context`` (see :func:`_resolve_context`) and refuse what
    rdflib's JSON-LD processing would drop without a word: ``@id`` values that are not IRIs, ``null``
    values, keys of keyword form that are no keyword (``@comment``), blank-node keys (``_:p``), value
    objects with other keys or a language tag on a non-string or a malformed tag, and ``properties`` /
    ``relations`` (``@nest``) that are not objects. ``node`` is the ``@id`` of the enclosing node object,
    for messages."""
    if isinstance(doc, str):
        _check_text(doc, name, node)
        return doc
    if isinstance(doc, list):
        for x in doc:
            if x is None:
                raise _dropped(name, node, "an array holds null", "remove the null item (JSON-LD has no null values)")
        return [_make_self_contained(x, name, node) for x in doc]
    if isinstance(doc, dict):
        if isinstance(doc.get("@id"), str):
            node = doc["@id"]
        out: dict[str, Any] = {}
        if "@value" in doc:
            _check_value_object(doc, name, node)
        for key, value in doc.items():
            _check_text(key, name, node)
            if key == "@context":
                out[key] = _resolve_context(value, name, node)
                continue
            if value is None:
                raise _dropped(name, node, f"key {key!r} is null",
                               f"remove {key!r} or give it a value (JSON-LD has no null values)")
            if _KEYWORD_FORM.fullmatch(key) and key not in _KEYWORDS:
                raise _dropped(name, node, f"key {key!r} has the form of a JSON-LD keyword but is none",
                               "rename the key (keys starting with @ are reserved for JSON-LD keywords)")
            if key.startswith("_:"):
                raise _dropped(name, node, f"key {key!r} is a blank-node name, not a property",
                               "use a property of the kgcop vocabulary as key")
            if key in _nest_keys() and not (isinstance(value, dict) or (
                    isinstance(value, list) and all(isinstance(v, dict) for v in value))):
                raise _dropped(name, node, f"{key!r} holds {type(value).__name__} {json.dumps(value)[:60]} instead "
                               "of an object of keys", f'write "{key}": {{"key": value, ...}}')
            if key == "@id":
                _check_id(value, name)
                out[key] = value
            elif key == "@type" and not (isinstance(value, str) or (
                    isinstance(value, list) and all(isinstance(v, str) for v in value))):
                raise UnreadableInput(
                    f"@type {json.dumps(value)[:80]} is not a class name; JSON-LD would silently drop it",
                    file=name, node=node, fix='write a class name or a list of them, e.g. "@type": "Lane"')
            elif key == "@reverse" and not isinstance(value, dict):
                raise _dropped(name, node, "@reverse does not hold an object of properties",
                               '"@reverse": {"first_argument": "SA_x"} (or write the statement forwards)')
            else:
                if (isinstance(value, list) and key not in _list_keys() and not key.startswith("@")
                        and any(isinstance(v, list) for v in value)):
                    raise UnreadableInput(
                        f"key {key!r} holds an array of arrays, but it is not a list-valued key",
                        file=name, fix=f"give {key!r} one value or a flat array of values "
                                       "(only keys such as EB_parameter_value hold nested lists)")
                out[key] = _make_self_contained(value, name, node)
        return out
    return doc


def _check_value_object(doc: dict[str, Any], name: str, node: str | None) -> None:
    extra = sorted(k for k in doc if k not in _VALUE_KEYS)
    if extra:
        raise _dropped(name, node, f"a value object (with @value) also has the key {extra[0]!r}",
                       "a value object holds only @value and optionally @type or @language")
    lang = doc.get("@language")
    if lang is not None:
        if not isinstance(doc["@value"], str):
            raise _dropped(name, node, f"@language {json.dumps(lang)[:40]} is given for the non-text value "
                                       f"{json.dumps(doc['@value'])[:40]}",
                           "remove @language (it applies to text only; numbers are written plain)")
        if "@type" in doc:
            raise _dropped(name, node, "a value object has both @language and @type",
                           "keep one of them")
        if not isinstance(lang, str) or not _LANGUAGE_TAG.fullmatch(lang):
            raise _dropped(name, node, f"@language {json.dumps(lang)[:40]} is not a language tag",
                           'write a tag such as "en" or "de-CH"')


def _has_context(doc: Any) -> bool:
    if isinstance(doc, dict):
        return "@context" in doc
    if isinstance(doc, list):
        return bool(doc) and all(_has_context(x) for x in doc)
    return False


def _parse_jsonld(doc: Any, name: str, base: str) -> Graph:
    if not _has_context(doc):
        items = doc if isinstance(doc, list) else [doc]
        if items and all(isinstance(x, dict) and "EB_type" in x for x in items):
            raise UnreadableInput(
                "this is a behavior area in the paper's structure (EB_type, coordinates_x, ...), not a JSON-LD "
                "knowledge file", file=name,
                fix="inject it with `kgcop map inject FILE --db URL` or name it under a scenario's inject:; "
                    "the checks run there")
        raise UnreadableInput(
            "JSON-LD document has no @context, so none of its keys would mean anything",
            file=name, fix=f'add "@context": "{resources.CONTEXT_IRI}" at the top level',
        )
    try:
        doc = _make_self_contained(doc, name)
        text = json.dumps(doc)
    except RecursionError:
        raise UnreadableInput("JSON nesting is too deep", file=name, fix="flatten the document") from None
    graph = _bounded_graph()
    try:
        with warnings.catch_warnings(), _quiet_rdflib():  # rdflib warns about its own use of ConjunctiveGraph
            warnings.simplefilter("ignore", DeprecationWarning)
            graph.parse(data=text, format="json-ld", base=base)
    except _TooManyStatements:
        raise _too_many_statements(name) from None
    except RecursionError:
        raise UnreadableInput("JSON nesting is too deep", file=name, fix="flatten the document") from None
    except Exception as exc:  # noqa: BLE001 - untrusted input; rdflib's JSON-LD parser raises assorted types
        raise UnreadableInput(f"invalid JSON-LD: {exc}", file=name,
                              fix="check the document against the JSON-LD 1.1 syntax") from None
    _unbound(graph)
    _merge_named_graphs(graph)
    _check_nodes_kept(doc, graph, name, base)
    return graph


def _merge_named_graphs(graph: Graph) -> None:
    """Move the statements of JSON-LD named graphs (``{"@id": "g", "@graph": [...]}`` inside a document,
    ``@container: @graph`` terms) into ``graph``: kgcop has one knowledge graph, and rdflib's JSON-LD
    parser files named graphs under their own name in the store, where a plain graph never sees them."""
    store = graph.store
    for ctx in list(store.contexts()):
        if ctx.identifier == graph.identifier:
            continue
        for t, _ in list(store.triples((None, None, None), context=ctx)):
            graph.add(t)
        store.remove_graph(ctx)


def _check_nodes_kept(doc: Any, graph: Graph, name: str, base: str) -> None:
    """The last line of defence against statements that JSON-LD processing drops without a word: every
    node object with an ``@id`` and at least one property must appear in the graph. Ids are resolved with
    the document's top-level context; subtrees with a context of their own are not checked."""
    from rdflib.plugins.shared.jsonld.context import Context

    top = doc.get("@context") if isinstance(doc, dict) else None
    ctx = Context(base=base, version=1.1)
    try:
        if top is not None:
            ctx.load(top, base)
    except Exception:  # noqa: BLE001 - the parser accepted it; a context we cannot load here is not checked
        return
    terms = set(graph.subjects()) | {o for o in graph.objects() if not isinstance(o, rdflib.Literal)}
    stack: list[Any] = [doc.get("@graph", doc) if isinstance(doc, dict) and "@context" in doc else doc]
    while stack:
        item = stack.pop()
        if isinstance(item, list):
            stack.extend(item)
            continue
        if not isinstance(item, dict) or ("@context" in item and item is not doc):
            continue
        nid = item.get("@id")
        props = [k for k, v in item.items() if not k.startswith("@") and v not in ([], {})]
        if isinstance(nid, str) and props and not nid.startswith("_:"):
            iri = ctx.resolve(nid)
            if rdflib.URIRef(iri) not in terms:
                raise UnreadableInput(
                    f"the node {nid!r} has properties ({', '.join(sorted(props)[:4])}), but JSON-LD processing "
                    "produced no statement about it: they would be silently ignored", file=name, node=nid,
                    fix="check the keys against the kgcop context (https://w3id.org/kgcop/context.jsonld) and "
                        "remove any inline @context that redefines them")
        stack.extend(v for k, v in item.items() if k != "@context" and isinstance(v, (dict, list)))


# ------------------------------------------------------------------------------------------------------
# GeoJSON
# ------------------------------------------------------------------------------------------------------

def _fmt_number(v: Any) -> str:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"coordinate {v!r} is not a number")
    if isinstance(v, int):
        return str(v)
    if not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return str(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)


def _fmt_position(p: Any) -> str:
    if not isinstance(p, list) or len(p) < 2:
        raise TypeError(f"position {p!r} is not a list of 2 or 3 numbers")
    return " ".join(_fmt_number(v) for v in p)


def _fmt_ring(ring: Any) -> str:
    if not isinstance(ring, list):
        raise TypeError(f"{ring!r} is not a list of positions")
    return "(" + ", ".join(_fmt_position(p) for p in ring) + ")"


def geojson_to_wkt(geometry: Any) -> str:
    """WKT of a GeoJSON geometry object, numbers written as in the file (``10`` -> ``10``, ``0.5`` -> ``0.5``).

    The formatting is canonical so that a GeoJSON map and the Turtle written from it give identical WKT
    literals: ``POLYGON ((0 0, 10 0, 10 6, 0 6, 0 0))``. Raises ``TypeError``/``ValueError`` on a malformed
    geometry; validity (self-intersection, NaN, too few vertices) is checked by :mod:`kgcop.knowledge.validate`.
    """
    if geometry is None:
        raise TypeError("the feature has no geometry (it is missing or null)")
    if not isinstance(geometry, dict):
        raise TypeError("geometry is not a JSON object")
    gtype = geometry.get("type")
    coords = geometry.get("coordinates")
    if gtype == "Point":
        return f"POINT ({_fmt_position(coords)})"
    if gtype == "LineString":
        return f"LINESTRING {_fmt_ring(coords)}"
    if gtype == "Polygon":
        if not isinstance(coords, list) or not coords:
            raise TypeError("Polygon coordinates must be a non-empty list of rings")
        return "POLYGON (" + ", ".join(_fmt_ring(r) for r in coords) + ")"
    if gtype == "MultiPoint":
        if not isinstance(coords, list):
            raise TypeError("MultiPoint coordinates must be a list of positions")
        return "MULTIPOINT (" + ", ".join(f"({_fmt_position(p)})" for p in coords) + ")"
    if gtype == "MultiLineString":
        if not isinstance(coords, list):
            raise TypeError("MultiLineString coordinates must be a list of line strings")
        return "MULTILINESTRING (" + ", ".join(_fmt_ring(r) for r in coords) + ")"
    if gtype == "MultiPolygon":
        if not isinstance(coords, list):
            raise TypeError("MultiPolygon coordinates must be a list of polygons")
        parts = []
        for poly in coords:
            if not isinstance(poly, list) or not poly:
                raise TypeError("each MultiPolygon member must be a non-empty list of rings")
            parts.append("(" + ", ".join(_fmt_ring(r) for r in poly) + ")")
        return "MULTIPOLYGON (" + ", ".join(parts) + ")"
    raise ValueError(f"unsupported GeoJSON geometry type {gtype!r}")


def geojson_features(doc: Any, name: str) -> list[Any]:
    """The ``features`` list of a GeoJSON FeatureCollection; UnreadableInput when ``doc`` is none."""
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise UnreadableInput("GeoJSON must be a FeatureCollection", file=name,
                              fix='write {"type": "FeatureCollection", "features": [...]}')
    features = doc.get("features")
    if not isinstance(features, list):
        raise UnreadableInput('GeoJSON FeatureCollection has no "features" list', file=name,
                              fix='add "features": [ ... ]')
    return features


def geojson_feature(i: int, feat: Any, name: str, seen: set[str]) -> tuple[str, dict[str, Any], str]:
    """The checks every GeoJSON feature must pass, whichever way the map is read (these JSON-LD and
    :mod:`kgcop.knowledge.maps`): ``(id, properties, SA_type)`` of feature number ``i``; ``seen`` collects
    the ids. Raises UnreadableInput naming the feature (a Feature object with properties, an ``id`` string
    that is a valid, unique name, an ``SA_type``, ``displaceable`` true or false)."""
    where = f"feature #{i}"
    if not isinstance(feat, dict) or feat.get("type") != "Feature":
        raise UnreadableInput(f'{where} is not a GeoJSON Feature object', file=name,
                              fix='give each feature "type": "Feature", "properties" and "geometry"')
    props = feat.get("properties")
    if not isinstance(props, dict):
        raise UnreadableInput(f'{where} has no "properties" object', file=name,
                              fix='add "properties": {"id": ..., "SA_type": ...}')
    fid = props.get("id", feat.get("id"))
    if not isinstance(fid, str) or not fid:
        raise UnreadableInput(f'{where} has no "id" string in its properties', file=name,
                              fix='add "id": "L1" (a name for the semantic annotation) to its properties')
    where = f"feature #{i} ({fid})"
    if _BAD_IRI_CHARS.search(fid):
        raise UnreadableInput(f'{where}: id {fid!r} contains spaces, control characters or one of <>"{{}}|\\^`', file=name,
                              node=fid, fix="use letters, digits, '_', '-' and '.' in ids, e.g. L1 or wall_3")
    if fid in seen:
        raise UnreadableInput(f'{where}: id {fid!r} is used by two features', file=name, node=fid,
                              fix="give every feature its own id")
    seen.add(fid)
    sa_type = props.get("SA_type")
    if not isinstance(sa_type, str) or not sa_type:
        raise UnreadableInput(f'{where} has no "SA_type"', file=name, node=fid,
                              fix='add "SA_type": "Lane" (or Wall, Pillar, Goal, ...) to its properties')
    if "displaceable" in props and not isinstance(props["displaceable"], bool):
        raise UnreadableInput(f'{where}: "displaceable" must be true or false', file=name, node=fid,
                              fix='write "displaceable": true or "displaceable": false')
    return fid, props, sa_type


def geojson_property(i: int, fid: str, key: str, value: Any, name: str) -> None:
    """Refuse a GeoJSON feature property that no reading of the map may keep: a JSON-LD keyword as key,
    a null value (JSON-LD would drop it without a word)."""
    if key.startswith("@"):
        raise UnsafeInput(f'feature #{i} ({fid}): property key {key!r} is a JSON-LD keyword and is refused',
                          file=name, node=fid, fix="rename the property")
    if value is None:
        raise UnreadableInput(f"feature #{i} ({fid}): property {key!r} is null, which would silently drop it",
                              file=name, node=fid, fix=f"remove {key!r} or give it a value")


def _geojson_to_jsonld(doc: Any, name: str) -> dict[str, Any]:
    """Translate a GeoJSON FeatureCollection into a JSON-LD document under the bundled context.

    Each feature becomes ``{"@id": id, "@type": SA_type, "displaceable": ..., <annotations>,
    "hasGeometry": {"asWKT": WKT}}``. A geometry kgcop cannot turn into WKT is kept verbatim as
    ``geo:asGeoJSON`` so that ``kgcop validate`` reports it on the feature's node. This is the RDF reading
    of a GeoJSON map (:func:`load_file`); :mod:`kgcop.knowledge.maps` reads the same file straight into
    geometry, with the same checks (:func:`geojson_feature`, :func:`geojson_property`).
    """
    features = geojson_features(doc, name)
    nodes: list[dict[str, Any]] = []
    seen: set[str] = set()
    for i, feat in enumerate(features):
        fid, props, sa_type = geojson_feature(i, feat, name, seen)
        node: dict[str, Any] = {"@id": fid, "@type": sa_type}
        if "displaceable" in props:
            node["displaceable"] = props["displaceable"]
        for key, value in props.items():
            if key in _GEOJSON_RESERVED:
                continue
            geojson_property(i, fid, key, value, name)
            node[key] = value
        geometry = feat.get("geometry")
        try:
            node["hasGeometry"] = {"asWKT": geojson_to_wkt(geometry)}
        except (TypeError, ValueError, RecursionError):
            node["hasGeometry"] = {"geo:asGeoJSON": {"@value": json.dumps(geometry),
                                                     "@type": "geo:geoJSONLiteral"}}
        nodes.append(node)
    return {"@context": resources.CONTEXT_IRI, "@graph": nodes}


# ------------------------------------------------------------------------------------------------------
# Public API
# ------------------------------------------------------------------------------------------------------

def load_file(path: str | os.PathLike[str], *, base: str = str(APP)) -> Graph:
    """Load one application file into a new graph, refusing anything unsafe.

    Formats by extension: ``.ttl`` Turtle; ``.jsonld``/``.json`` JSON-LD under the bundled context (a
    ``.json`` file that is a GeoJSON FeatureCollection is read as GeoJSON); ``.geojson`` a GeoJSON
    FeatureCollection of semantic annotations. Relative IRIs resolve against ``base``.

    Raises :class:`kgcop.errors.UnreadableInput` (missing, too large, unknown format, syntax error with
    line and column) or :class:`kgcop.errors.UnsafeInput` (XML, remote/relative @context, @import,
    owl:imports, SHACL statements).
    """
    p = Path(path)
    name = str(path)
    ext = p.suffix.lower()
    if ext in _XML_EXTENSIONS:
        raise UnsafeInput(
            f"{ext} files (RDF/XML, OWL/XML) are refused: XML entity expansion and external entities can read "
            "other files or exhaust memory",
            file=name, fix="convert it to Turtle (.ttl) on a trusted machine, e.g. `rdfpipe -i xml -o turtle`",
        )
    fmt = FORMATS.get(ext)
    if fmt is None:
        raise UnreadableInput(
            f"unknown file type {ext or '(no extension)'!r}",
            file=name, fix="kgcop reads Turtle (.ttl), JSON-LD (.jsonld, .json) and GeoJSON (.geojson)",
        )
    text = _read_text(p)
    if fmt == "turtle":
        graph = _bounded_graph()
        try:
            with _quiet_rdflib():
                graph.parse(data=text, format="turtle", publicID=base)
        except BadSyntax as exc:
            line, col, note = _syntax_position(exc)
            raise UnreadableInput(f"Turtle syntax error{note}: {exc._why}", file=name, line=line, column=col,
                                  fix="fix the Turtle syntax at that position") from None
        except _TooManyStatements:
            raise _too_many_statements(name) from None
        except RecursionError:
            raise UnreadableInput("Turtle nesting ([ ... ] or ( ... ) inside one another) is too deep", file=name,
                                  fix="give nested nodes names and refer to them") from None
        except Exception as exc:  # noqa: BLE001 - untrusted input; other rdflib parser errors (bad IRIs, ...)
            raise UnreadableInput(f"Turtle could not be parsed: {exc}", file=name,
                                  fix="fix the Turtle syntax") from None
        _unbound(graph)
        _check_turtle_underflow(text, graph, name)
    else:
        doc = _json_loads(text, name)
        if fmt == "geojson" or (isinstance(doc, dict) and doc.get("type") == "FeatureCollection"
                                and "@context" not in doc):
            doc = _geojson_to_jsonld(doc, name)
        graph = _parse_jsonld(doc, name, base)
    _check_loaded(graph, name)
    return graph


def geojson_graph(doc: Any, name: str, *, base: str = str(APP)) -> Graph:
    """The RDF graph of a parsed GeoJSON FeatureCollection ``doc`` (file ``name``), read through JSON-LD
    exactly as :func:`load_file` reads a ``.geojson`` file."""
    graph = _parse_jsonld(_geojson_to_jsonld(doc, name), name, base)
    _check_loaded(graph, name)
    return graph


def read_json(path: str | os.PathLike[str]) -> tuple[str, Any]:
    """The text and the parsed JSON value of an application file, with the checks of :func:`load_file`
    (size, encoding, XML, duplicate keys, numbers that underflow, nesting)."""
    text = _read_text(Path(path))
    return text, _json_loads(text, str(path))


def _check_loaded(graph: Graph, name: str) -> None:
    """The checks every parsed application graph passes (see the module docstring)."""
    _check_graph(graph, name)
    for s, p, o in graph:
        if isinstance(s, rdflib.Literal):
            raise UnreadableInput(
                f"the value {str(s)[:60]!r} is used as the subject of {_short(p)} (e.g. through @reverse)",
                file=name, node=_node_name(graph, o),
                fix="@reverse and reverse terms need a node (an @id), not a text or number")
        for term in (s, p, o):
            if _SURROGATES.search(term):
                _check_text(str(term), name, None if term is s else _node_name(graph, s))
            if isinstance(term, rdflib.URIRef) and _BAD_IRI_CHARS.search(term):
                # rdflib keeps such IRIs; SHACL reports and serialisation then fail on them
                raise UnreadableInput(
                    f"{_short(term)!r} is not a valid IRI (it contains spaces, control characters or one of <>\"{{}}|\\^`)",
                    file=name, node=_node_name(graph, s) if term is not s else None,
                    fix="check the spelling of names and keys: no spaces; a key starting with @ must be a "
                        "JSON-LD keyword such as @id")
        if p == GEO.asWKT and isinstance(o, rdflib.Literal) and wkt_nesting(o) > MAX_WKT_NESTING:
            raise UnsafeInput(
                f"a WKT geometry is nested more than {MAX_WKT_NESTING} parentheses deep (GEOMETRYCOLLECTIONs inside "
                "one another?); kgcop refuses it because the geometry library would crash on it",
                file=name, node=_node_name(graph, s), fix="use a POLYGON, MULTIPOLYGON, LINESTRING or POINT")
        if not isinstance(o, rdflib.Literal) or o.datatype is None:
            continue
        if "@" in str(o.datatype):
            raise UnreadableInput(f"malformed value {str(o)!r}: the JSON-LD could not be interpreted as written",
                                  file=name, node=_node_name(graph, s),
                                  fix="check the nesting of arrays and objects around this value")
        if o.ill_typed:
            raise UnreadableInput(f"value {str(o)!r} is not a valid {_short(o.datatype)}", file=name,
                                  node=_node_name(graph, s), fix=f"write a valid {_short(o.datatype)} or a plain string")


#: Turtle tokens, scanned left to right: strings, IRIs and comments (skipped whole), and doubles written with
#: an exponent as whole tokens (not part of a name)
_TURTLE_TOKENS = re.compile(
    r'(?P<skip>"""(?:[^"\\]|\\.|"(?!""))*"""'
    r"|'''(?:[^'\\]|\\.|'(?!''))*'''"
    r'|"(?:[^"\\\n]|\\.)*"'
    r"|'(?:[^'\\\n]|\\.)*'"
    r"|<[^>\n]*>|#[^\n]*)"
    r"|(?<![\w:.\-])(?P<num>[-+]?(?:[0-9]+\.[0-9]*|\.[0-9]+|[0-9]+)[eE][-+]?[0-9]+)(?![\w.:\-])")


def _check_turtle_underflow(text: str, graph: Graph, name: str) -> None:
    """Refuse a Turtle double such as ``1e-400`` that is not zero as written but zero as a float: rdflib
    normalises the literal to "0.0" at once, so this scans the text (strings, IRIs and comments skipped),
    and only when the graph holds a double equal to 0."""
    if not any(isinstance(o, rdflib.Literal) and o.datatype == rdflib.XSD.double and o.value == 0
               for o in graph.objects()):
        return
    for m in _TURTLE_TOKENS.finditer(text):
        token = m.group("num")
        if token is not None and float(token) == 0.0 and _NONZERO_MANTISSA.match(token):
            line, col = _line_col(text, m.start("num"))
            raise UnreadableInput(f"the number {token} is too small to be represented: it would be read as 0",
                                  file=name, line=line, column=col,
                                  fix="write 0 if you mean zero, else a number of ordinary size (SI units)")


def load_bundled(path: str | os.PathLike[str]) -> Graph:
    """Load one of kgcop's own bundled Turtle files (ontology, control knowledge, shapes).

    Bundled files are trusted, so SHACL statements are allowed; everything else is as in :func:`load_file`.
    """
    p = Path(path)
    text = _read_text(p)
    graph = Graph()
    try:
        graph.parse(data=text, format="turtle", publicID=str(APP))
    except BadSyntax as exc:
        line, col, _ = _syntax_position(exc)
        raise UnreadableInput(f"bundled file has a Turtle syntax error: {exc._why}", file=str(p), line=line,
                              column=col, fix="reinstall kgcop; this is a bug in the package") from None
    return graph


__all__ = [
    "FORMATS",
    "MAX_FILE_BYTES",
    "MAX_STATEMENTS",
    "MAX_WKT_NESTING",
    "geojson_feature",
    "geojson_features",
    "geojson_graph",
    "geojson_property",
    "geojson_to_wkt",
    "harden_sparql",
    "load_bundled",
    "load_file",
    "normalise_newlines",
    "read_json",
    "short",
    "wkt_nesting",
]
