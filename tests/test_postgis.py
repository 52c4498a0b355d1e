"""The shared semantic map on PostGIS (issue 16, parts 2 and 4), against a real, throwaway server.

* the map survives the database exactly (ids, classes, annotations, byte-identical WKB) and the schema holds
  what docs/postgis.md says (GiST index, SRID check, class hierarchy, version);
* the PostGIS evaluator gives the same behavior areas as the in-process path on the paper's map and on a
  10,000-SA warehouse (identical with TSQs built in shapely; within 1e-9 m with TSQs in PostGIS);
* bad input to the database path gets the same clear errors as files; an unreachable database is exit 2
  with the URL, password elided;
* a BA injected by a fleet manager reaches every robot's behavior map within a measured bound, robots see
  each other's footprints, and the per-tick calls never wait on the database, even when it is gone.

No mocks: every test that touches a database uses the ``pg_url`` fixture (tests/_postgres.py). The server
listens on a Unix socket only; test_no_session_came_over_the_network checks that every session was local.
"""
from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import pytest
import shapely
from shapely.geometry import shape

from kgcop.assembly import build_behavior_map, compile_sources
from kgcop.cli import main
from kgcop.runtime import spatial
from kgcop.runtime.behavior_map import BehaviorMap
from kgcop.runtime.compiled import KG
from kgcop.testing import paper_files, paper_knowledge
from kgcop.tools.synthetic import WAREHOUSE_BEHAVIORS_TTL, first_goal_and_start, make_warehouse

MAP, SBS = (str(p) for p in paper_files())
#: the tolerance of the "same behavior areas" comparison when TSQs run in PostGIS (GEOS 3.11 there,
#: shapely's GEOS 3.14 in process): Hausdorff distance per BA, metres
TSQ_TOLERANCE = 1e-9
#: bound asserted on notification latencies (s): generous for a loaded CI machine; the figures measured
#: here are printed and reported in docs/postgis.md (median about 1 ms)
LATENCY_BOUND = 0.5


def _store():
    from kgcop.store.evaluator import PostGISEvaluator
    from kgcop.store.knowledge import compile_with_store
    from kgcop.store.postgis import PostGISMap
    return PostGISMap, PostGISEvaluator, compile_with_store


def _deadline_poll(predicate, timeout: float = 10.0, step=None):
    """Call ``step`` (if any) and ``predicate`` until it holds; the time it took (fails on timeout)."""
    t0 = time.perf_counter()
    while True:
        if step is not None:
            step()
        if predicate():
            return time.perf_counter() - t0
        if time.perf_counter() - t0 > timeout:
            pytest.fail(f"condition not reached within {timeout} s")
        time.sleep(0.0005)


def _same_bas(a, b, tolerance: float = 0.0) -> None:
    """Same BAs: same ids in the same order, same fields, same polygons (byte-identical, or within
    ``tolerance`` m Hausdorff and the same number of vertices)."""
    assert [x.id for x in a] == [x.id for x in b]
    worst = 0.0
    for x, y in zip(a, b):
        dx, dy = x.to_dict(), y.to_dict()
        for k in ("coordinates_x", "coordinates_y"):
            dx.pop(k), dy.pop(k)
        assert dx == dy, x.id
        if tolerance == 0.0:
            assert shapely.to_wkb(x.polygon) == shapely.to_wkb(y.polygon), x.id
        else:
            assert len(x.coordinates_x) == len(y.coordinates_x), x.id
            worst = max(worst, shapely.hausdorff_distance(x.polygon, y.polygon))
    assert worst <= tolerance, worst


@pytest.fixture
def paper_db(pg_url):
    assert main(["map", "push", MAP, "--db", pg_url]) == 0
    return pg_url


# ---------------------------------------------------------------------------------------------- the schema
def test_a_pushed_map_comes_back_exactly(paper_db, capsys):
    PostGISMap, _, compile_with_store = _store()
    files = paper_knowledge()
    with PostGISMap(paper_db) as db:
        stored = compile_with_store([SBS], db)
        assert db.schema_version() == 1
    assert [s.id for s in stored.sas] == [s.id for s in files.sas]
    for a, b in zip(files.sas, stored.sas):
        assert (a.classes, a.displaceable, a.annotations) == (b.classes, b.displaceable, b.annotations), a.id
        assert shapely.to_wkb(a.geometry) == shapely.to_wkb(b.geometry), a.id
    assert set(stored.plans) == set(files.plans)
    # pushing again replaces the map (idempotent), --append keeps what is not pushed
    assert main(["map", "push", MAP, "--db", paper_db]) == 0
    assert "pushed 26 SAs" in capsys.readouterr().out


def test_the_schema_indexes_geometry_and_refuses_other_srids(paper_db):
    import psycopg
    with psycopg.connect(paper_db, autocommit=True) as c:
        indexes = {r[0]: r[1] for r in c.execute("select indexname, indexdef from pg_indexes where schemaname='kgcop'")}
        assert "gist (geom)" in indexes["sa_geom_gist"] and "gin (classes)" in indexes["sa_classes_gin"]
        # the class hierarchy alongside: a user subclass would be here with its superclasses
        supers = dict(c.execute("select iri, superclasses from kgcop.sa_class"))
        assert set(supers[KG + "Destination"]) == {KG + "Destination", KG + "Goal", KG + "SemanticAnnotation"}
        lane = c.execute("select classes, annotations from kgcop.sa where id = 'L1'").fetchone()
        assert KG + "Lane" in lane[0] and lane[1]["direction"] == [1.0, 0.0]
        with pytest.raises(psycopg.errors.CheckViolation):
            c.execute("insert into kgcop.sa (id, classes, displaceable, geom) values "
                      "('x', %s, false, ST_SetSRID('POINT(0 0)'::geometry, 4326))", ([KG + "Wall"],))
        # subclasses included is one array test, served by the GIN index
        n = c.execute("select count(*) from kgcop.sa where classes && %s", ([KG + "Goal"],)).fetchone()[0]
        assert n == 6


def test_a_user_class_of_the_map_reaches_the_sbs_through_the_database(pg_url, tmp_path):
    """``:WoodenWall rdfs:subClassOf kg:Wall`` is declared in the map file only; SBs on walls and on
    WoodenWall itself see it when the map comes from the database."""
    m = tmp_path / "m.ttl"
    m.write_text(textwrap.dedent("""\
        @prefix kg: <https://w3id.org/kgcop#> . @prefix : <https://w3id.org/kgcop/app/> .
        @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> . @prefix geo: <http://www.opengis.net/ont/geosparql#> .
        :WoodenWall rdfs:subClassOf kg:Wall .
        :W1 a :WoodenWall ; geo:hasGeometry [ geo:asWKT "POLYGON((0 0, 4 0, 4 0.2, 0 0.2, 0 0))"^^geo:wktLiteral ] .
        """))
    sbs = tmp_path / "sb.ttl"
    sbs.write_text(textwrap.dedent("""\
        @prefix kg: <https://w3id.org/kgcop#> . @prefix : <https://w3id.org/kgcop/app/> .
        :SB_w kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ; kg:EB_parameter_value () ;
            kg:description_geometry_BA [ kg:transformation_query kg:SQ_BufferArea ; kg:transformation_parameter_value ( 0.5 ) ;
                kg:execute_transformation_on [ kg:SA_type :WoodenWall ; kg:displaceable false ] ] .
        """))
    assert main(["map", "push", str(m), "--db", pg_url]) == 0
    PostGISMap, PostGISEvaluator, compile_with_store = _store()
    with PostGISMap(pg_url) as db:
        k = compile_with_store([str(sbs)], db)
        bm = BehaviorMap(k, evaluator=PostGISEvaluator(db))
        assert [b.id for b in bm.bas] == ["SB_w/W1/0"]
    assert k.vocabulary.closure("https://w3id.org/kgcop/app/WoodenWall") >= {KG + "Wall"}


# ---------------------------------------------------------------------------------- same behavior areas
@pytest.mark.parametrize("tsq", ["shapely", "postgis"])
def test_postgis_gives_the_paper_maps_behavior_areas(paper_db, tsq):
    PostGISMap, PostGISEvaluator, compile_with_store = _store()
    with PostGISMap(paper_db) as db:
        stored = compile_with_store([SBS], db)
        ev = PostGISEvaluator(db, tsq=tsq)
        tol = 0.0 if tsq == "shapely" else TSQ_TOLERANCE
        for goal, pose in (("G1", (2.5, 11.25, 0.0)), ("G2", (14.0, 11.25, 0.0)), ("G6", (8.0, 4.0, 1.0))):
            files = build_behavior_map(paper_knowledge(), goal=goal)
            db_map = build_behavior_map(stored, goal=goal)
            db_map.evaluator = ev
            files.set_robot_pose(*pose)
            db_map.set_robot_pose(*pose)
            _same_bas(files.bas, db_map.bas, tol)
            # a goal change regenerates; the destination is the robot's own (the database knows nothing of it)
            files.set_destination("G3")
            db_map.set_destination("G3")
            _same_bas(files.bas, db_map.bas, tol)
        assert ev.stats["queries"] > 0 and ev.stats["fallbacks"] == 0


def _warehouse_sas(doc, vocabulary):
    """SAs of a synthetic warehouse built straight from its GeoJSON (no RDF): checked against the file
    path on a small warehouse below, then used to push the 10,000-SA one in well under a second."""
    out = []
    for f in doc["features"]:
        p = dict(f["properties"])
        classes = vocabulary.closure(vocabulary.resolve_class(p.pop("SA_type")))
        sa_id = p.pop("id")
        if "direction" in p:
            p["direction"] = spatial.unit_vector(p["direction"])
        out.append(spatial.SA(sa_id, classes, shape(f["geometry"]), vocabulary.displaceable(classes), p))
    return sorted(out, key=lambda s: s.id)


def test_the_warehouse_helper_builds_the_sas_the_files_give(tmp_path):
    doc = make_warehouse(200, seed=3)
    (tmp_path / "w.geojson").write_text(json.dumps(doc))
    files = compile_sources([str(tmp_path / "w.geojson")])
    fast = _warehouse_sas(doc, files.vocabulary)
    assert [(s.id, s.classes, s.annotations, s.geometry.wkb) for s in fast] == \
        [(s.id, s.classes, s.annotations, s.geometry.wkb) for s in files.sas]


@pytest.mark.slow
@pytest.mark.parametrize("tsq", ["shapely", "postgis"])
def test_postgis_gives_the_behavior_areas_of_a_10000_sa_warehouse(pg_url, tmp_path, tsq):
    PostGISMap, PostGISEvaluator, compile_with_store = _store()
    doc = make_warehouse(10_000, seed=0)
    sbs = tmp_path / "wh.ttl"
    sbs.write_text(WAREHOUSE_BEHAVIORS_TTL)
    goal, start = first_goal_and_start(doc)
    with PostGISMap(pg_url) as db:
        vocab = compile_sources([str(sbs)]).vocabulary
        report = db.push(_warehouse_sas(doc, vocab), vocab)
        assert report.written == 10_000
        stored = compile_with_store([str(sbs)], db)
        assert len(stored.sas) == 10_000
        in_process = build_behavior_map(stored, goal=goal)
        in_postgis = build_behavior_map(stored, goal=goal)
        ev = PostGISEvaluator(db, tsq=tsq)
        in_postgis.evaluator = ev
        for bm in (in_process, in_postgis):
            bm.set_robot_pose(*start)
        t0 = time.perf_counter()
        a = in_process.generate()
        t1 = time.perf_counter()
        b = in_postgis.generate()
        t2 = time.perf_counter()
        assert len(a) > 10_000
        _same_bas(a, b, 0.0 if tsq == "shapely" else TSQ_TOLERANCE)
        print(f"\n10,000 SAs, tsq={tsq}: regeneration in process {1e3 * (t1 - t0):.0f} ms, through PostGIS "
              f"{1e3 * (t2 - t1):.0f} ms ({ev.stats['queries']} queries, {1e3 * ev.stats['seconds']:.0f} ms in the "
              f"database); push {report.seconds:.2f} s")
        assert ev.stats["fallbacks"] == 0


# ------------------------------------------------------------------------------------------------ the CLI
def test_behavior_map_from_the_database_equals_the_files(paper_db, tmp_path, capsys):
    common = ["--behaviors", SBS, "--robot", "2.5,11.25,0", "--goal", "G1"]
    assert main(["behavior-map", "--map", MAP, *common, "--out", str(tmp_path / "f.geojson")]) == 0
    assert main(["behavior-map", "--db", paper_db, *common, "--out", str(tmp_path / "d.geojson")]) == 0
    f, d = (json.loads((tmp_path / n).read_text()) for n in ("f.geojson", "d.geojson"))
    assert f["features"] == d["features"] and len(f["features"]) == 23
    assert "postgresql://" in d["name"]


def test_a_geographic_map_keeps_its_frame_in_the_database(pg_url, tmp_path, capsys):
    """A GeoJSON map layer in longitude/latitude is pushed in the local frame of --origin; the database keeps
    that frame, and behavior-map --db writes the same behavior map, crs member included, as from the file."""
    ring = [[8.4037, 49.0069], [8.4040, 49.0069], [8.4040, 49.0071], [8.4037, 49.0071], [8.4037, 49.0069]]
    deg = tmp_path / "deg.geojson"
    deg.write_text(json.dumps({"type": "FeatureCollection", "crs": "urn:ogc:def:crs:OGC:1.3:CRS84", "features": [
        {"type": "Feature", "properties": {"id": "L1", "SA_type": "Lane", "direction": [1, 0]},
         "geometry": {"type": "Polygon", "coordinates": [ring]}}]}))
    sbs = tmp_path / "drive.ttl"
    sbs.write_text("""@prefix kg: <https://w3id.org/kgcop#> . @prefix : <https://w3id.org/kgcop/app/> .
:SA_lane a kg:SemanticAnnotation ; kg:SA_type kg:Lane ; kg:displaceable false .
:SB_drive kg:execute_EB kg:EB_drive ; kg:intention_type kg:Progress ;
    kg:EB_parameter_value ( "0.5 m/s" "30 deg/s" "toward_destination" ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ; kg:execute_transformation_on :SA_lane ] .
""")
    assert main(["map", "push", str(deg), "--db", pg_url]) == 2          # degrees without an origin: refused
    assert "longitude and latitude in degrees" in capsys.readouterr().err
    assert main(["map", "push", str(deg), "--db", pg_url, "--origin", "49.0069,8.4037"]) == 0
    common = ["--behaviors", str(sbs), "--out"]
    assert main(["behavior-map", "--map", str(deg), "--origin", "49.0069,8.4037", *common,
                 str(tmp_path / "f.geojson")]) == 0
    assert main(["behavior-map", "--db", pg_url, *common, str(tmp_path / "d.geojson")]) == 0
    f, d = (json.loads((tmp_path / n).read_text()) for n in ("f.geojson", "d.geojson"))
    assert f["features"] == d["features"] and len(f["features"]) == 1
    assert f["crs"] == d["crs"] and d["frame"].startswith("kgcop local frame: metres east/north of 49.0069")
    capsys.readouterr()
    # --origin belongs to the push; appending a map in another frame is refused
    assert main(["behavior-map", "--db", pg_url, "--origin", "49.0069,8.4037", *common,
                 str(tmp_path / "x.geojson")]) == 1
    assert "give --origin to kgcop map push" in capsys.readouterr().err
    plain = tmp_path / "plain.geojson"
    plain.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"id": "L2", "SA_type": "Lane"},
         "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [5, 0], [5, 2], [0, 2], [0, 0]]]}}]}))
    assert main(["map", "push", str(plain), "--db", pg_url, "--append"]) == 1
    assert "kgcop's local map frame (no CRS)" in capsys.readouterr().err
    assert main(["map", "push", str(plain), "--db", pg_url]) == 0       # replacing the map: its frame too
    assert main(["behavior-map", "--db", pg_url, *common, str(tmp_path / "p.geojson")]) == 0
    assert "crs" not in json.loads((tmp_path / "p.geojson").read_text())


def test_bad_input_to_the_database_path_gets_the_errors_of_files(pg_url, tmp_path, capsys):
    bad = tmp_path / "bad.geojson"
    bad.write_text('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"id": "W1", '
                   '"SA_type": "Wall"}, "geometry": {"type": "Polygon", "coordinates": [[[0,0],[1,1],[1,0],[0,1],[0,0]]]}}]}')
    assert main(["behavior-map", "--map", str(bad), "--behaviors", SBS, "--out", str(tmp_path / "x.geojson")]) == 1
    file_error = capsys.readouterr().err.strip().splitlines()[0].split(": ", 1)[1]
    assert main(["map", "push", str(bad), "--db", pg_url]) == 1
    push_error = capsys.readouterr().err.strip().splitlines()[0].split(": ", 1)[1]
    assert push_error == file_error and "W1" in push_error
    # a database without a map: exit 2, what to do
    assert main(["behavior-map", "--db", pg_url, "--behaviors", SBS, "--out", str(tmp_path / "x.geojson")]) == 2
    err = capsys.readouterr().err
    assert "holds no kgcop map" in err and "kgcop map push" in err and "Traceback" not in err
    # a bad row written into the database by another tool: named by table and SA id, like a file's
    assert main(["map", "push", MAP, "--db", pg_url]) == 0
    import psycopg
    with psycopg.connect(pg_url, autocommit=True) as c:
        c.execute("insert into kgcop.sa (id, classes, displaceable, geom) values ('bowtie', %s, false, "
                  "'POLYGON((0 0, 1 1, 1 0, 0 1, 0 0))'::geometry)", ([KG + "Wall"],))
    assert main(["behavior-map", "--db", pg_url, "--behaviors", SBS, "--out", str(tmp_path / "x.geojson")]) == 1
    err = capsys.readouterr().err
    assert "(kgcop.sa)" in err and "node bowtie" in err and "not valid" in err and "Traceback" not in err
    with psycopg.connect(pg_url, autocommit=True) as c:   # a wall drawn as a line: refused as in a file
        c.execute("update kgcop.sa set geom = 'LINESTRING(0 0, 1 0)' where id = 'bowtie'")
    line = tmp_path / "line.geojson"
    line.write_text('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"id": "bowtie", '
                    '"SA_type": "Wall"}, "geometry": {"type": "LineString", "coordinates": [[0,0],[1,0]]}}]}')
    assert main(["behavior-map", "--map", str(line), "--behaviors", SBS, "--out", str(tmp_path / "x.geojson")]) == 1
    file_error = capsys.readouterr().err.strip().splitlines()[0].split("node bowtie: ", 1)[1]
    assert main(["behavior-map", "--db", pg_url, "--behaviors", SBS, "--out", str(tmp_path / "x.geojson")]) == 1
    db_error = capsys.readouterr().err.strip().splitlines()[0]
    assert "(kgcop.sa)" in db_error and db_error.split("node bowtie: ", 1)[1] == file_error
    with psycopg.connect(pg_url, autocommit=True) as c:   # a goal drawn as a point, for SB_1's EqualArea
        c.execute("delete from kgcop.sa where id = 'bowtie'")
        c.execute("update kgcop.sa set geom = 'POINT(3 11)' where id = 'G1'")
    assert main(["behavior-map", "--db", pg_url, "--behaviors", SBS, "--out", str(tmp_path / "x.geojson")]) == 1
    assert "SB_1 executes kg:SQ_EqualArea on G1, drawn as a Point, which has no area" in capsys.readouterr().err
    with psycopg.connect(pg_url, autocommit=True) as c:
        c.execute("insert into kgcop.sa (id, classes, displaceable, geom) values ('bowtie', '{Wall}', false, "
                  "'POINT(0 0)')")
    assert main(["behavior-map", "--db", pg_url, "--behaviors", SBS, "--out", str(tmp_path / "x.geojson")]) == 1
    assert "class Wall is not a semantic annotation class" in capsys.readouterr().err
    with psycopg.connect(pg_url, autocommit=True) as c:
        c.execute("update kgcop.meta set value = '99' where key = 'schema_version'")
    assert main(["map", "info", "--db", pg_url]) == 2
    assert "schema version 99" in capsys.readouterr().err


def test_an_unreachable_database_is_exit_2_with_the_password_elided(tmp_path, capsys):
    """Loopback only: port 1 on 127.0.0.1 refuses at once; no test traffic leaves the machine."""
    url = "postgresql://kg:s3cr3t-pw@127.0.0.1:1/site"
    for argv in (["map", "push", MAP, "--db", url], ["map", "info", "--db", url],
                 ["behavior-map", "--db", url, "--behaviors", SBS, "--out", str(tmp_path / "x.geojson")]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "postgresql://kg:***@127.0.0.1:1/site" in err and "cannot connect" in err, err
        assert "s3cr3t" not in err and "Traceback" not in err
    assert main(["map", "info", "--db", "postgresql://kg@127.0.0.1:1/x?password=s3cr3t-pw&sslmode=disable"]) == 2
    err = capsys.readouterr().err
    assert "password=***" in err and "s3cr3t" not in err
    assert main(["map", "info", "--db", "postgresql://kg:s3cr3t-pw@[bad/site"]) == 2    # malformed: not even tried
    err = capsys.readouterr().err
    assert "not a usable database URL" in err and "s3cr3t" not in err and "kg:***@" in err
    from kgcop.store.db import redact
    assert redact("host=db password='a b' dbname=x") == "host=db password=*** dbname=x"


def test_inject_checks_the_ba_like_a_scenario_does(paper_db, tmp_path, capsys):
    ba = {"EB_type": "stop", "EB_parameter_type": [], "EB_parameter_value": [], "intention_type": "Safety",
          "coordinates_x": [1, 2, 2, 1], "coordinates_y": [1, 1, 2, 2], "lifetime": 5}
    f = tmp_path / "ba.json"
    for change, node, exit_code in (({"EB_type": "halt"}, "EB_type", 1),
                                    ({"coordinates_x": [1, 2, 1, 2]}, "coordinates_x", 1),
                                    ({"lifetime": -1}, "lifetime", 1)):
        f.write_text(json.dumps({**ba, **change}))
        assert main(["map", "inject", "--db", paper_db, str(f)]) == exit_code
        err = capsys.readouterr().err
        assert str(f) in err and f"node {node}" in err and "Traceback" not in err, err
    f.write_text('{"EB_type": "stop", "EB_type": "avoid"}')
    assert main(["map", "inject", "--db", paper_db, str(f)]) == 2
    assert "appears twice" in capsys.readouterr().err
    f.write_text(json.dumps([ba, {**ba, "id": "door", "EB_type": "no_enter", "intention_type": "NoDamage"}]))
    assert main(["map", "inject", "--db", paper_db, str(f)]) == 0
    assert main(["map", "info", "--db", paper_db]) == 0
    out = capsys.readouterr().out
    assert "BA ba_1: stop" in out and "BA door: no_enter" in out
    assert main(["map", "remove", "--db", paper_db, "door"]) == 0
    assert main(["map", "remove", "--db", paper_db, "door"]) == 1
    # the bundled example (README, docs/postgis.md): a slow zone on lane L1 for 120 s
    bundled = Path(MAP).parents[1] / "behavior_areas" / "wet_floor.json"
    assert main(["map", "inject", "--db", paper_db, str(bundled)]) == 0
    assert "injected wet_floor for 120 s" in capsys.readouterr().out


# ------------------------------------------------------------------------------------------- fleets
def _robot_maps(url, n, poses):
    from kgcop.store.sync import SharedMap
    PostGISMap, _, compile_with_store = _store()
    with PostGISMap(url) as db:
        stored = compile_with_store([SBS], db)
    out = []
    for i in range(n):
        bm = build_behavior_map(stored, goal="G1")
        bm.set_robot_pose(*poses[i])
        out.append((bm, SharedMap(url, bm, robot_id=f"r{i + 1}").start(now=0.0)))
    return out


@pytest.mark.slow
def test_an_injected_ba_reaches_every_robot_within_the_bound(paper_db):
    """Three robots on one map, each its own behavior map and connections; a fleet manager injects 20 BAs
    (with lifetimes) through the database; every one reaches all three maps within the bound; expired and
    removed BAs leave them."""
    PostGISMap, _, _ = _store()
    robots = _robot_maps(paper_db, 3, [(2.5, 11.25, 0.0), (8.0, 11.25, 0.0), (14.0, 11.25, 0.0)])
    manager = PostGISMap(paper_db, origin="fleet-manager")
    ba = {"EB_type": "avoid", "EB_parameter_type": ["translational speed limit", "rotational speed limit"],
          "EB_parameter_value": [0.2, 0.5], "intention_type": "Safety",
          "coordinates_x": [5, 6, 6, 5], "coordinates_y": [10, 10, 12, 12]}
    area = shapely.Polygon(zip(ba["coordinates_x"], ba["coordinates_y"]))
    latencies = []
    try:
        for k in range(20):
            t0 = time.perf_counter()
            manager.inject(ba, area, lifetime=0.3 if k == 19 else None, ba_id=f"b{k}")

            def step():
                for bm, shared in robots:
                    shared.poll(time.perf_counter())
            _deadline_poll(lambda k=k: all(f"store/b{k}" in bm.injected_ids for bm, _ in robots), step=step)
            latencies.append(time.perf_counter() - t0)
        worst = max(latencies)
        print(f"\ninject -> in all 3 behavior maps: median {1e3 * statistics.median(latencies):.1f} ms, "
              f"max {1e3 * worst:.1f} ms (commit included)")
        assert worst < LATENCY_BOUND
        # the BA is in each map as the paper's structure says, with its lifetime
        for bm, _ in robots:
            got = next(b for b in bm.bas if b.id == "store/b0")
            assert (got.EB_type, got.EB_parameter_value, got.expires_at) == ("avoid", (0.2, 0.5), None)
        # b19 lives 0.3 s on each robot's clock
        _deadline_poll(lambda: all("store/b19" not in {x.id for x in bm.tick(time.perf_counter())}
                                   for bm, _ in robots), timeout=5.0)
        assert manager.remove_ba("b0")
        _deadline_poll(lambda: all("store/b0" not in bm.injected_ids for bm, _ in robots), step=step)
        for _, shared in robots:
            assert shared.stats.rejected == []
            assert max(shared.stats.apply_latency) < LATENCY_BOUND
    finally:
        manager.close()
        for _, shared in robots:
            shared.close()


def test_robots_see_each_other_and_leave_no_rows_behind(paper_db):
    robots = _robot_maps(paper_db, 2, [(2.5, 11.25, 0.0), (14.0, 11.25, 0.0)])
    (a, sa), (b, sb) = robots
    try:
        for x in (2.5, 3.0, 3.5):
            a.set_robot_pose(x, 11.25, 0.0)
            sa.publish()
            _deadline_poll(lambda x=x: "r1/robot" in b.store and
                           abs(b.store.get("r1/robot").geometry.centroid.x - x) < 1e-9, step=lambda: sb.poll())
        other = b.store.get("r1/robot")
        assert other.displaceable and KG + "OtherRobot" in other.classes and KG + "Robot" not in other.classes
        assert b.robot_id == "robot"        # its own robot is still the one the SBs on kg:Robot mean
        assert other.annotations["theta"] == 0.0
        # a detected human is shared too (a Human SA of r1), laser points are not
        a.add_displaceable("human_1", "Human", shapely.Point(6, 11).buffer(0.3))
        a.add_displaceable("unclassified_laserpoints", "UnclassifiedLaserpoint", shapely.LineString([(9, 9), (9, 10)]))
        sa.publish()
        _deadline_poll(lambda: "r1/human_1" in b.store, step=lambda: sb.poll())
        assert "r1/unclassified_laserpoints" not in b.store
        assert any(x.source_sas == ("r1/human_1",) for x in b.bas)   # SB11/SB12 made areas around r1's human
        a.remove_displaceable("human_1")
        sa.publish()
        _deadline_poll(lambda: "r1/human_1" not in b.store, step=lambda: sb.poll())
        sa.close()
        _deadline_poll(lambda: "r1/robot" not in b.store, step=lambda: sb.poll())
    finally:
        sa.close()
        sb.close()
    import psycopg
    with psycopg.connect(paper_db) as c:
        assert c.execute("select count(*) from kgcop.sa where owner is not null").fetchone()[0] == 0


def test_a_map_pushed_again_reaches_the_robots(paper_db, tmp_path):
    """A fleet manager pushes a changed map (a pillar moved, a functional area gone) while two robots run:
    both regenerate (static FSQs in PostGIS again) and hold the behavior areas of the new map files."""
    doc = json.loads(Path(MAP).read_text())
    doc["features"] = [f for f in doc["features"] if f["properties"]["id"] != "FA_bench"]
    pillar = next(f for f in doc["features"] if f["properties"]["id"] == "P2")
    pillar["geometry"]["coordinates"] = [[[x + 0.5, y] for x, y in ring] for ring in pillar["geometry"]["coordinates"]]
    changed = tmp_path / "changed.geojson"
    changed.write_text(json.dumps(doc))
    poses = [(2.5, 11.25, 0.0), (14.0, 11.25, 0.0)]
    robots = _robot_maps(paper_db, 2, poses)
    try:
        for bm, _ in robots:
            assert bm.bas                                        # generated from the first map
        before = [bm.stats["regenerations"] for bm, _ in robots]
        assert main(["map", "push", str(changed), "--db", paper_db]) == 0
        moved = shape(pillar["geometry"])

        def arrived():
            return all("FA_bench" not in bm.store and bm.store.get("P2").geometry.equals(moved) for bm, _ in robots)
        _deadline_poll(arrived, step=lambda: [shared.poll() for _, shared in robots])
        reference = compile_sources([str(changed), SBS])
        for (bm, shared), pose, n in zip(robots, poses, before):
            expected = build_behavior_map(reference, goal="G1")
            expected.set_robot_pose(*pose)
            _same_bas(expected.bas, bm.bas)
            assert bm.stats["regenerations"] == n + 1       # one regeneration for the whole push
            assert shared.evaluator.stats["regenerations"] >= 2
    finally:
        for _, shared in robots:
            shared.close()


@pytest.mark.slow
def test_two_control_loops_share_one_map(paper_db):
    """Two closed control loops (MPC and all) on one database: each tick polls, ticks and publishes; each
    robot's behavior map holds the other robot where it is, and a BA injected meanwhile reaches both."""
    import numpy as np

    from kgcop.assembly import RobotDescription, assemble
    from kgcop.runtime.state import Perception, RobotState
    from kgcop.store.sync import SharedMap
    PostGISMap, _, compile_with_store = _store()
    with PostGISMap(paper_db) as db:
        stored = compile_with_store([SBS], db)
    robot = RobotDescription(radius=0.3, v_max=1.0, omega_max=1.5, dt=0.1)
    loops = [assemble(stored, robot, goal="G1", wall_clock=False) for _ in range(2)]
    shared = [SharedMap(paper_db, lp.behavior_map, robot_id=f"r{i + 1}").start(now=0.0) for i, lp in enumerate(loops)]
    poses = [[2.5, 11.25, 0.0], [5.0, 11.25, 0.0]]
    manager = PostGISMap(paper_db, origin="fleet-manager")
    try:
        for k in range(30):
            t = k * 0.1
            for i, (lp, sm) in enumerate(zip(loops, shared)):
                sm.poll(t)
                x, y, th = poses[i]
                cmd, _ = lp.tick(RobotState(x=x, y=y, theta=th, stamp=t), Perception(stamp=t, scan=np.empty((0, 2))), t)
                poses[i] = [x + cmd.v * 0.1 * np.cos(th), y + cmd.v * 0.1 * np.sin(th), th + cmd.omega * 0.1]
                sm.publish()
            if k == 10:
                ba = {"EB_type": "stop", "EB_parameter_type": [], "EB_parameter_value": [], "intention_type": "Safety",
                      "coordinates_x": [20, 21, 21, 20], "coordinates_y": [1, 1, 2, 2]}
                manager.inject(ba, shapely.box(20, 1, 21, 2), lifetime=60.0, ba_id="halt")
        for sm in shared:
            sm.writer.flush()
        for i, (lp, sm) in enumerate(zip(loops, shared)):
            other = 1 - i
            there = loops[other].behavior_map.store.get("robot").geometry   # where the other one is now

            def seen(lp=lp, other=other, there=there):
                store = lp.behavior_map.store
                return f"r{other + 1}/robot" in store and "store/halt" in lp.behavior_map.injected_ids and \
                    shapely.equals_exact(store.get(f"r{other + 1}/robot").geometry, there, 1e-12)
            _deadline_poll(seen, step=lambda sm=sm: sm.poll(3.0))
        assert poses[0][0] > 3.0          # they drove
        for sm in shared:
            r = sm.report()
            assert r["writer"]["errors"] == 0 and r["rejected"] == []
            assert r["poll_ms"]["max"] < 50 and r["publish_ms"]["max"] < 50
    finally:
        manager.close()
        for sm in shared:
            sm.close()


def test_the_tick_never_waits_on_a_database_that_is_gone(pg_cluster):
    """A server of its own, killed in the middle: poll() and publish() stay non-blocking, the writer counts
    errors, and a regeneration (goal change) falls back to in-process evaluation with the same result."""
    from kgcop.store.cluster import LocalCluster
    from kgcop.store.evaluator import StoreWarning
    with LocalCluster(pg_cluster.bindir) as cluster:
        url = cluster.create_database("gone")
        assert main(["map", "push", MAP, "--db", url]) == 0
        (bm, shared), = _robot_maps(url, 1, [(2.5, 11.25, 0.0)])
        try:
            assert bm.bas
            assert shared.evaluator.stats["queries"] > 0
            cluster.proc.kill()
            cluster.proc.wait(10)
            times = []
            for k in range(50):
                t0 = time.perf_counter()
                shared.poll(k * 0.1)
                bm.set_robot_pose(2.5 + 0.01 * k, 11.25, 0.0)
                shared.publish()
                times.append(time.perf_counter() - t0)
            assert max(times) < 0.05, max(times)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                bm.set_destination("G2")
                after = bm.bas
            assert any(issubclass(w.category, StoreWarning) for w in caught)
            assert shared.evaluator.stats["fallbacks"] == 1
            reference = build_behavior_map(paper_knowledge(), goal="G2")
            reference.set_robot_pose(2.5 + 0.49, 11.25, 0.0)
            _same_bas(reference.bas, after)
            _deadline_poll(lambda: shared.writer.stats["errors"] > 0, timeout=5.0)
        finally:
            report = shared.close()
        assert report["rejected"]   # its rows could not be removed: said, not raised


@pytest.mark.slow
def test_simulate_reads_the_map_from_the_database(paper_db, tmp_path, capsys):
    """A scenario with store: drives exactly as the same scenario with the map file (wall clock off)."""
    from kgcop.sim.runner import run_scenario
    from kgcop.sim.scenario import load_scenario
    scenarios = Path(MAP).parents[1] / "scenarios"
    text = (scenarios / "exp3_goal_change.yaml").read_text().replace("duration: 90.0", "duration: 4.0")
    text = text.replace("../maps/", "maps/").replace("../behaviors/", "behaviors/").replace("expect:", "#expect:")
    for d in ("maps", "behaviors"):      # the scenario's files inside its folder (the path policy)
        (tmp_path / d).mkdir()
    (tmp_path / "maps" / "paper_lab.geojson").write_text(Path(MAP).read_text())
    (tmp_path / "behaviors" / "paper_table1.ttl").write_text(Path(SBS).read_text())
    files = tmp_path / "files.yaml"
    files.write_text(text)
    stored = tmp_path / "stored.yaml"
    stored.write_text(text.replace("map: maps/paper_lab.geojson", f"store: {{url: '{paper_db}', robot_id: sim1}}"))
    a = run_scenario(load_scenario(files), wall_clock=False, progress=False)
    b = run_scenario(load_scenario(stored), wall_clock=False, progress=False)
    assert [(r.x, r.y, r.v, r.omega) for r in a.records] == [(r.x, r.y, r.v, r.omega) for r in b.records]
    assert b.summary["store"]["robot_id"] == "sim1" and b.summary["store"]["writer"]["transactions"] > 0
    assert "store" not in a.summary
    # the CLI: --db on the file scenario gives the same run
    assert main(["simulate", str(files), "--db", paper_db, "--robot-id", "sim2", "--out", str(tmp_path / "run"),
                 "--no-progress"]) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["store"]["robot_id"] == "sim2" and "password" not in json.dumps(summary)
    # both map and store: refused, naming the key
    both = tmp_path / "both.yaml"
    both.write_text(text.replace("map: maps/paper_lab.geojson", f"map: maps/paper_lab.geojson\nstore: {{url: '{paper_db}'}}"))
    assert main(["simulate", str(both), "--out", str(tmp_path / "r2"), "--no-progress"]) == 1
    assert "either 'map'" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------- isolation
def test_kgcop_never_imports_the_driver_without_a_database():
    code = textwrap.dedent("""
        import sys, importlib, pkgutil
        import kgcop, kgcop.runtime, kgcop.assembly, kgcop.sim.runner, kgcop.cli, kgcop.cli.map, kgcop.store
        import kgcop.cli.behavior_map, kgcop.cli.simulate
        for m in pkgutil.iter_modules(kgcop.runtime.__path__, "kgcop.runtime."):
            importlib.import_module(m.name)
        print(",".join(sorted(m for m in sys.modules if m.split(".")[0] == "psycopg")))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_no_session_came_over_the_network(pg_cluster, paper_db):
    """The server listens on a Unix socket only, so every session of the tests is local."""
    import psycopg
    with psycopg.connect(paper_db, autocommit=True) as c:
        listen = c.execute("show listen_addresses").fetchone()[0]
        remote = c.execute("select count(*) from pg_stat_activity where client_addr is not null").fetchone()[0]
    assert listen == "" and remote == 0


@pytest.mark.slow
def test_ten_robots_on_one_shared_map_see_each_other_and_never_touch(paper_db, tmp_path):
    """A fleet of 10 on the paper's lab, the map and every robot's footprint shared through PostGIS: each
    robot's behavior map holds the other nine as kg:OtherRobot SAs (from the database, not from its
    perception), and the fleet runs without a robot-robot contact."""
    import textwrap

    from kgcop.resources import data_dir
    from kgcop.sim.runner import run_fleet
    from kgcop.sim.scenario import load_scenario
    shutil.copy(data_dir() / "behaviors" / "paper_table1.ttl", tmp_path)
    shutil.copy(data_dir() / "behaviors" / "fleet.ttl", tmp_path)
    starts = [(x, y) for y in (11.25, 1.75) for x in (3.0, 5.0, 7.0, 9.0, 11.0)]
    robots = "".join(f"  - {{id: r{k}, start: [{x}, {y}, {0.0 if y > 5 else 3.14159}], radius: 0.3, "
                     f"limits: [0.6, 1.5], goals: [{'G1' if y > 5 else 'G6'}]}}\n"
                     for k, (x, y) in enumerate(starts))
    p = tmp_path / "fleet.yaml"
    p.write_text(textwrap.dedent(f"""\
        name: ten robots
        store: {{url: "{paper_db}"}}
        behaviors: [paper_table1.ttl, fleet.ttl]
        priority: [NoDamage, CompleteTask, Safety, Progress]
        duration: 3.0
        dt: 0.1
        laser: {{range_max: 6.0, beams: 91}}
        robots:
        """) + robots)
    scn = load_scenario(p)
    seen: dict[str, int] = {}

    def observe(steps):
        for rid, step in steps.items():
            others = [s.id for s in step.loop.behavior_map.store if KG + "OtherRobot" in s.classes]
            seen[rid] = max(seen.get(rid, 0), len(others))

    res = run_fleet(scn, progress=False, wall_clock=False, observer=observe)
    assert len(res.runs) == 10
    assert all(n == 9 for n in seen.values()), seen          # everybody saw the other nine through the map
    assert res.summary["robot_contacts"]["ticks"] == 0
    assert all(r.summary["store"]["writer"]["errors"] == 0 for r in res.runs.values())
