"""The items around each kind of waypoint, in each dialect and aim scheme
(mission.formats.dialects), and the firmware rules they are written for."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from _mission_box import box_plan, box_scenario

from mission.formats.dialects import sortie_items
from mission.paths.build import build_paths
from mission.paths.geodetic import model_yaw_to_bearing_deg

NAV = {16, 21, 22}
ROI, MOUNT, YAW, SPEED, DIGICAM, CAPTURE, GIMBAL_MGR = 201, 205, 115, 178, 203, 2000, 1000
AIM_ITEMS = {ROI, MOUNT, YAW}


def ang_diff(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def blocks(items):
    """Per NAV item: (the DO items since the previous NAV, the NAV item)."""
    out, pending = [], []
    for it in items:
        if it.command in NAV:
            out.append((pending, it))
            pending = []
        else:
            pending.append(it)
    return out


def built(vehicle: dict):
    sc = box_scenario(vehicle=vehicle)
    paths = build_paths(box_plan(), sc)
    return sc, paths.sorties


def plans(vehicle: dict):
    sc, sorties = built(vehicle)
    for s in sorties:
        for i in range(s.points_m.shape[0]):
            plan, nav_seq, geo = sortie_items(s, i, profile=sc.vehicle, origin=sc.origin)
            yield sc, s, i, plan, nav_seq, geo


VEHICLES = {
    "roi": {},
    "heading": {"aim": "heading"},
    "roi-pan-mount": {"gimbal_yaw": True},
    "roi-no-mount": {"has_mount": False},
    "heading-no-mount": {"aim": "heading", "has_mount": False},
}


@pytest.mark.parametrize("vehicle", VEHICLES.values(), ids=VEHICLES.keys())
def test_no_aim_item_is_the_first_do_item_after_a_nav_item(vehicle):
    """AP_Mission starts the first DO item after NAV k before NAV k + 1's waypoint start,
    which resets every yaw mode but ROI: the photo or DO_CHANGE_SPEED must come first."""
    for *_, plan, _, _ in plans(vehicle):
        for pending, nav in blocks(plan.items)[1:]:
            if pending:
                assert pending[0].command in (SPEED, DIGICAM, CAPTURE), [p.command for p in pending]


@pytest.mark.parametrize("vehicle", [VEHICLES["roi"], VEHICLES["roi-pan-mount"], VEHICLES["roi-no-mount"]],
                         ids=["pitch-only", "pan", "no-mount"])
def test_every_photo_waypoint_is_aimed_by_an_roi_on_the_planned_axis(vehicle):
    for sc, s, i, plan, nav_seq, geo in plans(vehicle):
        # the ROI lies on the camera's axis: the heading turned by the gimbal yaw (clockwise)
        bearing = model_yaw_to_bearing_deg(s.yaw_rad[i] - np.radians(s.gimbal_yaw_deg[i]), sc.origin)
        photos = 0
        for w in np.flatnonzero(s.photo[i]):
            k = int(nav_seq[w])
            pending = next(p for p, nav in blocks(plan.items) if nav.seq == k)
            rois = [p for p in pending if p.command == ROI]
            assert len(rois) == 1 and rois[0].param1 == 3 and rois[0].frame == 3
            assert not any(p.command == MOUNT for p in pending)  # would leave GPS-point mode
            assert any(p.command == YAW for p in pending) == bool(vehicle.get("gimbal_yaw"))
            # from the planned position, the ROI lies at the planned heading and pitch
            r = rois[0]
            e, n, u = pymap3d.geodetic2enu(r.x / 1e7, r.y / 1e7, r.z, geo["lat_deg"][w], geo["lon_deg"][w],
                                           geo["rel_alt_m"][w])
            assert ang_diff(math.degrees(math.atan2(e, n)), bearing[w]) < 0.05  # degE7: 1 cm at 20 m
            elev = math.degrees(math.atan2(u, math.hypot(e, n)))
            assert elev == pytest.approx(max(s.gimbal_pitch_deg[i, w], -89.0), abs=0.01)
            # the photo right after the waypoint, with a hold of whole seconds
            nav = plan.items[k]
            assert plan.items[k + 1].command == DIGICAM and nav.param1 >= sc.vehicle.hold_s
            assert nav.param1 == int(nav.param1)
            photos += 1
        assert photos == int(s.photo[i].sum())


@pytest.mark.parametrize("vehicle", VEHICLES.values(), ids=VEHICLES.keys())
def test_heading_aimed_waypoints_reissue_condition_yaw_and_clear_a_stale_roi(vehicle):
    for sc, s, i, plan, nav_seq, geo in plans(vehicle):
        roi_active = False
        for pending, nav in blocks(plan.items):
            cmds = [p.command for p in pending]
            if nav.command == 22:
                assert not (set(cmds) & AIM_ITEMS)
                continue
            w = int(np.flatnonzero(nav_seq == nav.seq)[0])
            if ROI in cmds and pending[cmds.index(ROI)].x != 0:
                roi_active = True
                continue
            if nav.command == 21:
                assert not roi_active or (ROI in cmds and pending[cmds.index(ROI)].x == 0)
                continue
            if roi_active:  # the ROI is cleared first: zero location
                clear = pending[cmds.index(ROI)]
                assert (clear.x, clear.y, clear.z) == (0, 0, 0)
                assert not vehicle.get("has_mount", True) or MOUNT in cmds  # the mount back from GPS point
                roi_active = False
            # the heading, re-issued at every heading-aimed waypoint, last before the NAV item
            assert cmds[-1] == YAW and pending[-1].param1 == pytest.approx(geo["bearing_deg"][w], abs=1e-3)
            assert pending[-1].param4 == 0  # absolute
            if MOUNT in cmds:
                m = pending[cmds.index(MOUNT)]
                assert cmds.index(MOUNT) < cmds.index(YAW)
                gyaw = s.gimbal_yaw_deg[i, w] if vehicle.get("gimbal_yaw") else 0.0  # p3: the pan
                assert (m.param1, m.param3, m.z) == (pytest.approx(s.gimbal_pitch_deg[i, w], abs=1e-3),
                                                     pytest.approx(gyaw, abs=1e-3), 2.0)
        if not vehicle.get("has_mount", True):
            assert MOUNT not in [it.command for it in plan.items]
        if vehicle.get("aim") == "heading":
            assert ROI not in [it.command for it in plan.items]


def test_px4_aims_by_waypoint_yaw_and_the_gimbal_manager():
    for sc, s, i, plan, nav_seq, geo in plans({"autopilot": "px4"}):
        cmds = [it.command for it in plan.items]
        assert not (set(cmds) & AIM_ITEMS)
        assert GIMBAL_MGR in cmds
        for w in range(1, len(nav_seq)):
            nav = plan.items[int(nav_seq[w])]
            if nav.command == 16:
                assert nav.param4 == pytest.approx(geo["bearing_deg"][w], abs=1e-3)


def test_per_drone_arrays_are_read_per_drone():
    """The dialect reads each drone's own row of yaw, pitch and photo flags (n_uav, m): drone
    2's ROI follows drone 2's own heading, drone 1's stays on its own."""
    import dataclasses

    sc, (s,) = built({})
    yaw = s.yaw_rad.copy()
    yaw[1] += 0.3
    s2 = dataclasses.replace(s, yaw_rad=yaw, aim=None)
    for i in (0, 1):
        plan, nav_seq, geo = sortie_items(s2, i, profile=sc.vehicle, origin=sc.origin)
        w = int(np.flatnonzero(s.photo[i] & (np.abs(s.gimbal_pitch_deg[i]) < 1))[0])
        k = int(nav_seq[w])
        r = next(p for p in next(p for p, nav in blocks(plan.items) if nav.seq == k) if p.command == ROI)
        e, n_, _ = pymap3d.geodetic2enu(r.x / 1e7, r.y / 1e7, r.z, geo["lat_deg"][w], geo["lon_deg"][w],
                                        geo["rel_alt_m"][w])
        want = model_yaw_to_bearing_deg(yaw[i, w] - np.radians(s.gimbal_yaw_deg[i, w]), sc.origin)
        assert ang_diff(math.degrees(math.atan2(e, n_)), float(want)) < 0.05
        unchanged = model_yaw_to_bearing_deg(s.yaw_rad[i, w] - np.radians(s.gimbal_yaw_deg[i, w]), sc.origin)
        assert (ang_diff(float(want), float(unchanged)) > 10.0) == (i == 1)
