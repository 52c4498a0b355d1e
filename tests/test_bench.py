"""``kgcop bench``: the command runs end to end and its report has the documented structure.

Only the smallest configuration runs here (one paper scenario cut to a few ticks, the 100-SA warehouse, short
MPC scenes); no timing thresholds are asserted, only structure and finite figures.
"""
from __future__ import annotations

import json
import math

import pytest

from kgcop.cli import main
from kgcop.tools import bench

pytestmark = pytest.mark.slow


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _stats_ok(s) -> bool:
    return s["n"] > 0 and all(_finite(s[k]) for k in ("median", "p95", "max", "mean")) and s["median"] <= s["max"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    d = tmp_path_factory.mktemp("bench")
    out, md = d / "bench.json", d / "bench.md"
    rc = main(["bench", "--quick", "--sizes", "100", "--scenarios", "exp1", "--max-ticks", "30",
               "--out", str(out), "--markdown", str(md), "--no-progress"])
    assert rc == 0
    return json.loads(out.read_text()), md.read_text()


def test_report_header_and_machine(report):
    r, _ = report
    assert r["format"] == bench.FORMAT and r["mode"] == "quick" and r["ok"] is True
    assert r["command"].startswith("kgcop bench --quick --sizes 100 --scenarios exp1 --max-ticks 30")
    m = r["machine"]
    assert m["cpu_model"] and m["logical_cores"] >= 1 and m["python"]
    assert set(m["libraries"]) == set(bench.LIBRARIES) and all(m["libraries"].values())
    assert 0 < m["cpu_share"] <= m["logical_cores"] + 0.5
    assert set(r["sections"]) == set(bench.SECTIONS)


def test_tick_breakdown(report):
    rows = report[0]["sections"]["ticks"]["scenarios"]
    assert [(s["file"], s["solver"]) for s in rows] == [("exp1_pillar_passage.yaml", "ipopt"),
                                                         ("exp1_pillar_passage.yaml", "sqpmethod")]
    for s in rows:
        assert s["ticks_run"] == 30 and s["ticks_measured"] == 30 - s["warmup_ticks"] > 0
        assert set(s["stages"]) == {k for k, _ in bench.STAGES}
        for k in ("behavior_map", "monitor", "cop", "tick"):
            assert _stats_ok(s["stages"][k]), k


def test_scaling(report):
    sec = report[0]["sections"]["scaling"]
    (row,) = sec["sizes"]
    assert row["static_sas"] == 100 and row["behavior_areas"] > 0 and row["validation_conforms"]
    assert row["regenerations_inside_ticks"] == 0 and row["sparql_queries_at_build"] > 0
    for k in ("load_s", "validate_s", "load_validate_s", "build_ms", "regen_ms", "update_ms", "whole_tick_ms"):
        assert _stats_ok(row[k]), k
    assert _finite(row["ratio_regen_over_update"]) and row["ratio_regen_over_update"] > 0
    assert _finite(row["ratio_build_regen_over_update"]) and _finite(row["peak_rss_mib"])
    assert row["whole_tick"]["ticks_measured"] > 0 and "ru_maxrss" in sec["memory_method"]


def test_mpc(report):
    sec = report[0]["sections"]["mpc"]
    assert sec["recorded_cops"] > 0 and [r["solver"] for r in sec["solvers"]] == ["ipopt", "sqpmethod"]
    for r in sec["solvers"]:
        assert _stats_ok(r["default_call_ms"]) and _stats_ok(r["baseline_call_ms"])
        assert _finite(r["ratio_median"]) and _finite(r["ratio_p95"]) and r["ratio_median"] > 0
    assert _finite(sec["ratio_ipopt_over_sqpmethod"])


def test_sparql_engines_agree(report):
    sec = report[0]["sections"]["sparql"]
    assert sec["all_equal"] and [g["graph"] for g in sec["graphs"]] == ["paper lab + Table 1 SBs", "warehouse 100"]
    for g in sec["graphs"]:
        assert g["equal"] and not g["errors"] and g["mismatch_count"] == 0 and g["queries"] > 0
        assert set(g["engines"]) == {"rdflib", "oxrdflib", "pyoxigraph"}
        assert all(_stats_ok(s) for s in g["engines"].values())
        assert all(_finite(v) and v > 0 for v in g["ratios"].values())
        assert {"alg1_continuous", "alg2_sb", "alg2_filter_tree"} <= set(g["per_query"])


def test_targets_and_markdown(report):
    r, md = report
    ids = [t["id"] for t in r["targets"]]
    assert set(ids) == {t.id for t in bench.TARGETS}
    assert all(t["status"] in ("PASS", "MISS", "NOT RUN") for t in r["targets"])
    at_10k = [t for t in r["targets"] if t["id"] in ("warehouse_tick_p95", "update_speedup")]
    assert at_10k and all(t["status"] == "NOT RUN" for t in at_10k)  # only size 100 ran
    assert len(r["misses"]) == sum(t["status"] == "MISS" for t in r["targets"])
    assert md.startswith("Produced by `kgcop bench --quick")
    assert "**(1) Tick breakdown" in md and "**Targets**" in md and "|---|" in md
    assert bench.render_markdown(r) == md and "Targets" in bench.render_text(r)


def test_projection_rewrite_for_oxigraph():
    q = "# SELECT in a comment\nSELECT ?a (COUNT(?b) AS ?n) WHERE { ?x ?p ?b } GROUP BY ?a\n"
    out = bench._project(q, ("x",))
    assert "SELECT ?x ?a" in out and "GROUP BY ?x ?a" in out and "comment" not in out
    assert bench._project("SELECT DISTINCT ?s WHERE { ?s ?p ?o }", ("p",)).startswith("SELECT DISTINCT ?p ?s")


def test_summarize():
    s = bench.summarize([1.0, 2.0, 3.0, float("nan")])
    assert s["n"] == 3 and s["median"] == 2.0 and s["max"] == 3.0 and 2.0 < s["p95"] <= 3.0
    assert bench.summarize([])["median"] is None
