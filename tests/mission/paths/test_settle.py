"""The aim of each camera along a sortie: ROI points on the planned axis, mount commands,
and the settle time a photo waypoint holds for (mission.paths.settle)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from _mission_box import box_plan, box_scenario

from mission.config.vehicle_profile import VehicleProfile
from mission.paths.build import build_paths
from mission.paths.settle import (
    ROI_MIN_HORIZONTAL_M,
    ROI_STEEPEST_DEG,
    UNKNOWN_START_DEG,
    aim_plan,
    mount_commands,
    roi_points,
)
from mission.paths.sync import sync_from_profile, trapezoid_fraction


# ------------------------------------------------------------------ ROI points
@pytest.mark.parametrize("pitch", [0.0, -20.0, -60.0, -75.0, -85.0, -90.0])
@pytest.mark.parametrize("yaw", [0.0, 2.0, -1.0])
def test_the_roi_is_seen_at_the_planned_heading_and_pitch(pitch, yaw):
    pos = np.array([10.0, -5.0, 30.0])
    roi, aim_pitch = roi_points(pos, np.float64(yaw), np.float64(pitch), 20.0)
    d = roi - pos
    horiz = math.hypot(d[0], d[1])
    assert math.atan2(d[1], d[0]) == pytest.approx(math.atan2(math.sin(yaw), math.cos(yaw)), abs=1e-9)
    assert math.degrees(math.atan2(d[2], horiz)) == pytest.approx(max(pitch, -ROI_STEEPEST_DEG), abs=1e-9)
    assert float(aim_pitch) == max(pitch, -ROI_STEEPEST_DEG)
    assert horiz >= ROI_MIN_HORIZONTAL_M - 1e-9
    if 20.0 * math.cos(math.radians(pitch)) >= ROI_MIN_HORIZONTAL_M:
        assert np.linalg.norm(d) == pytest.approx(20.0)  # the surface point at d


# ------------------------------------------------------------------ the leg profile
@pytest.mark.parametrize("ramp", [0.0, 0.1, 0.3, 0.5])
def test_trapezoid_fraction_is_a_rest_to_rest_profile(ramp):
    tau = np.linspace(0.0, 1.0, 201)
    f = trapezoid_fraction(tau, ramp)
    assert f[0] == 0.0 and f[-1] == pytest.approx(1.0)
    assert np.all(np.diff(f) >= -1e-12)
    speed = np.diff(f) / np.diff(tau)
    assert speed.max() == pytest.approx(1.0 / (1.0 - ramp), rel=0.02)  # constant top speed
    if ramp > 0:
        assert speed[0] < 0.1 * speed.max() and speed[-1] < 0.1 * speed.max()  # from and to rest


# ------------------------------------------------------------------ settle times
def _two_photo_sortie(leg_m: float, turn_deg: float, *, pitch=(0.0, 0.0), first_photo=True):
    """launch, a photo waypoint A (heading 0), a photo waypoint B ``leg_m`` further along
    +y, turned ``turn_deg`` (one drone; formation arrays of shape (m,))."""
    pts = np.array([[[0.0, -50.0, 0.0], [0.0, 0.0, 20.0], [0.0, leg_m, 20.0]]])
    yaw = np.radians([0.0, 0.0, turn_deg])
    photo = np.array([False, first_photo, True])
    kinds = ("launch", "inspect" if first_photo else "transit", "inspect")
    return pts, yaw, np.array([0.0, *pitch]), photo, kinds


@pytest.mark.parametrize("rate", [15.0, 30.0, 60.0])
@pytest.mark.parametrize("leg_m", [0.0, 3.0, 8.0, 60.0])
def test_heading_settle_is_the_turn_left_at_the_yaw_rate(rate, leg_m):
    """Heading scheme: CONDITION_YAW at the leg's start, a fixed target: what is left on
    arrival is the turn minus what the leg's time allowed (closed form)."""
    prof = VehicleProfile(aim="heading", yaw_rate_deg_s=rate)
    pts, yaw, pitch, photo, kinds = _two_photo_sortie(leg_m, 90.0)
    timing = sync_from_profile(pts, prof)
    aim = aim_plan(pts, yaw, pitch, photo, kinds, timing, prof, distance_m=20.0)
    t_leg = float(timing.arrival_s[0, 1])
    want = max(0.0, 90.0 - rate * t_leg) / rate
    assert aim.settle_s[0, 2] == pytest.approx(want, abs=1e-6)
    assert not aim.roi.any()


@pytest.mark.parametrize("rate", [15.0, 30.0])
def test_roi_settle_on_arrival_without_a_leg_is_the_whole_turn(rate):
    prof = VehicleProfile(yaw_rate_deg_s=rate)
    pts, yaw, pitch, photo, kinds = _two_photo_sortie(0.0, 120.0)
    aim = aim_plan(pts, yaw, pitch, photo, kinds, sync_from_profile(pts, prof), prof, distance_m=20.0)
    assert aim.roi[0, 2] and aim.roi[0, 1]
    assert aim.settle_s[0, 2] == pytest.approx(120.0 / rate, rel=1e-6)


def test_roi_settle_after_a_long_leg_is_zero_and_shorter_than_the_turn_time():
    prof = VehicleProfile()
    for leg, turn in ((60.0, 90.0), (8.0, 60.0)):
        pts, yaw, pitch, photo, kinds = _two_photo_sortie(leg, turn)
        aim = aim_plan(pts, yaw, pitch, photo, kinds, sync_from_profile(pts, prof), prof, distance_m=20.0)
        assert aim.settle_s[0, 2] < turn / prof.yaw_rate_deg_s
    assert aim_plan(*_two_photo_sortie(60.0, 90.0), sync_from_profile(_two_photo_sortie(60.0, 90.0)[0], prof),
                    prof, distance_m=20.0).settle_s[0, 2] == 0.0


@pytest.mark.parametrize("aim_scheme", ["roi", "heading"])
def test_a_leg_from_a_waypoint_without_hold_starts_from_an_unknown_heading(aim_scheme):
    prof = VehicleProfile(aim=aim_scheme)
    pts, yaw, pitch, photo, kinds = _two_photo_sortie(0.0, 0.0, first_photo=False)
    aim = aim_plan(pts, yaw, pitch, photo, kinds, sync_from_profile(pts, prof), prof, distance_m=20.0)
    assert aim.unknown_start[0, 2]
    assert aim.settle_s[0, 2] == pytest.approx(UNKNOWN_START_DEG / prof.yaw_rate_deg_s, rel=1e-4)


@pytest.mark.parametrize("has_mount", [True, False])
def test_the_gimbal_settles_at_its_slew_rate(has_mount):
    prof = VehicleProfile(aim="heading", gimbal_rate_deg_s=45.0, has_mount=has_mount)
    pts, yaw, pitch, photo, kinds = _two_photo_sortie(0.0, 0.0, pitch=(0.0, -60.0))
    aim = aim_plan(pts, yaw, pitch, photo, kinds, sync_from_profile(pts, prof), prof, distance_m=20.0)
    want = 60.0 / 45.0 if has_mount else 0.0
    # on a pitch-only mount the heading scheme's DO_MOUNT_CONTROL starts the turn from
    # an unknown heading (3.6-4.5 turn the vehicle to its yaw field)
    yaw_part = UNKNOWN_START_DEG / prof.yaw_rate_deg_s if has_mount else 0.0
    assert aim.settle_s[0, 2] == pytest.approx(max(want, yaw_part), rel=1e-4)
    assert aim.mount[0, 2] == has_mount


def test_mount_commands_where_the_pitch_changes_or_an_roi_ends():
    roi = np.array([[False, False, False, True, True, False, False]])
    pitch = np.array([[0.0, 0.0, 0.0, -10.0, -20.0, -20.0, 0.0]])
    kinds = ("launch", "takeoff", "transit", "inspect", "inspect", "transit", "land")
    got = mount_commands(roi, pitch, kinds)
    assert got.tolist() == [[False, False, True, False, False, True, False]]
    assert not mount_commands(roi, pitch, kinds, has_mount=False).any()


# ------------------------------------------------------------------ the sortie's holds
@pytest.mark.parametrize("vehicle", [{}, {"aim": "heading"}, {"autopilot": "px4"}, {"yaw_rate_deg_s": 8.0},
                                     {"hold_s": 0.0}])
def test_each_photo_hold_covers_the_slowest_drones_settle_time(vehicle):
    plan = box_plan()
    sc = box_scenario(vehicle=vehicle)
    paths = build_paths(plan, sc)
    for s in paths.sorties:
        a = s.aim
        assert s.photo.any() and np.all(s.viewpoint >= s.photo.any(axis=0))
        for w in np.flatnonzero(s.viewpoint):  # every drone holds at every viewpoint
            photo_hold = s.hold_s[:, w] - s.wait_s[:, w]
            assert np.all(photo_hold == photo_hold[0])  # the formation leaves together
            need = max(0.0, float(np.max(a.settle_s[:, w] - s.wait_s[:, w])))
            assert photo_hold[0] == math.ceil(need + sc.vehicle.hold_s - 1e-9)
            # every drone that takes a photo there is settled before it
            shot = s.photo[:, w]
            assert np.all(s.hold_s[shot, w] >= a.settle_s[shot, w] + sc.vehicle.hold_s - 1e-9)
        assert np.all(s.hold_s == np.round(s.hold_s))  # whole seconds


def test_a_slower_yaw_rate_lengthens_the_flight():
    plan = box_plan()
    fast = build_paths(plan, box_scenario(vehicle={"yaw_rate_deg_s": 60.0})).sorties
    slow = build_paths(plan, box_scenario(vehicle={"yaw_rate_deg_s": 5.0})).sorties
    assert sum(s.time_s for s in slow) > sum(s.time_s for s in fast)


def test_per_drone_headings_give_each_drone_its_own_roi():
    """Part of issue 13 makes headings per drone: the aim follows each drone's own."""
    plan = box_plan()
    sc = box_scenario()
    (s,) = build_paths(plan, sc).sorties
    n = s.points_m.shape[0]
    yaw = s.yaw_rad + np.linspace(-0.2, 0.2, n)[:, None]
    aim = aim_plan(s.points_m, yaw, s.gimbal_pitch_deg, s.photo, s.kinds, s.timing, sc.vehicle, distance_m=20.0,
                   gimbal_yaw_deg=s.gimbal_yaw_deg)
    w = int(np.flatnonzero(s.photo.all(axis=0) & (np.abs(s.gimbal_pitch_deg) < 1).all(axis=0))[0])
    d = aim.roi_m[:, w] - s.points_m[:, w]
    cam = yaw[:, w] - np.radians(s.gimbal_yaw_deg[:, w])
    np.testing.assert_allclose(np.arctan2(d[:, 1], d[:, 0]), (cam + np.pi) % (2 * np.pi) - np.pi, atol=1e-9)
    assert dataclasses.is_dataclass(aim)
