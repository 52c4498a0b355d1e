"""Table 1's parameter values are kgcop's choice: every SB (and AE) of the bundled Table 1 that has values
says so in an rdfs:comment, and docs/table1-values.md lists exactly the values the file holds."""
from __future__ import annotations

import re
from pathlib import Path

import pytest
from rdflib import Graph
from rdflib.collection import Collection
from rdflib.namespace import RDF, RDFS

from kgcop import resources
from kgcop.knowledge import graph as kgraph
from kgcop.knowledge.vocab import KG

BEHAVIORS = resources.data_dir() / "behaviors"
DOC = Path(__file__).resolve().parents[1] / "docs" / "table1-values.md"
CHOSEN = "chosen by kgcop"


def _items(g: Graph, head) -> list:
    return [_items(g, x) if (x, RDF.first, None) in g else x.toPython() for x in Collection(g, head)] \
        if head is not None and head != RDF.nil else []


def _shown(v) -> str:
    """A value as the doc table writes it: numbers with ``g`` formatting, strings as they are."""
    if isinstance(v, list):
        return "[" + ", ".join(_shown(x) for x in v) + "]"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return format(float(v), "g")
    return str(v)


def _number_or_text(cell: str) -> str:
    try:
        return _shown(float(cell))
    except ValueError:
        return cell


def _sb_number(sb) -> int:
    return int(str(sb).rsplit("_", 1)[1])


def _file_values(path: Path) -> set[tuple[str, str, str]]:
    """(SBn, parameter label, value) for every EB and transformation parameter value of the file."""
    g = kgraph.load_application([path])   # with the bundled ontology: parameter types and their labels
    out = set()
    for sb in g.subjects(KG.execute_EB, None):
        n = f"SB{_sb_number(sb)}"
        ae = g.value(sb, KG.description_geometry_BA)
        for holder, kind, values in (
                (g.value(sb, KG.execute_EB), KG.EB_parameter_type, g.value(sb, KG.EB_parameter_value)),
                (g.value(ae, KG.transformation_query), KG.transformation_parameter_type,
                 g.value(ae, KG.transformation_parameter_value))):
            head = g.value(holder, kind)
            labels = [str(g.value(t, RDFS.label)) for t in Collection(g, head)] if head != RDF.nil else []
            for label, v in zip(labels, _items(g, values), strict=True):
                out.add((n, label, _shown(v)))
    return out


def _doc_rows() -> list[list[str]]:
    rows = []
    for line in DOC.read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 6 and re.fullmatch(r"SB\d+", cells[0]):
            rows.append(cells)
    return rows


@pytest.mark.parametrize("name", ["paper_table1.ttl", "paper_table1.jsonld"])
def test_every_chosen_value_is_marked_as_chosen(name):
    g = kgraph.load_application([BEHAVIORS / name])
    sbs = sorted(g.subjects(KG.execute_EB, None), key=_sb_number)
    assert len(sbs) == 13
    for sb in sbs:
        ae = g.value(sb, KG.description_geometry_BA)
        eb_values = _items(g, g.value(sb, KG.EB_parameter_value))
        tsq_values = _items(g, g.value(ae, KG.transformation_parameter_value))
        comment = str(g.value(sb, RDFS.comment) or "")
        assert comment, f"{sb} has no rdfs:comment"
        if eb_values or tsq_values:
            assert CHOSEN in comment.lower(), (sb, comment)
            assert "docs/table1-values.md" in comment, sb
        if tsq_values:
            assert CHOSEN in str(g.value(ae, RDFS.comment) or "").lower(), ae
        assert "Table 1" in comment   # and says what is the paper's


def test_both_files_carry_the_same_comments():
    a, b = (kgraph.load_application([BEHAVIORS / n]) for n in ("paper_table1.ttl", "paper_table1.jsonld"))
    ca = {(s, o) for s, o in a.subject_objects(RDFS.comment)}
    assert ca == {(s, o) for s, o in b.subject_objects(RDFS.comment)}
    assert len(ca) == 13 + 6   # every SB, and AE_6, 7, 8, 11, 12, 13 (the AEs with parameters)


def test_doc_table_lists_every_value_of_the_file():
    documented = {(r[0], r[1], _number_or_text(r[2].strip("`"))) for r in _doc_rows()}
    for name in ("paper_table1.ttl", "paper_table1.jsonld"):
        in_file = _file_values(BEHAVIORS / name)
        assert len(in_file) == 29
        assert in_file - documented == set(), f"values of {name} missing in {DOC.name}"
        assert documented - in_file == set(), f"{DOC.name} lists values that {name} does not hold"


def test_doc_table_says_chosen_unless_the_paper_gives_the_value():
    rows = _doc_rows()
    sources = {(r[0], r[1]): r[4] for r in rows}
    assert sources.pop(("SB2", "translational speed limit")) == "paper §4.1 example"
    assert sources.pop(("SB2", "rotational speed limit")) == "paper §4.1 example"
    assert set(sources.values()) == {"chosen"}
    assert all(r[3] and r[5] for r in rows)   # a unit and a reason on every row


def test_headers_point_to_the_doc():
    ttl = (BEHAVIORS / "paper_table1.ttl").read_text(encoding="utf-8")
    header = ttl.split("@base", 1)[0]
    assert "docs/table1-values.md" in header and "kgcop's choice" in header
    assert "docs/table1-values.md" in (Path(__file__).resolve().parents[1] / "README.md").read_text()
    g = kgraph.load_application([BEHAVIORS / "figure2.ttl"])
    for sb in g.subjects(KG.execute_EB, None):
        if _items(g, g.value(sb, KG.EB_parameter_value)):
            assert CHOSEN in str(g.value(sb, RDFS.comment)).lower(), sb
