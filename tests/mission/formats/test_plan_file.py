"""The .plan reader and writer: real QGroundControl/MAVSDK files, our own files, bad input."""

from __future__ import annotations

import io
import json
import math

import pytest
from _mavsdk_import import MavsdkImporter
from _mission_box import box_plan, box_scenario

from mission.errors import PlanFileError
from mission.formats.export import build_missions
from mission.formats.plan_file import dumps_plan, items_for_upload, loads_plan, read_plan, write_plan
from mission.formats.waypoints_file import dumps_waypoints, read_waypoints, write_waypoints

GOOD = {
    # file: (items after expanding survey items, firmwareType)
    "MAVSDK-Python__example-mission.plan": (5, 12),
    "MAVSDK__qgroundcontrol_sample.plan": (6, 12),
    "MAVSDK__qgroundcontrol_sample_with_digicam_control.plan": (1, 3),
    "MAVSDK__qgroundcontrol_sample_with_survey.plan": (13, 12),
    "QGC__src_MissionManager_UnitTest_SectionTest.plan": (5, 12),
    "QGC__test_SITL_MAVLink_resources_simple_square.plan": (5, 12),
    "QGC__test_plans_ArduPilotSITL-ArduCopter.plan": (11, 3),
    "QGC__test_plans_PX4SITL-PX4-MultiRotor.plan": (11, 12),
}
BAD = {
    "MAVSDK__qgroundcontrol_sample_with_structured_scan.plan": "StructureScan",
    "MAVSDK__qgroundcontrol_sample_with_survey_missing_items.plan": "no TransectStyleComplexItem.Items",
    "MAVSDK__qgroundcontrol_sample_with_survey_wrong_version.plan": "survey version 9",
    "MAVSDK__qgroundcontrol_sample_without_mission.plan": "no mission section",
    "MAVSDK__qgroundcontrol_sample_wrong_mission_version.plan": "mission version 7",
    "MAVSDK__qgroundcontrol_sample_wrong_overall_version.plan": "plan version 42",
}


@pytest.fixture(scope="module")
def importer():
    imp = MavsdkImporter("ardupilot")
    yield imp
    imp.close()


@pytest.fixture(scope="module")
def box_files():
    return build_missions(box_plan(), box_scenario(), with_plot=False).files


def test_every_fixture_is_classified(shared_dir):
    plans = {p.name for p in (shared_dir / "fixtures" / "plans").glob("*.plan")}
    assert plans == set(GOOD) | set(BAD)


@pytest.mark.parametrize("name", sorted(GOOD))
def test_reads_good_fixtures(shared_dir, name):
    plan = read_plan(shared_dir / "fixtures" / "plans" / name)
    n, fw = GOOD[name]
    assert len(plan.items) == n and plan.firmware_type == fw
    assert [it.seq for it in plan.items] == list(range(n))
    for it in plan.items:
        if it.frame in (0, 3, 6, 10):
            assert -90e7 <= it.x <= 90e7 and -180e7 <= it.y <= 180e7


@pytest.mark.parametrize("name", sorted(BAD))
def test_rejects_bad_fixtures_with_reason(shared_dir, name):
    with pytest.raises(PlanFileError, match=BAD[name]):
        read_plan(shared_dir / "fixtures" / "plans" / name)


def test_reader_agrees_with_mavsdk_on_a_fixture(shared_dir, importer):
    path = shared_dir / "fixtures" / "plans" / "MAVSDK__qgroundcontrol_sample.plan"
    ours = items_for_upload(read_plan(path), "ardupilot")
    theirs, _ = importer.import_plan(path)
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs):
        assert (a.command, a.x, a.y) == (b.command, b.x, b.y)
        assert a.z == pytest.approx(b.z, abs=1e-3)


def _mutate(text: str, fn) -> str:
    doc = json.loads(text)
    fn(doc)
    return json.dumps(doc)


def _set_item(k, key, value):
    def fn(doc):
        doc["mission"]["items"][k][key] = value
    return fn


def _set_param(k, i, value):
    def fn(doc):
        doc["mission"]["items"][k]["params"][i] = value
    return fn


BAD_EDITS = {
    "unknown-command": (_set_item(1, "command", 42), "42 is not a MAVLink MAV_CMD"),
    "latitude-91": (_set_param(0, 4, 91.0), r"latitude must be in \[-90, 90\]"),
    "longitude-200": (_set_param(0, 5, -200.0), r"longitude must be in \[-180, 180\]"),
    "wrong-version": (lambda d: d.__setitem__("version", 2), "plan version 2"),
    "wrong-mission-version": (lambda d: d["mission"].__setitem__("version", 1), "mission version 1"),
    "six-params": (lambda d: d["mission"]["items"][1]["params"].pop(), "7 entries"),
    "text-param": (_set_param(1, 0, "fast"), "must be a number"),
    "unknown-frame": (_set_item(1, "frame", 77), "MAV_FRAME"),
    "home-lat": (lambda d: d["mission"].__setitem__("plannedHomePosition", [-95.0, 8.5, 400.0]), "latitude"),
}


@pytest.mark.parametrize("edit", sorted(BAD_EDITS))
def test_rejects_bad_edits(box_files, edit):
    fn, msg = BAD_EDITS[edit]
    with pytest.raises(PlanFileError, match=msg):
        loads_plan(_mutate(box_files["uav1.plan"], fn), source="edited.plan")


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_rejects_nan_literals(box_files, literal):
    doc = json.loads(box_files["uav1.plan"])
    doc["mission"]["items"][0]["params"][4] = "@@"
    text = json.dumps(doc).replace('"@@"', literal)
    with pytest.raises(PlanFileError, match=literal):
        loads_plan(text, source="nan.plan")


def test_not_json_and_missing_file(tmp_path):
    with pytest.raises(PlanFileError, match="not a valid plan file"):
        loads_plan("{", source="x.plan")
    with pytest.raises(PlanFileError, match="cannot read"):
        read_plan(tmp_path / "missing.plan")


def test_round_trip_of_our_files(box_files):
    plan = loads_plan(box_files["uav2.plan"])
    again = dumps_plan(plan)
    assert json.loads(again) == json.loads(box_files["uav2.plan"])
    buf = io.StringIO()
    write_plan(buf, plan)
    back = read_plan(io.StringIO(buf.getvalue()))
    assert back.items == plan.items and back.home == plan.home and back.fence == plan.fence


@pytest.mark.parametrize("name", ["uav1.plan", "uav3.plan"])
def test_mavsdk_accepts_our_plans(tmp_path, importer, box_files, name):
    path = tmp_path / name
    path.write_text(box_files[name])
    plan = read_plan(path)
    items, fence = importer.import_plan(path)
    # ArduPilot: MAVSDK puts home at seq 0, then our items
    assert len(items) == len(plan.items) + 1
    assert items[0].command == 16 and items[0].x == round(plan.home[0] * 1e7)
    assert [i.command for i in items[1:]] == [i.command for i in plan.items]
    for a, b in zip(plan.items, items[1:]):
        assert (a.frame, a.x, a.y) == (b.frame, b.x, b.y)
        for pa, pb in ((a.param1, b.param1), (a.param2, b.param2), (a.param4, b.param4), (a.z, b.z)):
            assert (math.isnan(pa) and math.isnan(pb)) or pa == pytest.approx(pb, abs=1e-3)
    assert len(fence) == len(plan.fence["polygons"][0]["polygon"]) and fence[0].command == 5001


@pytest.mark.parametrize(("write", "read", "dumps", "kind"), [
    (write_plan, read_plan, dumps_plan, "plan file"),
    (write_waypoints, read_waypoints, dumps_waypoints, "waypoints file"),
], ids=["plan", "waypoints"])
def test_path_or_stream_alike_for_both_formats(tmp_path, box_files, write, read, dumps, kind):
    plan = loads_plan(box_files["uav1.plan"])
    buf = io.StringIO()
    write(buf, plan)
    path = tmp_path / "out.txt"
    write(path, plan)
    assert path.read_text(encoding="utf-8") == buf.getvalue() == dumps(plan)
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]  # atomic: no temporary left
    assert read(path).items == read(io.StringIO(buf.getvalue())).items
    missing = tmp_path / "missing"
    with pytest.raises(PlanFileError, match=f"^{missing}: cannot read the {kind}: "):
        read(missing)
