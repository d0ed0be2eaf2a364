"""ArduPilot's photo report, CAMERA_FEEDBACK, turned into the photo record
(mission.flight.camera_capture, mission.flight.photo_feed): the decoding (the vehicle's
yaw plus the gimbal's angles, yaw ranges, straight down, no gimbal, the boot clock from
SYSTEM_TIME, the gimbal status nearest the shot, duplicates across sources); then a
photo mission flown by the real MAVSDK on the simulated ArduCopter of each firmware
generation whose photo and gimbal reports differ (3.5: the Solo, pitch-only gimbal,
MOUNT_STATUS; 4.5: a pan gimbal, GIMBAL_DEVICE_ATTITUDE_STATUS; master reports as 4.5),
every record against the simulator's own photo records."""

from __future__ import annotations

import asyncio
import math

import pytest
from pymavlink.quaternion import Quaternion

from mission.flight.attitude_feed import AttitudeFeed
from mission.flight.camera_capture import (
    BootClock,
    GimbalHistory,
    GimbalSample,
    gimbal_from_status,
    photo_from_feedback,
)
from mission.flight.photo_feed import PhotoFeed
from mission.flight.vehicles import Vehicle, configure_executor
from mission.formats.plan_items import PlanItem
from mission.telemetry.attitude import quat_from_euler_deg, wrap180

UTC0_US = 1_765_000_000_000_000  # a GPS/UTC time at boot
FEEDBACK = {"message_name": "CAMERA_FEEDBACK", "time_usec": UTC0_US + 42_250_000, "cam_idx": 0, "img_idx": 3,
            "lat": 473977419, "lng": 85455938, "alt_msl": 512.5, "alt_rel": 24.75,
            "roll": 4.0, "pitch": -3.0, "yaw": -170.0, "foc_len": 0.0, "flags": 0, "completed_captures": 0}


def _axis_bearing_elevation(q) -> tuple[float, float]:
    """Compass bearing and elevation (deg) of the optical axis (camera x) in NED, by
    pymavlink's own quaternion class (an independent judge of the convention)."""
    n, e, d = Quaternion(list(q)).transform([1.0, 0.0, 0.0])
    return math.degrees(math.atan2(e, n)) % 360.0, math.degrees(math.atan2(-d, math.hypot(n, e)))


def test_feedback_camera_is_the_vehicles_yaw_with_the_gimbals_pitch():
    g = GimbalSample(pitch_deg=-30.0, yaw_deg=0.0, vehicle_time_s=42.2, received_s=0.0)
    ph = photo_from_feedback(FEEDBACK, gimbal=g, vehicle_time_s=42.25, default_index=0)
    assert ph.source == "camera_feedback"
    assert (ph.index, ph.lat_deg, ph.lon_deg) == (3, 47.3977419, 8.5455938)
    assert (ph.alt_amsl_m, ph.rel_alt_m, ph.vehicle_time_s, ph.success) == (512.5, 24.75, 42.25, True)
    # yaw -170 (4.x's range) is bearing 190; the vehicle's roll and pitch do not tilt the camera
    assert ph.camera_heading_deg == pytest.approx(190.0, abs=1e-6)
    assert (ph.camera_pitch_deg, ph.camera_roll_deg) == (pytest.approx(-30.0, abs=1e-6), pytest.approx(0.0, abs=1e-6))
    assert _axis_bearing_elevation(ph.camera_q_ned) == (pytest.approx(190.0, abs=1e-6), pytest.approx(-30.0, abs=1e-6))
    assert (ph.gimbal_pitch_deg, ph.gimbal_yaw_deg) == (-30.0, 0.0)


def test_feedback_adds_a_panning_gimbals_yaw_to_the_vehicles():
    g = GimbalSample(pitch_deg=-10.0, yaw_deg=50.0, vehicle_time_s=None, received_s=0.0)
    ph = photo_from_feedback({**FEEDBACK, "yaw": 300.0}, gimbal=g, vehicle_time_s=None, default_index=0)  # 3.x range
    assert ph.camera_heading_deg == pytest.approx(350.0, abs=1e-6)
    assert _axis_bearing_elevation(ph.camera_q_ned) == (pytest.approx(350.0, abs=1e-6), pytest.approx(-10.0, abs=1e-6))
    assert ph.gimbal_yaw_deg == 50.0 and ph.vehicle_time_s is None
    # straight down the bearing is the image's top edge: still nose + gimbal yaw
    g = GimbalSample(pitch_deg=-90.0, yaw_deg=-20.0, vehicle_time_s=None, received_s=0.0)
    ph = photo_from_feedback({**FEEDBACK, "yaw": 10.0}, gimbal=g, vehicle_time_s=None, default_index=0)
    assert ph.camera_pitch_deg == pytest.approx(-90.0, abs=1e-6)
    assert ph.camera_heading_deg == pytest.approx(350.0, abs=1e-3)


def test_feedback_without_a_gimbal_is_the_vehicles_attitude():
    ph = photo_from_feedback(FEEDBACK, gimbal=None, vehicle_time_s=None, default_index=0)
    want = quat_from_euler_deg(4.0, -3.0, -170.0)
    assert ph.camera_q_ned == pytest.approx(tuple(want), abs=1e-9)
    assert math.isnan(ph.gimbal_pitch_deg) and math.isnan(ph.gimbal_yaw_deg)


def test_the_boot_clock_from_system_time():
    clock = BootClock()
    assert clock.boot_s(FEEDBACK["time_usec"]) is None  # no SYSTEM_TIME yet
    clock.update({"time_unix_usec": 0, "time_boot_ms": 5000})  # no GPS time yet: ignored
    assert clock.offset_us is None
    clock.update({"time_unix_usec": UTC0_US + 40_000_000, "time_boot_ms": 40_000})
    assert clock.boot_s(FEEDBACK["time_usec"]) == pytest.approx(42.25, abs=1e-9)
    assert clock.boot_s(0) is None


def test_gimbal_status_decoding_and_the_gimbal_at_a_shot():
    mount = gimbal_from_status({"message_name": "MOUNT_STATUS", "pointing_a": -4512, "pointing_b": 0,
                                "pointing_c": 35000}, vehicle_yaw_deg=0.0)
    assert mount == (0.0, -45.12, pytest.approx(-10.0), None)
    q = [float(c) for c in quat_from_euler_deg(0.0, -20.0, 130.0)]
    body = gimbal_from_status({"message_name": "GIMBAL_DEVICE_ATTITUDE_STATUS", "q": q, "flags": 12,
                               "time_boot_ms": 1500}, vehicle_yaw_deg=100.0)
    assert body == (pytest.approx(0.0, abs=1e-9), pytest.approx(-20.0), pytest.approx(130.0), 1.5)
    earth = gimbal_from_status({"message_name": "GIMBAL_DEVICE_ATTITUDE_STATUS", "q": q, "flags": 2048,
                                "time_boot_ms": 1500}, vehicle_yaw_deg=100.0)
    assert earth[2] == pytest.approx(30.0)  # earth-frame yaw made relative to the nose
    assert gimbal_from_status({"message_name": "GIMBAL_DEVICE_ATTITUDE_STATUS", "q": [math.nan] * 4},
                              vehicle_yaw_deg=0.0) is None

    h = GimbalHistory()
    for t, pitch in ((10.0, -5.0), (11.0, -30.0), (12.0, -60.0)):
        h.add(GimbalSample(pitch, 0.0, t, received_s=t / 10))
    assert h.at(11.4, received_s=9.0).pitch_deg == -30.0  # the latest before, on the autopilot's clock
    assert h.at(12.5, received_s=0.0).pitch_deg == -60.0
    assert h.at(9.5, received_s=0.0).pitch_deg == -5.0  # none before: the nearest
    assert h.at(14.0, received_s=0.0).pitch_deg == -60.0  # none in the second before: the nearest
    assert h.at(None, received_s=1.15).pitch_deg == -30.0  # by arrival
    assert h.has_after(12.0, 0.0) and not h.has_after(12.1, 5.0)


def test_a_feedback_waits_for_the_gimbal_after_the_shot_and_a_second_report_is_dropped():
    feed, att = PhotoFeed(feedback_wait_s=1.0), AttitudeFeed()
    feed.on_system_time({"time_unix_usec": UTC0_US, "time_boot_ms": 0})
    kw = {"gimbal_pitch_deg": math.nan, "gimbal_yaw_deg": math.nan}
    feed.on_gimbal(-10.0, 0.0, vehicle_time_s=41.0, now_s=100.0)
    feed.on_feedback(FEEDBACK, now_s=100.1)  # the shot at 42.25 s
    assert feed.release(att, 100.2, **kw) == []  # waits for the status after the shot
    feed.on_gimbal(-20.0, 0.0, vehicle_time_s=42.0, now_s=100.2)
    assert feed.release(att, 100.2, **kw) == []
    feed.on_gimbal(-35.0, 0.0, vehicle_time_s=42.5, now_s=100.3)  # moving on after the shot
    (ph,) = feed.release(att, 100.3, **kw)
    assert ph.camera_pitch_deg == pytest.approx(-20.0) and ph.vehicle_time_s == pytest.approx(42.25)
    # the same shot again, and from a camera component with its own numbering: dropped
    feed.on_feedback(FEEDBACK, now_s=100.4)
    q = [float(c) for c in quat_from_euler_deg(0.0, -35.0, 190.0)]
    feed.on_captured({"time_boot_ms": 42_251, "image_index": 2, "q": q, "lat": FEEDBACK["lat"],
                      "lon": FEEDBACK["lng"], "alt": 512_500, "relative_alt": 24_750, "capture_result": 1}, 100.4)
    assert feed.release(att, 100.5, flush=True, **kw) == []
    # a later shot: recorded (after the wait, with the latest status)
    feed.on_feedback({**FEEDBACK, "img_idx": 4, "time_usec": UTC0_US + 50_000_000}, now_s=101.0)
    assert feed.release(att, 101.5, **kw) == []
    (ph,) = feed.release(att, 102.1, **kw)
    assert (ph.index, ph.camera_pitch_deg) == (4, pytest.approx(-35.0))
    assert len(feed.photos) == 2
    # without the boot clock, a camera's report of the same shot is matched by arrival
    feed2 = PhotoFeed()
    feed2.on_feedback({**FEEDBACK, "img_idx": 1}, now_s=5.0)
    feed2.on_captured({"time_boot_ms": 0, "image_index": 0, "q": q}, 5.02)
    feed2.on_captured({"time_boot_ms": 0, "image_index": 1, "q": q}, 9.0)  # a later shot
    got = feed2.release(att, 9.6, flush=True, **kw)
    assert [(p.source, p.index) for p in got] == [("camera_image_captured", 0), ("camera_image_captured", 1)]


# --- flown: the real MAVSDK against the simulated ArduCopter -----------------------------
SPEEDUP = 10.0
#: The photo record's camera attitude against the simulator's photo record, deg.
ATTITUDE_TOL_DEG = 0.5


def _item(seq: int, command: int, *, frame: int = 3, p=(0.0, 0.0, 0.0, 0.0), lat=0.0, lon=0.0, z=0.0) -> PlanItem:
    return PlanItem(seq=seq, frame=frame, command=command, current=int(seq == 0), param1=float(p[0]), param2=float(p[1]),
                    param3=float(p[2]), param4=float(p[3]), x=round(lat * 1e7), y=round(lon * 1e7),
                    z=float(z))


def _photo_mission(home, viewpoints) -> list[PlanItem]:
    """ArduCopter's photo layout: CONDITION_YAW and DO_MOUNT_CONTROL before the waypoint
    (held), DO_DIGICAM_CONTROL (shoot) after it; ``viewpoints``: (north_m, east_m,
    heading_deg, pitch_deg, gimbal_yaw_deg) at 10 m."""
    lat0, lon0, alt0 = home
    items = [_item(0, 16, frame=0, lat=lat0, lon=lon0, z=alt0), _item(1, 22, z=10.0)]
    for north, east, heading, pitch, gyaw in viewpoints:
        lat = lat0 + north / 111_320.0
        lon = lon0 + east / (111_320.0 * math.cos(math.radians(lat0)))
        for cmd, kw in ((115, {"frame": 2, "p": (heading, 0, 1, 0)}), (205, {"frame": 2, "p": (pitch, 0, gyaw, 0)}),
                        (16, {"p": (2.0, 0, 0, 0), "lat": lat, "lon": lon, "z": 10.0})):
            items.append(_item(len(items), cmd, **kw))
        items.append(PlanItem(seq=len(items), frame=2, command=203, x=1))  # p5 shoot = 1
    return items


@pytest.mark.timeout(90)
@pytest.mark.parametrize("version,pan", [("3.5", False), ("4.5", True)])
async def test_arducopter_photos_are_recorded_from_camera_feedback(version, pan, udp_base_port, capsys):
    from sim.config import VehicleConfig
    from sim.fleet import SimFleet

    gimbal = {} if pan else {"gimbal_yaw_min_deg": 0.0, "gimbal_yaw_max_deg": 0.0}  # the Solo's: pitch only
    cfg = VehicleConfig(ardupilot_version=version, **gimbal)
    viewpoints = [(12.0, 0.0, 200.0, -20.0, 40.0 if pan else 0.0), (12.0, 12.0, 75.0, -55.0, -30.0 if pan else 0.0)]
    configure_executor(1)
    with SimFleet(n=1, autopilot="ardupilot", speedup=SPEEDUP, base_port=udp_base_port(1), config=cfg) as fleet:
        sv = fleet.vehicles[0]
        v = Vehicle(fleet.connection_url(0), drone_id=1)
        await v.connect()
        try:
            await v.wait_for(lambda s: s.home_position_ok and math.isfinite(s.home_lat_deg), timeout_s=20,
                             what="home")
            await v.upload_mission(_photo_mission((v.state.home_lat_deg, v.state.home_lon_deg,
                                                   v.state.home_alt_amsl_m), viewpoints))
            await v.arm()
            await v.set_takeoff_altitude(10.0)
            await v.takeoff()
            await v.wait_for(lambda s: s.rel_alt_m > 9.0, timeout_s=30, what="take-off")
            await v.start_mission()
            await v.wait_for(lambda s: sv.camera.count == len(viewpoints), timeout_s=60, what="the photos")
            await v.wait_for(lambda s: s.photos == len(viewpoints), timeout_s=5, what="the photo records")
            await asyncio.sleep(0.5)  # nothing more comes
        finally:
            await v.close()
        truth = list(sv.photos)
    assert len(truth) == len(viewpoints) == len(v.photos)
    worst = 0.0
    for rec, ph in zip(v.photos, truth):
        assert rec.source == "camera_feedback"
        assert rec.index == ph.index + 1  # ArduPilot counts its images from 1
        assert rec.vehicle_time_s == pytest.approx(ph.time_s, abs=0.002)
        assert (rec.lat_deg, rec.lon_deg) == (pytest.approx(ph.lat, abs=2e-7), pytest.approx(ph.lon, abs=2e-7))
        assert rec.alt_amsl_m == pytest.approx(ph.alt, abs=0.01)
        err = max(abs(float(wrap180(rec.camera_heading_deg - ph.bearing_deg))),
                  abs(rec.camera_pitch_deg - ph.gimbal_pitch_deg), abs(rec.camera_roll_deg))
        assert err <= ATTITUDE_TOL_DEG, (version, rec, ph)
        worst = max(worst, err)
        assert abs(float(wrap180(rec.gimbal_yaw_deg - ph.gimbal_yaw_deg))) <= ATTITUDE_TOL_DEG
    if pan:  # the gimbal did turn the camera off the nose
        assert abs(truth[0].gimbal_yaw_deg) > 10.0
    with capsys.disabled():
        print(f"\n[camera_feedback {version}] {len(truth)} photos, camera attitude vs truth max {worst:.4f} deg "
              f"(bearings {', '.join(f'{p.bearing_deg:.1f}' for p in truth)}, "
              f"pitches {', '.join(f'{p.gimbal_pitch_deg:.1f}' for p in truth)})")
