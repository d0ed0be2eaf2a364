"""Per-drone aim from the planner through the mission: each drone's own heading, gimbal
angles, photo flag and moved position reach its items and missions.json.

The aim is the real planner's (:func:`planner.aim.aim_cameras` on the hand-built box
plan's mesh); the mission side is judged against it and against the geometry of the
items it writes.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pymap3d
import pytest
from _mission_box import box_plan, box_scenario

from mission.formats.dialects import CONDITION_YAW, DO_DIGICAM_CONTROL, DO_MOUNT_CONTROL, DO_SET_ROI, NAV_WAYPOINT
from mission.formats.export import build_missions
from mission.formats.plan_file import read_plan
from mission.paths.build import build_paths
from mission.paths.geodetic import model_yaw_to_bearing_deg
from mission.paths.gimbal import camera_axis, split_aim
from planner.aim import AimParams, aim_cameras
from planner.footprint import surface_samples, triangle_normals
from planner.formation import Camera
from planner.raycast import SegmentIndex

WIDE = np.array([[0.0, 60.0, 4.0], [0.0, 6.0, 4.0], [0.0, 60.0, -4.0], [0.0, 6.0, -4.0]])


def aimed(plan, mode="per_drone"):
    """``plan`` with the planner's aim (its formation given the default camera)."""
    form = dataclasses.replace(plan.formation, camera=Camera())
    index = SegmentIndex(plan.mesh.triangles)
    samples = surface_samples(plan.mesh, form.camera, np.random.default_rng(0))
    aim = aim_cameras(index, triangle_normals(index), samples, plan.leader_points_m, plan.leader_look, form,
                      AimParams(mode=mode))
    return dataclasses.replace(plan, formation=form, aim=aim)


@pytest.fixture(scope="module")
def box():
    plan = aimed(box_plan(n_ring=8, levels=(10.0,), roof=True))
    return plan, build_paths(plan, box_scenario())


def test_split_aim_solo_turns_the_vehicle_and_a_yaw_gimbal_turns_the_camera():
    cam_yaw = np.radians([[10.0, 170.0], [-100.0, 90.0]])
    cam_pitch = np.array([[-10.0, -95.0], [20.0, -30.0]])
    form_yaw = np.radians([0.0, 90.0])
    want = camera_axis(cam_yaw, np.clip(cam_pitch, -90.0, 0.0))
    solo = split_aim(cam_yaw, cam_pitch, form_yaw)
    np.testing.assert_allclose(solo.yaw_rad, np.arctan2(np.sin(cam_yaw), np.cos(cam_yaw)))
    assert (solo.gimbal_yaw_deg == 0.0).all()
    assert solo.clamped.tolist() == [[False, True], [True, False]]
    np.testing.assert_allclose(camera_axis(solo.yaw_rad, solo.gimbal_pitch_deg, solo.gimbal_yaw_deg), want,
                               atol=1e-12)
    free = split_aim(cam_yaw, cam_pitch, form_yaw, gimbal_yaw=True)
    np.testing.assert_allclose(np.cos(free.yaw_rad - form_yaw), 1.0)  # the vehicle keeps the formation heading
    np.testing.assert_allclose(free.gimbal_yaw_deg, [[-10.0, -80.0], [100.0, 0.0]], atol=1e-9)  # clockwise
    np.testing.assert_allclose(camera_axis(free.yaw_rad, free.gimbal_pitch_deg, free.gimbal_yaw_deg), want,
                               atol=1e-12)
    # a gimbal that turns +-30 deg: the vehicle heading takes the rest
    part = split_aim(cam_yaw, cam_pitch, form_yaw, gimbal_yaw=True, yaw_min_deg=-30.0, yaw_max_deg=30.0)
    assert (np.abs(part.gimbal_yaw_deg) <= 30.0 + 1e-9).all()
    np.testing.assert_allclose(camera_axis(part.yaw_rad, part.gimbal_pitch_deg, part.gimbal_yaw_deg), want,
                               atol=1e-12)


def test_each_drone_flies_its_own_aim(box):
    plan, paths = box
    ins, seq = paths.inspection, paths.sequence
    assert ins.aim == "per_drone" and ins.yaw_rad.shape == (4, len(ins.vp))
    vp = ins.vp >= 0
    # slot i's camera at each viewpoint is where the planner put it, along the axis it chose
    np.testing.assert_allclose(ins.slots_m[:, vp], plan.aim.positions_m.transpose(1, 0, 2)[:, ins.vp[vp]])
    np.testing.assert_allclose(ins.camera_axis[:, vp], plan.aim.axes.transpose(1, 0, 2)[:, ins.vp[vp]], atol=1e-9)
    # the drones of one viewpoint do not all head the same way (the paper's would)
    assert (np.ptp(np.unwrap(ins.yaw_rad[:, vp], axis=0), axis=0) > math.radians(5)).any()
    # the sorties carry every drone's own angles and photo flags, permuted with the slots
    (s,) = paths.sorties
    assert s.yaw_rad.shape == s.gimbal_pitch_deg.shape == s.photo.shape == (4, s.points_m.shape[1])
    for w in np.flatnonzero(s.viewpoint):
        k = s.seq_index[w]
        for d in range(4):
            slot = seq.slot[k, d]
            assert s.yaw_rad[d, w] == pytest.approx(ins.yaw_rad[slot, k])
            assert s.gimbal_pitch_deg[d, w] == pytest.approx(ins.pitch_deg[slot, k])
            np.testing.assert_allclose(s.points_m[d, w], ins.slots_m[slot, k])


def test_items_and_missions_json_carry_each_drone_heading_and_pitch(box, tmp_path):
    plan, _ = box
    sc = box_scenario()
    built = build_missions(plan, sc, with_plot=False)
    (s,) = built.sorties
    doc = built.doc
    assert doc["version"] == 2 and doc["aim"]["mode"] == "per_drone" and doc["aim"]["no_photo"] == 0
    for d in range(4):
        wps = doc["drones"][d]["sorties"][0]["waypoints"]
        bearing = model_yaw_to_bearing_deg(s.yaw_rad[d], sc.origin)
        for w, wp in enumerate(wps, start=1):
            assert wp["heading_deg"] == pytest.approx(bearing[w], abs=0.01)
            assert wp["gimbal_pitch_deg"] == pytest.approx(s.gimbal_pitch_deg[d, w], abs=0.01)
            assert wp["photo"] == bool(s.photo[d, w])
            if wp["photo"]:
                axis = camera_axis(s.yaw_rad[d, w], s.gimbal_pitch_deg[d, w])
                np.testing.assert_allclose(wp["camera_axis"], axis, atol=1e-3)
        # the ArduPilot items: the aim in force at each waypoint is that drone's own: at a photo
        # waypoint the ROI (DO_SET_ROI) seen from the waypoint lies at its heading and pitch,
        # elsewhere the heading (CONDITION_YAW) and pitch (DO_MOUNT_CONTROL)
        path = tmp_path / f"uav{d + 1}.plan"
        path.write_text(built.files[f"uav{d + 1}.plan"])
        items = read_plan(path).items
        yaw = pitch = roi = None
        photos = 0
        for it in items:
            if it.command == CONDITION_YAW:
                yaw = it.param1
            elif it.command == DO_MOUNT_CONTROL:
                pitch = it.param1
            elif it.command == DO_SET_ROI:
                roi = (it.x / 1e7, it.y / 1e7, it.z) if it.x else None
            elif it.command == NAV_WAYPOINT:
                wp = next(x for x in wps if x["plan_seq"] == it.seq)
                if roi is not None:
                    e, n, u = pymap3d.geodetic2enu(*roi, it.x / 1e7, it.y / 1e7, it.z)
                    heading = math.degrees(math.atan2(e, n)) - wp.get("gimbal_yaw_deg", 0.0)
                    elev = math.degrees(math.atan2(u, math.hypot(e, n)))
                    assert elev == pytest.approx(max(wp["gimbal_pitch_deg"], -89.0), abs=0.01)
                    photos += wp["photo"]
                    tol = 0.05  # the ROI's degE7 position: 1 cm at 20 m
                else:
                    heading, tol = yaw, 0.01
                    assert pitch == pytest.approx(wp["gimbal_pitch_deg"], abs=0.01)
                assert (heading - wp["heading_deg"] + 180) % 360 - 180 == pytest.approx(0.0, abs=tol)
        assert photos == sum(wp["photo"] for wp in wps) > 0  # every photo aimed by its ROI


def test_a_drone_without_structure_in_its_footprint_flies_and_holds_without_a_photo(tmp_path):
    plan = aimed(box_plan(n_ring=4, levels=(10.0,), roof=False, offsets=WIDE))
    assert not plan.aim.photo.all() and plan.aim.photo.any()
    built = build_missions(plan, box_scenario(), with_plot=False)
    (s,) = built.sorties
    doc = built.doc
    assert doc["aim"]["no_photo"] == int((~plan.aim.photo).sum()) == len(doc["aim"]["no_photo_at"])
    photos = [sum(w["photo"] for w in d["sorties"][0]["waypoints"]) for d in doc["drones"]]
    assert photos == built.summary["photos_per_drone"] and sum(photos) == int(plan.aim.photo.sum())
    for d in range(4):
        path = tmp_path / f"uav{d + 1}.plan"
        path.write_text(built.files[f"uav{d + 1}.plan"])
        items = read_plan(path).items
        assert sum(it.command == DO_DIGICAM_CONTROL for it in items) == photos[d]
        for w in np.flatnonzero(s.viewpoint):  # every drone holds at every viewpoint, photo or not
            assert s.hold_s[d, w] >= math.ceil(box_scenario().vehicle.hold_s)


def test_the_paper_mode_and_a_hand_made_plan_fly_the_parallel_cameras():
    hand = build_paths(box_plan(n_ring=4, levels=(10.0,), roof=True), box_scenario())
    paper = build_paths(aimed(box_plan(n_ring=4, levels=(10.0,), roof=True), mode="parallel"), box_scenario())
    for p in (hand, paper):
        assert p.inspection.aim == "parallel" and p.inspection.photo[:, p.inspection.vp >= 0].all()
        np.testing.assert_allclose(np.ptp(p.inspection.yaw_rad, axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(hand.sorties[0].points_m, paper.sorties[0].points_m)
    np.testing.assert_allclose(hand.sorties[0].yaw_rad, paper.sorties[0].yaw_rad)


def test_a_detour_routed_near_the_ground_is_lifted_so_no_drone_flies_under_the_floor():
    plan = box_plan(n_ring=4, levels=(10.0,), roof=False)
    n = len(plan.leader_points_m)
    low = [np.array([[35.0, 35.0, 2.0]])] + [np.zeros((0, 3))] * (n - 2)  # a leader point 2 m up
    vps = dataclasses.replace(plan.viewpoints, height_report={"floor_z_m": 3.0})
    lifted = build_paths(dataclasses.replace(plan, leader_detours=tuple(low), viewpoints=vps), box_scenario())
    ins = lifted.inspection
    det = ins.vp < 0
    assert det.sum() == 1
    assert ins.slots_m[:, det, 2].min() == pytest.approx(3.0)  # the lowest drone on the floor
    np.testing.assert_allclose(ins.leader_m[det], [[35.0, 35.0, 2.0 + (3.0 - (2.0 - 4.0))]])
    # the viewpoints themselves are the planner's (already above the floor) and stay
    np.testing.assert_allclose(ins.slots_m[:, ~det], build_paths(plan, box_scenario()).inspection.slots_m)
