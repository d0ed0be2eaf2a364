"""plan-mission's views of a plan, from the CLI on the built-in scenario: plan.mcap read
back with the mcap library's own readers and every message decoded and checked against its
schema; its scene's counts match model.ply and missions.json; missions.kml and
missions.png are written beside them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import trimesh
from mcap.reader import make_reader

from mission.cli.plan import main as plan_main
from mission.formats.scene import plan_path_topic
from mission.telemetry.plan_log import read_plan_scene
from mission.telemetry.reader import read_flight_log, validate_flight_log


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("views") / "out"
    assert plan_main(["-o", str(out)]) == 0
    return out


def test_plan_mcap_reads_back_with_the_mcap_reader(out):
    with open(out / "plan.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        decoded = [(ch.topic, json.loads(msg.data)) for _, ch, msg in reader.iter_messages()]
    assert topics["/scene"] == "foxglove.SceneUpdate" and topics["/tf"] == "foxglove.FrameTransform"
    assert all(c.message_encoding == "json" for c in summary.channels.values())
    assert all(s.encoding == "jsonschema" for s in summary.schemas.values())
    assert sum(summary.statistics.channel_message_counts.values()) == len(decoded)
    flog = read_flight_log(out / "plan.mcap")
    assert not flog.truncated and validate_flight_log(flog) == []
    assert flog.metadata["plan"]["scenario"] == "small_tower"


def test_the_scene_counts_match_the_model_and_the_missions(out):
    model = trimesh.load(out / "model.ply", process=False)
    report = json.loads((out / "report.json").read_text())
    mj = json.loads((out / "missions.json").read_text())
    msgs = read_plan_scene(out / "plan.mcap")
    (scene,) = [m.message for m in msgs if m.topic == "/scene"]
    ents = {e["id"]: e for e in scene["entities"]}
    tri = ents["model"]["triangles"][0]
    assert len(tri["indices"]) // 3 == len(model.faces) == report["model"]["faces"]
    for d in mj["drones"]:
        for s in d["sorties"]:
            stem = f"uav{d['id']}/s{s['index']}"
            assert len(ents[f"{stem}/path"]["lines"][0]["points"]) == 1 + len(s["waypoints"])
            assert len(ents[f"{stem}/photos"]["arrows"]) == sum(w["photo"] for w in s["waypoints"])
        fixes = [m.message for m in msgs if m.topic == plan_path_topic(d["id"])]
        assert len(fixes) == sum(1 + len(s["waypoints"]) for s in d["sorties"])
        w = d["sorties"][0]["waypoints"][3]
        assert (fixes[4]["latitude"], fixes[4]["longitude"]) == (w["lat_deg"], w["lon_deg"])
    assert "geofence" in ents
    assert {"plan.mcap", "missions.kml"} <= set(report["missions"]["files"])
    assert report["timings_s"]["plan_mcap"] > 0


def test_kml_and_png_are_written(out):
    from fastkml import kml

    k = kml.KML.from_string((out / "missions.kml").read_text(encoding="utf-8"))
    assert k.features[0].name == "small_tower"
    png = (out / "missions.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    w = int.from_bytes(png[16:20], "big")
    assert w >= 1500  # four drone columns
