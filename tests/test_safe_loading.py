"""Issue 2 item 8: loading untrusted files never touches the network or any file other than those named.

Remote, relative and cyclic @context, @import, owl:imports, SHACL in application files, RDF/XML with
entity expansion and oversize files are refused with exit code 2 and a clear message; syntax errors give
line and column. An audit hook proves that load + inference + validation open no socket and no file other
than the named ones and kgcop's bundled files.
"""
from __future__ import annotations

from pathlib import Path

import pytest
from rdflib import Graph

from kgcop import resources
from kgcop.cli import main
from kgcop.errors import UnreadableInput, UnsafeInput
from kgcop.knowledge import graph as kgraph
from kgcop.knowledge import io
from kgcop.knowledge.validate import validate

BAD = Path(__file__).parent / "bad"

# file -> (exception class, words of the message)
REFUSED: dict[str, tuple[type, list[str]]] = {
    "ctx_remote.jsonld": (UnsafeInput, ["'https://example.org/evil-context.jsonld' is remote", "never fetches"]),
    "ctx_relative.jsonld": (UnsafeInput, ["is relative (another file)"]),
    "ctx_cyclic.jsonld": (UnsafeInput, ["'ctx_cyclic.jsonld' is relative"]),
    "ctx_import.jsonld": (UnsafeInput, ["@import", "refused"]),
    "ctx_scoped_remote.jsonld": (UnsafeInput, ["scoped-context.jsonld' is remote"]),
    "ctx_nested_remote.jsonld": (UnsafeInput, ["'http://192.0.2.1/ctx' is remote"]),
    "owl_imports.ttl": (UnsafeInput, ["node my_behaviors", "owl:imports https://example.org/more-behaviors.ttl"]),
    "owl_imports.jsonld": (UnsafeInput, ["node my_behaviors", "owl:imports"]),
    "xml_entities.rdf": (UnsafeInput, [".rdf files (RDF/XML, OWL/XML) are refused", "entity expansion"]),
    "xml_disguised.ttl": (UnsafeInput, ["contains XML", "entity expansion"]),
    "shacl_sparql.ttl": (UnsafeInput, ["node EvilShape", "SHACL statement", "sh:sparql"]),
    "unknown_format.yaml": (UnreadableInput, ["unknown file type '.yaml'"]),
    "syntax_error.ttl": (UnreadableInput, ["line 6, column 1", "Turtle syntax error"]),
    "syntax_error.jsonld": (UnreadableInput, ["line 4, column 59", "JSON syntax error"]),
    "no_context.jsonld": (UnreadableInput, ["no @context"]),
    "syntax_ill_typed.ttl": (UnreadableInput, ["node SB_1", "'fast' is not a valid xsd:double"]),
    "syntax_cyclic_list.ttl": (UnreadableInput, ["malformed RDF list", "loops back"]),
    "syntax_nested_arrays.jsonld": (UnreadableInput, ["'first_argument' holds an array of arrays"]),
    "geojson_no_id.geojson": (UnreadableInput, ["feature #0 has no \"id\""]),
    "duplicate_key.jsonld": (UnreadableInput, ["key 'properties' appears twice"]),
}


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_refused_input_exit_2(name, capsys):
    exc_type, words = REFUSED[name]
    path = BAD / name
    with pytest.raises(exc_type) as e:
        io.load_file(path)
    assert e.value.problem.file == str(path) and e.value.problem.fix
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"kgcop validate: {path}")
    for w in words:
        assert w in err, err
    assert "fix:" in err and "Traceback" not in err


def test_refused_input_as_json(capsys):
    import json
    path = BAD / "syntax_error.ttl"
    assert main(["validate", str(path), "--format", "json"]) == 2
    data = json.loads(capsys.readouterr().out)
    assert data["conforms"] is False and data["unreadable"] is True
    assert data["problems"][0]["line"] == 6 and data["problems"][0]["column"] == 1


def test_missing_file(capsys):
    assert main(["validate", str(BAD / "does_not_exist.ttl")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_oversize_file_is_refused_unread(tmp_path, capsys):
    big = tmp_path / "huge.ttl"
    with open(big, "wb") as fh:          # sparse: costs no disk space
        fh.truncate(io.MAX_FILE_BYTES + 1)
    assert io.MAX_FILE_BYTES == 32 * 1024 * 1024
    assert main(["validate", str(big)]) == 2
    err = capsys.readouterr().err
    assert "larger than the limit of 33554432 bytes (32 MiB)" in err


def test_sparql_service_load_and_from_do_not_fetch():
    g = Graph()
    g.parse(data="<http://x/a> <http://x/b> <http://x/c> .", format="turtle")
    with pytest.raises(UnsafeInput, match="SERVICE"):
        list(g.query("SELECT * WHERE { SERVICE <http://192.0.2.1/sparql> { ?s ?p ?o } }"))
    assert len(list(g.query("SELECT * FROM <http://192.0.2.1/data.ttl> WHERE { ?s ?p ?o }"))) in (0, 1)


# ------------------------------------------------------------------------------------------------------
# Audit hook: no socket, no unexpected open
# ------------------------------------------------------------------------------------------------------

# the `audit` fixture (tests/conftest.py, tests/_guards.py) records socket use and unexpected opens


GOOD = [resources.data_dir() / "behaviors" / "paper_table1.jsonld",
        resources.data_dir() / "behaviors" / "figure2.ttl",
        resources.data_dir() / "maps" / "figure2_A.geojson"]


def test_audit_hook_catches_what_it_should(audit, tmp_path):
    other = tmp_path / "other.txt"
    other.write_text("x")

    def misbehave():
        other.read_text()
        import socket
        try:
            socket.getaddrinfo("localhost", 80)
        except OSError:
            pass
    audit.run(misbehave, allowed=[])
    events = {e for e, _ in audit.violations}
    assert events == {"open", "socket.getaddrinfo"}


def test_load_and_validate_open_only_named_and_bundled_files(audit):
    validate(GOOD)  # warm up: imports and caches happen outside the audit window
    report = audit.run(lambda: validate(GOOD), allowed=GOOD)
    assert report.conforms
    assert audit.violations == []
    g = audit.run(lambda: kgraph.load_application(GOOD), allowed=GOOD)
    assert len(g) > 1000 and audit.violations == []


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_refusals_open_nothing_else(audit, name):
    path = BAD / name
    validate(GOOD)

    def attempt():
        try:
            validate([path])
        except (UnsafeInput, UnreadableInput):
            return "refused"
        return "accepted"
    assert audit.run(attempt, allowed=[path]) == "refused"
    assert audit.violations == []


@pytest.mark.parametrize("name", ["unknown_eb.jsonld", "filtered_dangling.ttl", "geojson_nan.geojson"])
def test_invalid_input_opens_nothing_else(audit, name):
    path = BAD / name
    validate([path])
    report = audit.run(lambda: validate([path]), allowed=[path])
    assert not report.conforms and audit.violations == []
