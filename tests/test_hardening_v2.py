"""Issue 13 ("Hardening v2"): hostile and malformed inputs that got through, one test per reported problem.

The bad files themselves are corpus cases (``tests/corpus/MANIFEST.yaml``, the ``issue 13`` section); the
tests here check the behaviour that matters beyond the message: a rule is applied or refused (never
dropped), the simulator counts a collision with a body the controller could not see, the deadline holds
under perception load, the working directory has no effect, outputs are checked before a run.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from kgcop.knowledge import io
from kgcop.runtime.behavior_map import BehaviorMap

CORPUS = Path(__file__).parent / "corpus"
SUPPORT = CORPUS / "support"
CTX = "https://w3id.org/kgcop/context.jsonld"


def _no_enter_sbs(prefix: str) -> list[dict]:
    """SB13-like no-enter SBs for walls and pillars, in the paper's JSON structure."""
    out = []
    for cls in ("Wall", "Pillar"):
        out += [{"@id": f"SB_{prefix}_{cls}", "properties": {"EB_parameter_value": [], "intention_type": "NoDamage"},
                 "relations": {"execute_EB": "EB_no_enter", "description_geometry_BA": f"AE_{prefix}_{cls}"}},
                {"@id": f"AE_{prefix}_{cls}", "properties": {"transformation_parameter_value": [0.05]},
                 "relations": {"transformation_query": "SQ_BufferArea", "execute_transformation_on": f"SA_{cls}"}},
                {"@id": f"SA_{cls}", "properties": {"SA_type": cls, "displaceable": False}}]
    return out


# ------------------------------------------------------------------------------------------------------
# JSON-LD named graphs and other constructs that made statements disappear
# ------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("shape", ["nested", "top_level", "graph_container"])
def test_no_enter_sbs_in_a_named_graph_make_no_enter_areas(tmp_path, shape):
    """Before: the no-enter SBs inside a named graph were dropped, the behavior map had no no-enter area
    and the simulated robot drove into a bin with exit 0. Now named graphs are merged into the one graph."""
    sbs = _no_enter_sbs(shape)
    if shape == "nested":
        doc = {"@context": CTX, "@graph": [{"@id": "safety_rules", "@graph": sbs}]}
    elif shape == "top_level":
        doc = {"@context": CTX, "@id": "safety_rules", "@graph": sbs}
    else:
        doc = {"@context": [CTX, {"rules": {"@id": "kg:label", "@container": ["@graph", "@id"]}}],
               "@graph": [{"@id": "bundle", "rules": {"safety": sbs}}]}
    f = tmp_path / "rules.jsonld"
    f.write_text(json.dumps(doc))
    bm = BehaviorMap.from_files([str(SUPPORT / "lab.geojson"), str(f)])
    no_enter = {b.semantic_behavior for b in bm.bas if b.EB_type == "no_enter"}
    assert no_enter == {f"SB_{shape}_Wall", f"SB_{shape}_Pillar"}
    sources = {s for b in bm.bas if b.EB_type == "no_enter" for s in b.source_sas}
    assert sources == {"W_south", "W_north", "P1"}


def test_named_graph_gives_the_same_graph_as_the_default_graph(tmp_path):
    from rdflib.compare import isomorphic

    sbs = _no_enter_sbs("x")
    plain, named = tmp_path / "plain.jsonld", tmp_path / "named.jsonld"
    plain.write_text(json.dumps({"@context": CTX, "@graph": sbs}))
    named.write_text(json.dumps({"@context": CTX, "@graph": [{"@id": "g", "@graph": sbs}]}))
    a, b = io.load_file(plain), io.load_file(named)
    assert len(a) > 20 and isomorphic(a, b)
    assert [c.identifier for c in b.store.contexts()] == [b.identifier]  # nothing left in another graph


def test_node_whose_properties_produce_no_statement_is_refused(tmp_path):
    """The last line of defence (_check_nodes_kept): a node with properties that yields no statement."""
    from rdflib import Graph

    from kgcop.errors import UnreadableInput

    doc = {"@context": CTX, "@graph": [{"@id": "SB_gone", "execute_EB": "EB_stop"}]}
    with pytest.raises(UnreadableInput, match="SB_gone") as exc:
        io._check_nodes_kept(io._make_self_contained(doc, "f.jsonld"), Graph(), "f.jsonld", io.APP)
    assert "produced no statement" in str(exc.value)
