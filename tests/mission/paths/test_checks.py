"""Safety checks catch the cases built to fail them, and pass the ones built to pass."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from _mission_box import box_plan, box_scenario, with_mission

from mission.paths.checks import SurfaceIndex, check_altitude, check_clearance, check_geofence, check_separation, fence_polygon
from mission.errors import CheckError
from mission.formats.export import build_missions

KINDS3 = ("launch", "inspect", "inspect")


@pytest.fixture(scope="module")
def box_index():
    mesh = trimesh.creation.box(extents=(20, 20, 30))
    mesh.apply_translation((0, 0, 15))
    return SurfaceIndex(mesh, 0.5, rng=np.random.default_rng(0))


def test_clearance_exact_distance_of_a_passing_leg(box_index):
    # a leg parallel to the x = 10 wall, 3 m away: clearance 3 m < margin 5
    p = np.array([[[13.0, -30, 10], [13.0, 0, 10], [13.0, 30, 10]]])
    r = check_clearance(p, KINDS3, box_index, margin_m=5.0, step_m=0.5)
    assert r["min_clearance_m"] == pytest.approx(3.0, abs=1e-6)
    assert not r["pass"] and {v["leg"] for v in r["violations"]} == {0, 1}
    assert not any(v["cuts_structure"] for v in r["violations"])


def test_clearance_leg_through_the_structure(box_index):
    # waypoints 20 m away on both sides, the straight leg crosses the box
    p = np.array([[[-30.0, 0, 10], [-30.0, 5, 10], [30.0, 5, 10]]])
    r = check_clearance(p, KINDS3, box_index, margin_m=5.0, step_m=0.5)
    bad = [v for v in r["violations"] if v["leg"] == 1]
    assert bad and bad[0]["cuts_structure"] and bad[0]["min_distance_m"] == 0.0
    assert all(v["leg"] != 0 for v in r["violations"])  # the first leg is 20 m away


def test_clearance_segment_not_only_waypoints(box_index):
    # both waypoints are far from the box but the leg grazes a corner at 1 m
    c = 10.0 + 1.0 / np.sqrt(2)
    p = np.array([[[c + 20, c - 20, 20], [c - 20, c + 20, 20]]])
    r = check_clearance(p, ("launch", "inspect"), box_index, margin_m=5.0, step_m=0.5)
    assert r["min_clearance_m"] == pytest.approx(1.0, abs=0.05)
    assert not r["pass"]


def test_clearance_passes_far_away(box_index):
    p = np.array([[[40.0, -40, 10], [40.0, 40, 10], [-40.0, 40, 10]]])
    r = check_clearance(p, KINDS3, box_index, margin_m=5.0, step_m=0.5)
    assert r["pass"] and r["min_clearance_m"] == pytest.approx(30.0, abs=1e-6)


def test_separation_catches_crossing_drones():
    # two drones swap sides at the same height (a formation turning by 180 deg)
    a = np.array([[0.0, 10, 20], [0.0, -10, 20]])
    b = np.array([[0.0, -10, 20], [0.0, 10, 20]])
    p = np.stack([a, b])
    r = check_separation(p, np.array([10.0]), np.array([[10.0], [10.0]]), min_separation_m=5.0)
    assert not r["pass"] and r["min_separation_m"] == pytest.approx(0.0, abs=1e-9)


def test_separation_with_one_drone_waiting():
    # drone 2 arrives early and waits, drone 1 then passes 2 m from it
    p = np.array([[[0.0, 0, 10], [20.0, 0, 10]], [[18.0, 2, 10], [19.0, 2, 10]]])
    r = check_separation(p, np.array([10.0]), np.array([[10.0], [1.0]]), min_separation_m=5.0)
    assert r["min_separation_m"] == pytest.approx(np.hypot(0.0, 2.0), abs=1e-9)
    assert not r["pass"]


def test_separation_passes_parallel_formation():
    a = np.array([[0.0, 0, 10], [50, 0, 10], [50, 50, 10]])
    p = np.stack([a, a + [0, 10, 0], a + [0, 0, 8]])
    t = np.array([12.0, 12.0])
    r = check_separation(p, t, np.broadcast_to(t, (3, 2)), min_separation_m=5.0)
    assert r["pass"] and r["min_separation_m"] == pytest.approx(8.0)


def test_altitude_check():
    p = np.array([[[0, 0, 0.0], [0, 0, 10], [0, 0, 130], [0, 0, 0]]])
    kinds = ("launch", "takeoff", "inspect", "land")
    r = check_altitude(p, kinds, np.array([0.0]), max_alt_m=120.0, min_alt_m=2.0)
    assert not r["pass"] and r["too_high"][0]["rel_alt_m"] == 130.0 and not r["too_low"]
    r = check_altitude(p * [1, 1, 0.5], kinds, np.array([0.0]), max_alt_m=120.0, min_alt_m=2.0)
    assert r["pass"] and r["highest_rel_alt_m"] == 65.0


def test_geofence():
    poly = fence_polygon(np.array([[0.0, 0], [100, 0], [100, 50]]), 10.0)
    inside = np.array([[[0.0, 0, 10], [100, 0, 10], [100, 50, 10]]])
    r = check_geofence(inside, poly)
    assert r["pass"] and r["min_inside_distance_m"] >= 10.0 - 1e-9
    r = check_geofence(inside + [0, 30, 0], poly)
    assert not r["pass"] and r["outside_samples"] > 0


# --------------------------------------------------------------- through the export
def test_export_stops_above_max_altitude():
    sc = with_mission(box_scenario(), max_alt_m=40.0)  # the roof viewpoint is 50 m up
    with pytest.raises(CheckError, match="mission.max_alt_m"):
        build_missions(box_plan(), sc, with_plot=False)


def test_export_reports_clearance_and_separation_without_stopping():
    plan = box_plan()
    sc = with_mission(box_scenario(), safety_margin_m=12.0, min_separation_m=9.0)
    b = build_missions(plan, sc, with_plot=False)
    c = b.doc["checks"]
    assert not c["clearance"]["pass"] and c["clearance"]["violations"]
    assert not c["separation"]["pass"] and c["separation"]["violations"]
    # ... and stops when the operator asks for it
    sc2 = with_mission(sc, fail_on=("clearance",))
    with pytest.raises(CheckError, match="clearance"):
        build_missions(plan, sc2, with_plot=False)


def test_operator_geofence_violation_stops():
    sc = with_mission(box_scenario(), geofence_m=((-28.0, -28.0), (28.0, -28.0), (28.0, 28.0), (-28.0, 28.0)))
    with pytest.raises(CheckError, match="geofence"):
        build_missions(box_plan(), sc, with_plot=False)


def test_endurance_splits_into_sorties_that_return_home():
    plan = box_plan()
    one = build_missions(plan, box_scenario(), with_plot=False)
    t1 = one.doc["checks"]["endurance"]["single_sortie_time_s"]
    budget = t1 * 0.7
    sc = box_scenario(vehicle={"endurance_s": budget, "reserve_fraction": 0.0})
    b = build_missions(plan, sc, with_plot=False)
    e = b.doc["checks"]["endurance"]
    assert e["sorties"] >= 2 and e["pass"]
    assert max(e["sortie_time_s"]) <= budget
    # every viewpoint is flown once, in order, and each sortie starts and ends at the launch point
    spans = [s.stop - s.start for s in b.sorties]
    assert sum(spans) == len(plan.leader_points_m)
    for s in b.sorties:
        np.testing.assert_allclose(s.points_m[:, 0], b.launch_m)
        np.testing.assert_allclose(s.points_m[:, -1], b.launch_m)
        assert s.kinds[1] == "takeoff" and s.kinds[-1] == "land"
    names = {sd["plan_file"] for d in b.doc["drones"] for sd in d["sorties"]}
    assert "uav1_s1.plan" in names and f"uav4_s{e['sorties']}.plan" in names


def test_endurance_too_short_for_one_viewpoint_stops():
    sc = box_scenario(vehicle={"endurance_s": 30.0})
    with pytest.raises(CheckError, match="endurance"):
        build_missions(box_plan(), sc, with_plot=False)


def _two_sided_plan():
    import dataclasses

    plan = box_plan(n_ring=2, levels=(12.0,), roof=False)  # viewpoints at +x, then -x
    return dataclasses.replace(plan, order=np.arange(2))


@pytest.mark.parametrize("route_over", [True, False])
def test_return_leg_over_the_structure(route_over):
    # home on the first viewpoint's (+x) side: the return from the -x viewpoint crosses the box
    sc = with_mission(box_scenario(), route_over=route_over, home_m=(25.0, 0.0, 0.0))
    b = build_missions(_two_sided_plan(), sc, with_plot=False)
    returns = [v for v in b.doc["checks"]["clearance"]["violations"] if v["to"] == "return"]
    s = b.sorties[0]
    level = s.points_m[:, s.kinds.index("return") + 1, 2]
    if route_over:
        assert not returns and level.min() >= 30.0 + 5.0  # over the 30 m box with the margin
    else:
        assert returns and any(v["cuts_structure"] for v in returns)


@pytest.mark.parametrize("reassign", [True, False])
def test_turning_formation_separation(reassign):
    # the formation turns by 180 deg between the two viewpoints: kept rigid, the left and
    # right drones swap sides at the same height and meet halfway
    sc = with_mission(box_scenario(), reassign_slots=reassign, route_over=False)
    b = build_missions(_two_sided_plan(), sc, with_plot=False)
    sep = b.doc["checks"]["separation"]
    if reassign:
        assert sep["pass"] and b.doc["slot_changes"] == 1
    else:
        assert not sep["pass"] and sep["min_separation_m"] < 1.0
