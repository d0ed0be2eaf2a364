"""export_missions end to end on a hand-built plan: files, missions.json, golden .plan
files, MAVSDK's importers, dialects, and nothing written when an operator stop fires.

Regenerate the golden files after an intended format change with
``COLONY_UPDATE_GOLDEN=1 pytest tests/mission/test_export.py -k golden``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np
import pytest
from _mavsdk_import import MavsdkImporter
from _mission_box import BOX_EXTENTS, box_plan, box_scenario, with_mission

from mission.config.vehicle_profile import VehicleProfile
from mission.errors import CheckError, MissionError
from mission.formats.export import export_missions
from mission.formats.plan_file import read_plan
from mission.formats.waypoints_file import read_waypoints

BOX_TOP_M = BOX_EXTENTS[2]

GOLDEN_CASES = {
    "ardupilot": ("uav1.plan", "uav2.plan", "uav3.plan", "uav4.plan"),
    "px4": ("uav1.plan",),
}


def small_plan():
    return box_plan(n_ring=4, levels=(10.0,), roof=True)


@pytest.fixture(scope="module")
def importer():
    imp = MavsdkImporter("ardupilot")
    yield imp
    imp.close()


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    summary = export_missions(box_plan(), box_scenario(), out)
    return out, summary, json.loads((out / "missions.json").read_text())


def test_files_and_summary(exported):
    out, summary, doc = exported
    names = {p.name for p in out.iterdir()}
    expected = {f"uav{i}.{ext}" for i in range(1, 5) for ext in ("plan", "waypoints")} | {"missions.json", "missions.png"}
    assert names == expected and set(summary["files"]) == expected
    assert (out / "missions.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    n_vp = len(box_plan().leader_points_m)
    assert summary["photos_per_drone"] == [n_vp] * 4
    assert summary["n_sorties"] == 1 and summary["min_clearance_m"] > 2.0
    # take-off, transit and return keep the margin; the only legs under it are the
    # straight ring -> roof leg over the box's top edge (an inspection leg: the planner's
    # to route, this hand-made plan has no detours)
    by_phase = summary["clearance_violations_by_phase"]
    assert by_phase["approach"] == by_phase["return"] == 0
    doc = json.loads((out / "missions.json").read_text())
    for v in doc["checks"]["clearance"]["violations"]:
        assert v["phase"] == "inspection" and v["at"][2] > BOX_TOP_M and not v["cuts_structure"]


def test_missions_json_shape(exported):
    out, _, doc = exported
    assert doc["version"] == 2 and doc["scenario"] == "box" and doc["autopilot"] == "ardupilot"
    assert set(doc["origin"]) == {"lat_deg", "lon_deg", "alt_amsl_m", "heading_deg"}
    assert doc["home"]["source"] == "default beside the model"
    assert len(doc["drones"]) == 4
    keys = {"x", "y", "z", "lat_deg", "lon_deg", "rel_alt_m", "heading_deg", "gimbal_pitch_deg", "gimbal_yaw_deg",
            "speed_m_s", "photo", "viewpoint", "kind", "plan_seq"}
    for d in doc["drones"]:
        assert set(d["launch"]) >= {"x", "y", "z", "lat_deg", "lon_deg", "alt_amsl_m"}
        (s,) = d["sorties"]
        assert s["index"] == 1 and s["plan_file"] == f"uav{d['id']}.plan" and s["waypoints_file"] == f"uav{d['id']}.waypoints"
        assert s["flight_time_s"] > 0 and s["distance_m"] > 0
        kinds = [w["kind"] for w in s["waypoints"]]
        assert kinds[0] == "takeoff" and kinds[-1] == "land" and kinds.count("inspect") == 17
        for w in s["waypoints"]:
            assert keys <= set(w)
            assert w["photo"] == (w["kind"] == "inspect") and (w["viewpoint"] is None) == (w["kind"] != "inspect")
    for name in ("clearance", "separation", "altitude", "geofence", "endurance", "sync"):
        assert "pass" in doc["checks"][name]


def test_plan_seq_points_at_the_nav_item(exported):
    out, _, doc = exported
    for d in doc["drones"]:
        plan = read_plan(out / f"uav{d['id']}.plan")
        for w in d["sorties"][0]["waypoints"]:
            item = plan.items[w["plan_seq"]]
            assert item.command == {"takeoff": 22, "land": 21}.get(w["kind"], 16)
            # missions.json keeps 1e-8 deg, the items 1e-7 deg (MISSION_ITEM_INT)
            assert abs(item.x - w["lat_deg"] * 1e7) <= 0.51 and abs(item.y - w["lon_deg"] * 1e7) <= 0.51
            if w["kind"] not in ("land",):
                assert item.z == pytest.approx(w["rel_alt_m"], abs=1e-3)


def test_aiming_in_missions_json(exported):
    _, _, doc = exported
    plan = box_plan()
    wps = [w for w in doc["drones"][0]["sorties"][0]["waypoints"] if w["kind"] == "inspect"]
    for w in wps:
        look = plan.leader_look[w["viewpoint"]]
        if abs(look[2]) > 0.99:
            assert w["gimbal_pitch_deg"] == -90.0
        else:
            # default origin heading 0: model +y is north, +x east
            bearing = math.degrees(math.atan2(look[0], look[1])) % 360
            assert (w["heading_deg"] - bearing + 180) % 360 - 180 == pytest.approx(0.0, abs=0.01)
            assert w["gimbal_pitch_deg"] == pytest.approx(0.0)


def test_all_drones_arrive_together_between_viewpoints(exported):
    _, _, doc = exported
    assert doc["checks"]["sync"]["max_spread_between_viewpoints_s"] < 1e-6
    # holds are whole seconds: each drone ends within 0.5 s of the leg time
    assert doc["checks"]["sync"]["max_spread_after_hold_s"] <= 1.0 + 1e-9


def test_mavsdk_accepts_every_exported_file(exported, importer):
    out, _, _ = exported
    for i in range(1, 5):
        plan = read_plan(out / f"uav{i}.plan")
        items, fence = importer.import_plan(out / f"uav{i}.plan")
        assert len(items) == len(plan.items) + 1  # + home at seq 0 (ArduPilot)
        assert len(fence) == len(plan.fence["polygons"][0]["polygon"])
        lines = (out / f"uav{i}.waypoints").read_text().strip().splitlines()
        wpl = importer.import_waypoints(out / f"uav{i}.waypoints")
        assert len(wpl) == len(lines) - 1 + 1  # every line, plus MAVSDK's own home for ArduPilot
        assert read_waypoints(out / f"uav{i}.waypoints").items == tuple(
            dataclasses.replace(it, param4=0.0 if math.isnan(it.param4) else it.param4) for it in plan.items
        )


def test_missions_json_has_the_vehicle_envelope_the_plan_assumed(exported, tmp_path):
    _, _, doc = exported
    assert VehicleProfile(**doc["vehicle"]) == box_scenario().vehicle
    sc = box_scenario(vehicle={"autopilot": "px4", "cruise_speed_m_s": 3.5, "endurance_s": 900.0})
    export_missions(small_plan(), sc, tmp_path)
    got = json.loads((tmp_path / "missions.json").read_text())["vehicle"]
    assert got == dataclasses.asdict(sc.vehicle)
    assert got["autopilot"] == "px4" and got["cruise_speed_m_s"] == 3.5 and got["endurance_s"] == 900.0


def test_px4_dialect(tmp_path, importer):
    sc = box_scenario(vehicle={"autopilot": "px4"})
    export_missions(small_plan(), sc, tmp_path)
    plan = read_plan(tmp_path / "uav1.plan")
    cmds = [it.command for it in plan.items]
    assert plan.firmware_type == 12
    assert 1000 in cmds and 2000 in cmds and 205 not in cmds and 115 not in cmds and 203 not in cmds
    wps = [it for it in plan.items if it.command == 16]
    assert all(0.0 <= it.param4 < 360.0 for it in wps)
    items, _ = importer.import_plan(tmp_path / "uav1.plan")
    assert len(items) == len(plan.items) + 1


def test_several_sorties_are_written_per_drone(tmp_path):
    sc = box_scenario(vehicle={"endurance_s": 150.0, "reserve_fraction": 0.0})
    summary = export_missions(small_plan(), sc, tmp_path)
    k = summary["n_sorties"]
    assert k >= 2
    for i in range(1, 5):
        for s in range(1, k + 1):
            assert (tmp_path / f"uav{i}_s{s}.plan").is_file() and (tmp_path / f"uav{i}_s{s}.waypoints").is_file()
    assert not (tmp_path / "uav1.plan").exists()


def test_operator_stop_writes_nothing(tmp_path):
    sc = with_mission(box_scenario(), max_alt_m=30.0)
    with pytest.raises(CheckError, match="max_alt_m"):
        export_missions(box_plan(), sc, tmp_path)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("bad", ["nan", "empty", "offsets"])
def test_bad_plan_is_a_mission_error(tmp_path, bad):
    plan = box_plan()
    if bad == "nan":
        pts = plan.leader_points_m.copy()
        pts[3, 1] = np.nan
        plan = dataclasses.replace(plan, leader_points_m=pts)
    elif bad == "empty":
        plan = dataclasses.replace(plan, leader_points_m=np.zeros((0, 3)), leader_look=np.zeros((0, 3)))
    else:
        plan = dataclasses.replace(plan, formation=dataclasses.replace(plan.formation, offsets_m=np.zeros((0, 3))))
    with pytest.raises(MissionError):
        export_missions(plan, box_scenario(), tmp_path)
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------- golden files
def _compare(a, b, path="$"):
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{path}: keys {sorted(a)} != {sorted(b)}"
        for k in a:
            _compare(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{path}: length {len(a)} != {len(b) if isinstance(b, list) else b}"
        for i, (x, y) in enumerate(zip(a, b)):
            _compare(x, y, f"{path}[{i}]")
    elif isinstance(a, (int, float)) and not isinstance(a, bool):
        assert isinstance(b, (int, float)) and not isinstance(b, bool), f"{path}: {a!r} vs {b!r}"
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-6), f"{path}: {a!r} != {b!r}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


@pytest.mark.parametrize("autopilot", sorted(GOLDEN_CASES))
def test_golden_plans(tmp_path, data_dir, autopilot):
    sc = box_scenario(vehicle={"autopilot": autopilot})
    export_missions(small_plan(), sc, tmp_path)
    golden = data_dir / "golden"
    for name in GOLDEN_CASES[autopilot]:
        ref = golden / f"box_{autopilot}_{name}"
        got = (tmp_path / name).read_text()
        if os.environ.get("COLONY_UPDATE_GOLDEN") == "1":
            golden.mkdir(parents=True, exist_ok=True)
            ref.write_text(got)
        assert ref.is_file(), f"{ref} missing: run with COLONY_UPDATE_GOLDEN=1 once"
        _compare(json.loads(ref.read_text()), json.loads(got), f"{ref.name}")


def test_planner_detours_are_flown_without_photos(tmp_path):
    plan = box_plan(n_ring=2, levels=(12.0,), roof=False)  # +x then -x: the leg crosses the box
    detour = np.array([[0.0, -35.0, 12.0]])  # around the box's -y side
    plan = dataclasses.replace(plan, leader_detours=(detour,))
    export_missions(plan, box_scenario(), tmp_path)
    doc = json.loads((tmp_path / "missions.json").read_text())
    for d in doc["drones"]:
        wps = d["sorties"][0]["waypoints"]
        det = [w for w in wps if w.get("detour")]
        assert len(det) == 1 and det[0]["kind"] == "transit" and not det[0]["photo"] and det[0]["viewpoint"] is None
        assert sum(w["photo"] for w in wps) == 2
    assert doc["checks"]["clearance"]["legs_cutting_structure"] == 0
