"""The vehicle's attitude from what the autopilot sends (mission.flight.attitude_feed)
and the photo decoded from CAMERA_IMAGE_CAPTURED (mission.flight.camera_capture); then
the real MAVSDK against the simulator: ArduPilot's ATTITUDE alone, the quaternion once
asked for, the heading when neither attitude message comes, each against the
simulator's truth."""

from __future__ import annotations

import asyncio
import math

import pytest

from mission.flight.attitude_feed import Attitude, AttitudeFeed
from mission.flight.camera_capture import PendingCaptures, photo_from_capture
from mission.flight.vehicles import Vehicle, configure_executor
from mission.telemetry.attitude import quat_from_euler_deg, wrap180


def _q(r, p, y):
    return tuple(float(c) for c in quat_from_euler_deg(r, p, y))


def test_the_best_fresh_source_wins_and_a_silent_one_gives_way():
    feed = AttitudeFeed(stale_s=1.0)
    assert feed.offer(Attitude.from_heading(10.0, received_s=0.0))
    assert feed.offer(Attitude.from_euler(1.0, 2.0, 20.0, timestamp_us=1_000_000, received_s=0.1))
    assert not feed.offer(Attitude.from_heading(11.0, received_s=0.2))  # euler is fresh
    assert feed.offer(Attitude.from_quaternion(*_q(0.0, 0.0, 30.0), timestamp_us=1_100_000, received_s=0.3))
    assert not feed.offer(Attitude.from_euler(0.0, 0.0, 25.0, timestamp_us=1_200_000, received_s=0.4))
    assert feed.latest.source == "quaternion" and feed.latest.heading_deg == pytest.approx(30.0)
    # the quaternion stops: after stale_s the Euler attitude takes over, then the heading
    assert feed.offer(Attitude.from_euler(0.0, 0.0, 26.0, timestamp_us=2_500_000, received_s=1.31))
    assert not feed.offer(Attitude.from_heading(12.0, received_s=1.5))
    assert feed.offer(Attitude.from_heading(12.0, received_s=2.4))
    assert feed.latest.source == "heading" and feed.latest.vehicle_time_s is None
    assert not feed.offer(None)
    assert Attitude.from_quaternion(0.0, 0.0, 0.0, 0.0, timestamp_us=1, received_s=0.0) is None  # "unknown"
    assert Attitude.from_euler(math.nan, 0.0, 0.0, timestamp_us=1, received_s=0.0) is None


def test_samples_carry_the_attitude_and_the_autopilots_time():
    a = Attitude.from_quaternion(*_q(3.0, -4.0, -100.0), timestamp_us=12_345_000, received_s=5.0)
    assert (a.roll_deg, a.pitch_deg, a.heading_deg) == pytest.approx((3.0, -4.0, 260.0))
    assert a.vehicle_time_s == pytest.approx(12.345)
    e = Attitude.from_euler(3.0, -4.0, -100.0, timestamp_us=0, received_s=5.0)
    assert e.quat_ned == pytest.approx(a.quat_ned) and e.vehicle_time_s is None


def test_heading_at_the_autopilots_time_interpolates_across_north():
    feed = AttitudeFeed()
    for t, h in [(10.0, 350.0), (10.4, 10.0), (10.8, 30.0)]:
        feed.offer(Attitude.from_quaternion(*_q(0.0, 0.0, h), timestamp_us=int(t * 1e6), received_s=t))
    assert float(wrap180(feed.heading_at(10.2))) == pytest.approx(0.0, abs=1e-9)  # 350 -> 10 via north
    assert feed.heading_at(10.4) == pytest.approx(10.0)
    assert feed.heading_at(11.5) == pytest.approx(30.0)  # the latest, within 2 s
    assert feed.heading_at(20.0) is None  # too far from any sample
    assert feed.heading_at(None) == pytest.approx(30.0)
    # steady: only where the samples around the instant agree within 1 deg
    assert feed.steady_heading_at(10.2) is None and feed.steady_heading_at(10.4) == pytest.approx(10.0)
    feed.offer(Attitude.from_quaternion(*_q(0.0, 0.0, 30.5), timestamp_us=11_200_000, received_s=11.2))
    assert feed.steady_heading_at(11.0) == pytest.approx(30.25)
    assert feed.steady_heading_at(11.5) is None  # nothing after it yet


def test_photo_from_capture_takes_the_cameras_earth_frame_attitude():
    feed = AttitudeFeed()
    feed.offer(Attitude.from_quaternion(*_q(0.0, 0.0, 200.0), timestamp_us=41_000_000, received_s=1.0))
    fields = {"time_boot_ms": 41_000, "lat": 473977420, "lon": 85455940, "alt": 520_500,
              "relative_alt": 32_500, "q": list(_q(0.0, -25.0, 215.0)), "image_index": 7, "capture_result": 1}
    ph = photo_from_capture(fields, feed=feed, gimbal_pitch_deg=-90.0, gimbal_yaw_deg=99.0, default_index=0)
    assert (ph.index, ph.success, ph.vehicle_time_s) == (7, True, 41.0)
    assert (ph.lat_deg, ph.lon_deg, ph.alt_amsl_m, ph.rel_alt_m) == pytest.approx((47.397742, 8.545594, 520.5, 32.5))
    assert ph.camera_heading_deg == pytest.approx(215.0) and ph.camera_pitch_deg == pytest.approx(-25.0)
    assert ph.camera_roll_deg == pytest.approx(0.0, abs=1e-9)
    assert ph.gimbal_pitch_deg == pytest.approx(-25.0) and ph.gimbal_yaw_deg == pytest.approx(15.0)
    # no q (all zero: "unknown"): the gimbal's status, no camera attitude
    ph = photo_from_capture({**fields, "q": [0, 0, 0, 0]}, feed=feed, gimbal_pitch_deg=-30.0,
                            gimbal_yaw_deg=2.0, default_index=3)
    assert ph.camera_q_ned is None and math.isnan(ph.camera_heading_deg)
    assert (ph.gimbal_pitch_deg, ph.gimbal_yaw_deg) == (-30.0, 2.0)
    # straight down: the gimbal yaw is undefined, its status stands
    ph = photo_from_capture({**fields, "q": list(_q(0.0, -90.0, 215.0))}, feed=feed, gimbal_pitch_deg=-89.0,
                            gimbal_yaw_deg=4.0, default_index=0)
    assert ph.gimbal_yaw_deg == 4.0 and ph.camera_heading_deg == pytest.approx(215.0, abs=1e-3)


def test_a_capture_waits_for_the_attitude_after_the_shot():
    """The capture comes before the attitude sample that follows the shot: held until
    that sample, the nose heading at the shot is interpolated, not the one before."""
    feed, pending = AttitudeFeed(), PendingCaptures(wait_s=0.5)
    feed.offer(Attitude.from_quaternion(*_q(0.0, 0.0, 100.0), timestamp_us=10_000_000, received_s=1.0))
    shot = {"time_boot_ms": 10_200, "q": list(_q(0.0, -10.0, 110.0)), "image_index": 0}
    pending.add(shot, 1.01)
    assert pending.due(feed, 1.02) == [] and len(pending) == 1
    feed.offer(Attitude.from_quaternion(*_q(0.0, 0.0, 100.5), timestamp_us=10_400_000, received_s=1.03))
    (f,) = pending.due(feed, 1.03)
    ph = photo_from_capture(f, feed=feed, gimbal_pitch_deg=0.0, gimbal_yaw_deg=0.0, default_index=0)
    assert ph.gimbal_yaw_deg == pytest.approx(9.75)  # the nose at 100.25 deg at the shot
    # the vehicle turning across the shot: its heading there is a guess, the status stands
    feed.offer(Attitude.from_quaternion(*_q(0.0, 0.0, 130.0), timestamp_us=10_800_000, received_s=1.04))
    ph = photo_from_capture({**shot, "time_boot_ms": 10_600}, feed=feed, gimbal_pitch_deg=0.0, gimbal_yaw_deg=3.0,
                            default_index=0)
    assert ph.gimbal_yaw_deg == 3.0 and ph.camera_heading_deg == pytest.approx(110.0)
    # no later sample: released after wait_s, with the sample before; flush releases all
    pending.add({**shot, "time_boot_ms": 20_000}, 2.0)
    pending.add({**shot, "time_boot_ms": 20_100}, 2.1)
    assert pending.due(feed, 2.2) == []
    assert len(pending.due(feed, 2.55)) == 1 and len(pending.due(feed, 2.56, flush=True)) == 1
    # a feed without the autopilot's clock (heading only) has nothing to wait for
    heading_only = AttitudeFeed()
    heading_only.offer(Attitude.from_heading(100.0, received_s=0.0))
    pending.add(shot, 3.0)
    assert len(pending.due(heading_only, 3.0)) == 1


async def _wait_source(v: Vehicle, source: str, timeout_s: float = 10.0) -> None:
    await v.wait_for(lambda s: s.attitude_source == source, timeout_s=timeout_s, what=f"attitude from {source}")
    await asyncio.sleep(0.3)  # a few samples of that source


def _truth_heading_at(sim_vehicle, t_s: float) -> float:
    near = min(sim_vehicle.truth.samples(), key=lambda s: abs(s.time_s - t_s))
    assert abs(near.time_s - t_s) < 1e-3, "no truth sample at the autopilot's time"
    return near.heading_deg


@pytest.mark.timeout(60)
async def test_vehicle_attitude_from_what_arducopter_sends(udp_base_port):
    from sim.fleet import SimFleet

    configure_executor(1)
    with SimFleet(n=1, autopilot="ardupilot", speedup=5.0, base_port=udp_base_port(1)) as fleet:
        sv = fleet.vehicles[0]
        with sv._lock:  # a known, constant heading
            sv.pm.heading_deg = 123.4
        v = Vehicle(fleet.connection_url(0), drone_id=1)
        await v.connect()
        try:
            # ArduPilot streams ATTITUDE only: the Euler attitude, on the autopilot's clock
            await _wait_source(v, "euler")
            st = v.state
            assert st.yaw_deg == pytest.approx(_truth_heading_at(sv, st.attitude_time_s), abs=1e-3)
            # asked for, the quaternion comes and takes over
            await v.set_attitude_rate(10.0)
            await _wait_source(v, "quaternion")
            st = v.state
            assert st.yaw_deg == pytest.approx(_truth_heading_at(sv, st.attitude_time_s), abs=1e-3)
            assert st.yaw_deg == pytest.approx(123.4, abs=1e-3)
            # neither attitude message: the heading of GLOBAL_POSITION_INT (centidegrees)
            await v.set_attitude_rate(-1.0)
            await _wait_source(v, "heading")
            assert v.state.yaw_deg == pytest.approx(123.4, abs=0.01)
            assert (v.state.roll_deg, v.state.pitch_deg) == (0.0, 0.0)
        finally:
            await v.close()
