"""``kgcop simulate --mcap / --live`` (issue 17): the run read back with the ``mcap`` reader, and received from
the live server on loopback as Foxglove receives it (WebSocket subprotocol ``foxglove.sdk.v1``)."""
from __future__ import annotations

import asyncio
import base64
import json
import shutil
import struct
import threading
import time
from pathlib import Path

import jsonschema
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from kgcop import resources
from kgcop.cli import main
from kgcop.sim.foxglove import FoxgloveRecorder
from kgcop.sim.runner import run_scenario
from kgcop.sim.scenario import load_scenario

SCENARIO = """
name: foxglove test
map: paper_lab.geojson
behaviors: [paper_table1.ttl]
behavior_subset: [SB_1, SB_2, SB_3, SB_4, SB_5, SB_8, SB_9, SB_10, SB_11, SB_12]
priority: [NoDamage, CompleteTask, Safety, Progress]
robot: {start: [2.5, 11.25, 0.0], radius: 0.3, limits: [1.0, 1.5], kinematics: unicycle}
goals: [G1]
humans:
  - {id: walker, path: [[9.0, 11.8], [6.0, 11.8]], speed: 0.5, start: 0.0}
obstacles:
  - {id: box, polygon: [[12.0, 10.2], [12.5, 10.2], [12.5, 10.6], [12.0, 10.6]]}
events:
  - at: 1.0
    frame: robot
    duration: 1.5
    add_behavior_area:
      id: hold
      EB_type: stop
      EB_parameter_type: []
      EB_parameter_value: []
      intention_type: NoDamage
      coordinates_x: [-0.6, 0.6, 0.6, -0.6]
      coordinates_y: [-0.6, -0.6, 0.6, 0.6]
      remove_at_every_loop: false
duration: 4.0
dt: 0.1
laser: {range_max: 8.0, beams: 181}
"""

TOPICS = {
    "/kgcop/semantic_map": ("foxglove.SceneUpdate", "protobuf"), "/kgcop/behavior_map": ("foxglove.SceneUpdate", "protobuf"),
    "/kgcop/robot/footprint": ("foxglove.SceneUpdate", "protobuf"), "/tf": ("foxglove.FrameTransform", "protobuf"),
    "/kgcop/robot/pose": ("foxglove.PoseInFrame", "protobuf"), "/kgcop/scan": ("foxglove.LaserScan", "protobuf"),
    "/kgcop/humans": ("foxglove.SceneUpdate", "protobuf"), "/kgcop/command": ("kgcop.Command", "json"),
    "/kgcop/cop": ("kgcop.COP", "json"), "/kgcop/log": ("foxglove.Log", "protobuf"),
}
BASE = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fx")
    data = resources.data_dir()
    shutil.copy(data / "maps" / "paper_lab.geojson", d)
    shutil.copy(data / "behaviors" / "paper_table1.ttl", d)
    (d / "scn.yaml").write_text(SCENARIO, encoding="utf-8")
    return d / "scn.yaml"


def protobuf_class(name: str, data: bytes):
    """The message class of a protobuf schema from its FileDescriptorSet, as Foxglove decodes it."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(data)
    pool, pending = descriptor_pool.DescriptorPool(), list(fds.file)
    while pending:   # add files after their dependencies
        added = {f.name for f in pending}
        ready = [f for f in pending if not set(f.dependency) & added]
        for f in ready:
            pool.Add(f)
        pending = [f for f in pending if f not in ready]
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


@pytest.fixture(scope="module")
def recorded(scenario, tmp_path_factory):
    out = tmp_path_factory.mktemp("mcap") / "run.mcap"
    scn = load_scenario(scenario)
    with FoxgloveRecorder(scn, mcap=out, time_base=BASE) as rec:
        result = run_scenario(scn, progress=False, observer=rec.observer, wall_clock=False)
        rec.finish(result)
    return out, result


def test_mcap_channels_schemas_counts_and_times(recorded):
    path, result = recorded
    n = len(result.records)
    with path.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().library.startswith("foxglove-sdk")
        s = reader.get_summary()
        by_topic = {ch.topic: (ch, s.schemas[ch.schema_id]) for ch in s.channels.values()}
        assert set(by_topic) == set(TOPICS)
        for topic, (name, enc) in TOPICS.items():
            ch, sc = by_topic[topic]
            assert (sc.name, ch.message_encoding) == (name, enc)
            assert sc.encoding == ("protobuf" if enc == "protobuf" else "jsonschema")
        counts = {ch.topic: s.statistics.channel_message_counts[cid] for cid, ch in s.channels.items()}
        for topic in ("/tf", "/kgcop/robot/pose", "/kgcop/command", "/kgcop/cop", "/kgcop/scan", "/kgcop/humans"):
            assert counts[topic] == n, topic           # one per tick (the laser never dropped out)
        # the scene: at the start, when the BAs change (the injected stop area comes and goes), once a second
        assert 4 + 2 <= counts["/kgcop/behavior_map"] <= n
        assert counts["/kgcop/semantic_map"] == counts["/kgcop/behavior_map"] == counts["/kgcop/robot/footprint"]
        # times: simulation time t is logged at BASE + t
        assert s.statistics.message_start_time == BASE
        cmd_times = [m.log_time for _, _, m in reader.iter_messages(topics=["/kgcop/command"])]
        assert cmd_times == [BASE + round(k * 0.1 * 1e9) for k in range(n)]
        assert s.statistics.message_end_time == cmd_times[-1] + 1      # the final log line
        # kgcop's JSON messages conform to the JSON Schema the file carries
        cop_schema = json.loads(by_topic["/kgcop/cop"][1].data)
        cops = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/kgcop/cop"])]
        for c in cops:
            jsonschema.validate(c, cop_schema)
        assert any("Standstill" in c["function_ids"] and c["standstill"] for c in cops)       # the injected stop
        assert any(c["v_limit"] is not None for c in cops)
        driving = [c for c in cops if "AlignDirection" in c["function_ids"]]
        assert driving and all(o["source_ba"] for c in driving for o in c["objectives"])


def test_mcap_scene_labels_bas_and_logs_events(recorded):
    path, result = recorded
    with path.open("rb") as f:
        reader = make_reader(f)
        s = reader.get_summary()
        schemas = {ch.topic: s.schemas[ch.schema_id] for ch in s.channels.values()}
        Scene = protobuf_class("foxglove.SceneUpdate", schemas["/kgcop/behavior_map"].data)
        scenes = [Scene.FromString(m.data) for _, _, m in reader.iter_messages(topics=["/kgcop/behavior_map"])]
        final = {e.id: e for e in scenes[-1].entities}
        assert set(final) == {f"ba/{b.id}" for b in result.behavior_map.bas}
        for b in result.behavior_map.bas:
            e = final[f"ba/{b.id}"]
            assert e.frame_id == "map" and e.triangles and e.lines
            assert e.texts[0].text.startswith(f"{b.semantic_behavior}: {b.EB_type} ({b.intention_type})")
            if b.EB_type == "drive":
                assert e.arrows                          # the drive direction
        assert all(d.type == 1 for sc in scenes for d in sc.deletions)   # each update replaces the scene (All)
        injected = [e for sc in scenes for e in sc.entities if e.texts and e.texts[0].text.startswith("injected: stop")]
        assert injected and "until t=2.5 s" in injected[0].texts[0].text
        Semantic = protobuf_class("foxglove.SceneUpdate", schemas["/kgcop/semantic_map"].data)
        sem = Semantic.FromString(next(m.data for _, _, m in reader.iter_messages(topics=["/kgcop/semantic_map"])))
        ids = {e.id for e in sem.entities}
        assert {"sa/L1", "sa/P_B", "sa/G1", "obstacle/box"} <= ids
        Scan = protobuf_class("foxglove.LaserScan", schemas["/kgcop/scan"].data)
        scan = Scan.FromString(next(m.data for _, _, m in reader.iter_messages(topics=["/kgcop/scan"])))
        assert len(scan.ranges) == 181 and scan.frame_id == "map"
        Log = protobuf_class("foxglove.Log", schemas["/kgcop/log"].data)
        logs = [Log.FromString(m.data).message for _, _, m in reader.iter_messages(topics=["/kgcop/log"])]
        assert any("injected stop area" in x for x in logs)
        assert any("standing still" in x and "stop area" in x for x in logs)
        assert logs[-1].startswith("run ended")
        Humans = protobuf_class("foxglove.SceneUpdate", schemas["/kgcop/humans"].data)
        first = Humans.FromString(next(m.data for _, _, m in reader.iter_messages(topics=["/kgcop/humans"])))
        assert [e.id for e in first.entities] == ["human/walker"] and first.entities[0].cylinders


async def _receive_scene(port: int, deadline: float) -> tuple[str, list[str]]:
    import websockets
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        channels = {}
        while "/kgcop/behavior_map" not in channels:
            msg = json.loads(await asyncio.wait_for(ws.recv(), max(0.1, deadline - time.monotonic())))
            if msg["op"] == "advertise":
                channels.update({c["topic"]: c for c in msg["channels"]})
        ch = channels["/kgcop/behavior_map"]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": ch["id"]}]}))
        while True:
            data = await asyncio.wait_for(ws.recv(), max(0.1, deadline - time.monotonic()))
            if isinstance(data, bytes) and data[0] == 0x01:
                _op, sub, _ts = struct.unpack_from("<BIQ", data)
                assert sub == 7
                Scene = protobuf_class(ch["schemaName"], base64.b64decode(ch["schema"]))
                scene = Scene.FromString(data[13:])
                return ws.subprotocol, [e.id for e in scene.entities]


def test_live_server_on_loopback_sends_the_scene(scenario):
    scn = load_scenario(scenario)
    got: dict[str, object] = {}
    done = threading.Event()
    with FoxgloveRecorder(scn, live=True, port=0, rate=0.0) as rec:
        assert rec.port and rec.port > 0

        def client() -> None:
            try:
                got["value"] = asyncio.run(_receive_scene(rec.port, time.monotonic() + 20))
            except Exception as exc:  # noqa: BLE001 - reported by the assertion below
                got["error"] = exc
            done.set()

        th = threading.Thread(target=client, daemon=True)
        th.start()
        result = run_scenario(scn, progress=False, observer=rec.observer, wall_clock=False)
        rec.finish(result)
        rec.hold(20.0, until=done.is_set, period=0.1)    # late subscribers get the last scene
        th.join(timeout=5)
    assert "error" not in got, got.get("error")
    subprotocol, entity_ids = got["value"]
    assert subprotocol == "foxglove.sdk.v1"
    assert entity_ids and all(e.startswith("ba/") for e in entity_ids)
    assert "ba/SB_2/L1/0" in entity_ids and "ba/SB_2/L1/0" in {f"ba/{b.id}" for b in result.behavior_map.bas}


def test_simulate_cli_writes_mcap_and_serves_on_loopback(scenario, tmp_path, capsys):
    out = tmp_path / "sim"
    rc = main(["simulate", str(scenario), "--out", str(out), "--no-progress", "--mcap", str(out / "run.mcap"),
               "--live", "--port", "0", "--live-rate", "0"])
    assert rc == 0
    stdout = capsys.readouterr().out
    assert "ws://127.0.0.1:" in stdout and "run.mcap" in stdout
    with (out / "run.mcap").open("rb") as f:
        assert make_reader(f).get_summary().statistics.message_count > 0
    assert main(["simulate", str(scenario), "--out", str(out), "--no-progress", "--live", "--port", "70000"]) == 1
    err = capsys.readouterr().err
    assert "port 70000" in err and "Traceback" not in err
