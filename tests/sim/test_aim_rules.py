"""The simulator's yaw, ROI and mount rules against ArduCopter's (and PX4's) firmware,
stepped by hand (deterministic, no MAVSDK): what each mission item does to the heading
and the gimbal on each simulated ArduCopter version (sim.personality.ARDUPILOT_VERSIONS).

Firmware rules checked (file / function):
- a waypoint start resets the yaw mode to WP_YAW_BEHAVIOR's default unless an ROI is
  active; 4.x also keeps a CONDITION_YAW heading when WP_YAW_BEHAVIOR = 0
  (3.x ``Copter::auto_wp_start``, master ``ModeAuto::wp_start``);
- DO_SET_ROI: a vehicle whose mount cannot pan turns toward the ROI every loop and the
  mount points at it (``AutoYaw::set_roi``, ``roi_yaw``, ``AP_Mount_Backend::
  calc_angle_to_location``); a panning mount turns instead of the vehicle; the zero
  location clears it; entering AUTO clears it (``ModeAuto::init``); DO_SET_ROI_LOCATION
  exists only from 4.x (``ModeAuto::start_command``);
- DO_MOUNT_CONTROL's yaw on a pitch-only mount: 3.x ignores it, 3.6-4.5 turn the vehicle
  to it as a heading, master by it (``do_mount_control``);
- CONDITION_YAW's rate is honoured (capped at ATC_SLEW_YAW) on 4.x only;
- NAV_WAYPOINT's hold is whole seconds (AP_Mission ``cmd.p1``, ``verify_nav_wp``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sim_testkit import next_base_port, offset

from sim.config import VehicleConfig
from sim.mission_item import MissionItem
from sim.personality import ARDUPILOT_VERSIONS
from sim.pointmass import heading_to_deg, wrap_deg
from sim.vehicle import SimVehicle

pytestmark = pytest.mark.timeout(60)

HOME = (47.0, 8.0, 400.0)
DT = 0.05
ROI, ROI_LOC, MOUNT, YAW, WP, PHOTO = 201, 195, 205, 115, 16, 203


def vehicle(items, *, version="4.5", pan=False, mount=True, **cfg) -> SimVehicle:
    yaw_lim = 180.0 if pan else 0.0
    v = SimVehicle(1, home=HOME, gcs_port=next_base_port(1),
                   config=VehicleConfig(autopilot="ardupilot", ardupilot_version=version, mount=mount,
                                        gimbal_yaw_min_deg=-yaw_lim, gimbal_yaw_max_deg=yaw_lim, **cfg),
                   rng=np.random.default_rng(0))
    seqd = [MissionItem(0, 0, 16, x=int(HOME[0] * 1e7), y=int(HOME[1] * 1e7), z=HOME[2])]
    for it in items:
        seqd.append(MissionItem(len(seqd), it.frame, it.command, param1=it.param1, param2=it.param2,
                                param3=it.param3, param4=it.param4, x=it.x, y=it.y, z=it.z))
    v.store.lists[0] = seqd
    v._on_list_changed(0)
    return v


def step(v: SimVehicle, sim_s: float) -> None:
    for _ in range(int(round(sim_s / DT))):
        v._step(DT)
        v.sim_time_s += DT


def start(v: SimVehicle) -> None:
    assert v.arm() == mavlink.MAV_RESULT_ACCEPTED
    assert v.set_mode("AUTO") == mavlink.MAV_RESULT_ACCEPTED


def run_to_end(v: SimVehicle, max_s: float = 400.0) -> None:
    t = 0.0
    while t < max_s and not v.executor.complete:
        step(v, DT)
        t += DT


def wp(north: float, east: float, alt: float, hold: float = 0.0) -> MissionItem:
    lat, lon = offset(HOME, north, east)
    return MissionItem(0, 3, WP, param1=hold, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=alt)


def roi(north: float, east: float, alt: float, command: int = ROI) -> MissionItem:
    lat, lon = offset(HOME, north, east)
    return MissionItem(0, 3, command, param1=3.0, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=alt)


def roi_clear() -> MissionItem:
    return MissionItem(0, 3, ROI)


def cond_yaw(heading: float, rate: float = 0.0) -> MissionItem:
    return MissionItem(0, 2, YAW, param1=heading, param2=rate)


def mount(pitch: float, yaw: float = 0.0) -> MissionItem:
    return MissionItem(0, 2, MOUNT, param1=pitch, param3=yaw, z=2.0)


def photo() -> MissionItem:
    return MissionItem(0, 2, PHOTO, x=1)


def speed(v: float = 5.0) -> MissionItem:
    return MissionItem(0, 2, 178, param1=1.0, param2=v, param3=-1.0)


def takeoff(alt: float = 10.0) -> MissionItem:
    return MissionItem(0, 3, 22, z=alt)


def bearing_to(v: SimVehicle, north: float, east: float) -> float:
    e, n = v._enu(*offset(HOME, north, east))
    return heading_to_deg(e - v.pm.e_m, n - v.pm.n_m)


def land() -> MissionItem:
    return MissionItem(0, 3, 21)


# ------------------------------------------------------------------ waypoint start
@pytest.mark.parametrize("version", ARDUPILOT_VERSIONS)
@pytest.mark.parametrize("wp_yaw_behavior", [0, 2])
def test_a_waypoint_start_resets_a_condition_yaw_heading_but_not_an_roi(version, wp_yaw_behavior):
    """A heading set once (the pre-issue-13 dialect) and an ROI set once, then two more
    waypoints with a photo each: only the ROI is still steering at the last photo (and,
    on 4.x with WP_YAW_BEHAVIOR = 0, the CONDITION_YAW heading)."""
    east_legs = [wp(0.0, 40.0, 10.0, hold=2), photo(), wp(0.0, 80.0, 10.0, hold=2), photo()]
    yaw_once = vehicle([takeoff(), cond_yaw(0.0), wp(0.0, 0.0, 10.0, hold=3), *east_legs], version=version)
    roi_once = vehicle([takeoff(), roi(200.0, 40.0, 10.0), wp(0.0, 0.0, 10.0, hold=3), *east_legs], version=version)
    for v in (yaw_once, roi_once):
        v.settings.wp_yaw_behavior = wp_yaw_behavior
        start(v)
        run_to_end(v)
        assert len(v.photos) == 2
    kept = wp_yaw_behavior == 0 and version != "3.5"
    last = yaw_once.photos[-1].heading_deg
    if kept:
        assert abs(wrap_deg(last - 0.0)) < 1.0
    elif wp_yaw_behavior == 2:  # reset to face the next waypoint: east
        assert abs(wrap_deg(last - 90.0)) < 1.0
    # the ROI steers through both waypoint starts: the photos face it from where they are taken
    for ph, east in zip(roi_once.photos, (40.0, 80.0)):
        want = heading_to_deg(0.0, 200.0) if east == 40.0 else math.degrees(math.atan2(40.0 - 80.0, 200.0)) % 360
        assert abs(wrap_deg(ph.heading_deg - want)) < 1.0, (ph.heading_deg, want)


# ------------------------------------------------------------------ ROI
@pytest.mark.parametrize("version", ARDUPILOT_VERSIONS)
def test_an_roi_turns_a_pitch_only_vehicle_and_points_its_mount(version):
    v = vehicle([takeoff(20.0), roi(30.0, 30.0, 0.0), wp(0.0, 0.0, 20.0, hold=4), photo()], version=version)
    start(v)
    run_to_end(v)
    (ph,) = v.photos
    assert abs(wrap_deg(ph.heading_deg - 45.0)) < 0.5
    assert ph.gimbal_yaw_deg == 0.0
    want_pitch = -math.degrees(math.atan2(20.0, math.hypot(30.0, 30.0)))
    assert ph.gimbal_pitch_deg == pytest.approx(want_pitch, abs=0.5)


def test_a_panning_mount_turns_to_the_roi_instead_of_the_vehicle():
    v = vehicle([takeoff(20.0), roi(30.0, 30.0, 20.0), wp(0.0, 0.0, 20.0, hold=4), photo()], pan=True)
    start(v)
    run_to_end(v)
    (ph,) = v.photos
    assert abs(wrap_deg(ph.heading_deg + ph.gimbal_yaw_deg - 45.0)) < 0.5
    assert abs(ph.gimbal_yaw_deg) > 10.0  # the gimbal did the turning


def test_without_a_mount_an_roi_still_turns_the_vehicle_and_mount_items_are_ignored():
    v = vehicle([takeoff(20.0), mount(-45.0), roi(0.0, -30.0, 20.0), wp(0.0, 0.0, 20.0, hold=4), photo()],
                mount=False)
    start(v)
    run_to_end(v)
    (ph,) = v.photos
    assert abs(wrap_deg(ph.heading_deg - 270.0)) < 0.5
    assert ph.gimbal_pitch_deg == 0.0


@pytest.mark.parametrize("version", ARDUPILOT_VERSIONS)
def test_the_zero_location_clears_the_roi(version):
    v = vehicle([takeoff(), roi(0.0, 100.0, 10.0), wp(0.0, 0.0, 10.0, hold=3), photo(),
                 roi_clear(), wp(50.0, 0.0, 10.0, hold=3), photo()], version=version)
    start(v)
    run_to_end(v)
    first, second = v.photos
    assert abs(wrap_deg(first.heading_deg - 90.0)) < 0.5
    # cleared: back to WP_YAW_BEHAVIOR's default (2), facing the leg flown (north)
    assert abs(wrap_deg(second.heading_deg - 0.0)) < 0.5
    assert v._roi_enu is None and v._mount_mode != "gps"


def test_entering_auto_clears_an_roi_left_from_before():
    v = vehicle([takeoff(), roi(0.0, 100.0, 10.0), wp(0.0, 0.0, 10.0, hold=2)])
    v.settings.wp_yaw_behavior = 0
    start(v)
    run_to_end(v)
    assert v._yaw_mode == "roi"
    assert v.set_mode("LOITER") == mavlink.MAV_RESULT_ACCEPTED
    v.executor.set_current(1)
    assert v.set_mode("AUTO") == mavlink.MAV_RESULT_ACCEPTED
    assert v._yaw_mode == "hold"


@pytest.mark.parametrize("version, known", [("3.5", False), ("4.5", True), ("master", True)])
def test_do_set_roi_location_exists_from_4x(version, known):
    v = vehicle([takeoff(), roi(0.0, 100.0, 10.0, command=ROI_LOC), wp(0.0, 0.0, 10.0, hold=3), photo()],
                version=version)
    v.settings.wp_yaw_behavior = 0
    start(v)
    run_to_end(v)
    assert (v._roi_enu is not None) is known
    assert (abs(wrap_deg(v.photos[0].heading_deg - 90.0)) < 0.5) is known


@pytest.mark.parametrize("kind", ["long", "int"])
def test_do_set_roi_as_a_command(kind):
    """COMMAND_LONG (degrees, altitude above home) and COMMAND_INT (degE7, its frame)."""
    v = vehicle([])
    lat, lon = offset(HOME, 0.0, 50.0)
    if kind == "long":
        m = mavlink.MAVLink_command_long_message(1, 1, ROI, 0, 0, 0, 0, 0, lat, lon, 25.0)
    else:
        m = mavlink.MAVLink_command_int_message(1, 1, 3, ROI, 0, 0, 0, 0, 0, 0,
                                                int(round(lat * 1e7)), int(round(lon * 1e7)), 25.0)
    m._header = mavlink.MAVLink_header(m.id, srcSystem=255, srcComponent=190)
    v._command(m, 0.0)
    assert v._roi_enu == pytest.approx((50.0, 0.0, 25.0), abs=0.2)  # offset() is flat-earth
    assert v._yaw_mode == "roi" and v._mount_mode == "gps"
    v.stop()


# ------------------------------------------------------------------ DO_MOUNT_CONTROL
@pytest.mark.parametrize("version, want", [("3.5", None), ("4.5", 0.0), ("master", 90.0)])
def test_do_mount_control_yaw_on_a_pitch_only_mount(version, want):
    """Yaw 0 after a CONDITION_YAW to east: 3.x keeps east (no vehicle yaw), 3.6-4.5 turn
    to north (an absolute heading), master keeps east (an offset of 0). The mount item
    runs after the waypoint start (a speed item is the first DO item, as in the dialect)."""
    v = vehicle([takeoff(), cond_yaw(90.0), wp(0.0, 0.0, 10.0, hold=4), speed(), mount(-30.0, 0.0),
                 wp(0.0, 0.0, 10.0, hold=6), photo()], version=version)
    v.settings.wp_yaw_behavior = 0
    start(v)
    run_to_end(v)
    (ph,) = v.photos
    assert ph.gimbal_pitch_deg == pytest.approx(-30.0, abs=0.5)
    expect = 90.0 if want is None else want
    assert abs(wrap_deg(ph.heading_deg - expect)) < 1.0, ph.heading_deg


@pytest.mark.parametrize("version", ARDUPILOT_VERSIONS)
def test_a_mount_command_takes_the_mount_out_of_gps_point(version):
    v = vehicle([takeoff(20.0), roi(30.0, 0.0, 0.0), mount(-10.0), wp(0.0, 0.0, 20.0, hold=4), photo()],
                version=version)
    start(v)
    run_to_end(v)
    assert v.photos[0].gimbal_pitch_deg == pytest.approx(-10.0, abs=0.5)


# ------------------------------------------------------------------ CONDITION_YAW, hold
@pytest.mark.parametrize("version, honoured", [("3.5", False), ("4.5", True), ("master", True)])
def test_condition_yaw_rate_is_capped_at_atc_slew_yaw_on_4x_and_ignored_on_3x(version, honoured):
    v = vehicle([takeoff(), cond_yaw(90.0, rate=10.0), wp(0.0, 0.0, 10.0, hold=20)], version=version,
                yaw_rate_deg_s=40.0)
    start(v)
    while v.executor.current < 3:
        step(v, DT)
    h0, t0 = v.heading_deg, v.sim_time_s
    step(v, 1.0)
    rate = wrap_deg(v.heading_deg - h0) / (v.sim_time_s - t0)
    assert rate == pytest.approx(10.0 if honoured else 40.0, rel=0.05)
    v.stop()


@pytest.mark.parametrize("hold", [1.0, 2.7])
def test_an_ardupilot_hold_counts_whole_seconds(hold):
    v = vehicle([takeoff(), wp(0.0, 0.0, 10.0, hold=hold), photo()])
    start(v)
    run_to_end(v)
    st_arrived = v.photos[0].time_s
    # the photo is taken int(hold) seconds after arrival (0.05 s steps)
    v2 = vehicle([takeoff(), wp(0.0, 0.0, 10.0, hold=0.0), photo()])
    start(v2)
    run_to_end(v2)
    assert st_arrived - v2.photos[0].time_s == pytest.approx(int(hold), abs=0.11)
    v.stop()
    v2.stop()


# ------------------------------------------------------------------ pause and resume
def _command_long(v: SimVehicle, command: int, params) -> int:
    m = mavlink.MAVLink_command_long_message(1, 1, command, 0, *params)
    m._header = mavlink.MAVLink_header(m.id, srcSystem=255, srcComponent=190)
    v._command(m, 0.0)
    return v._cmd_cache[command][0]


@pytest.mark.parametrize("version", ARDUPILOT_VERSIONS)
@pytest.mark.parametrize("resend", [False, True])
def test_a_resume_drops_the_roi_unless_it_is_sent_again(version, resend):
    """Paused mid-leg and resumed: re-entering AUTO clears the ROI and restarts the leg's
    NAV item (its waypoint start: WP_YAW_BEHAVIOR's default, face the waypoint), and the
    mount left GPS-point mode on leaving AUTO; the DO items already run are not run again
    (AP_Mission::resume). The ROI sent again as a command (mission.flight.reaim) restores it."""
    v = vehicle([takeoff(20.0), wp(0.0, 0.0, 20.0, hold=2), speed(), roi(60.0, 40.0, 0.0),
                 wp(60.0, 0.0, 20.0, hold=4), photo()], version=version)
    start(v)
    while not (v.executor.current == 5 and v.pm.n_m > 25.0):
        step(v, DT)
    assert v.set_mode("LOITER") == mavlink.MAV_RESULT_ACCEPTED
    step(v, 2.0)
    assert v.set_mode("AUTO") == mavlink.MAV_RESULT_ACCEPTED
    if resend:
        lat, lon = offset(HOME, 60.0, 40.0)
        assert _command_long(v, ROI, (3, 0, 0, 0, lat, lon, 0.0)) == mavlink.MAV_RESULT_ACCEPTED
    run_to_end(v)
    (ph,) = v.photos
    want_heading = 90.0  # from (60, 0) toward (60, 40): east
    want_pitch = -math.degrees(math.atan2(20.0, 40.0))
    if resend:
        assert abs(wrap_deg(ph.heading_deg - want_heading)) < 0.5
        assert ph.gimbal_pitch_deg == pytest.approx(want_pitch, abs=0.5)
    else:
        assert abs(wrap_deg(ph.heading_deg - want_heading)) > 20.0  # facing the leg flown (north)
