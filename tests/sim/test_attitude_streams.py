"""The simulator's attitude streams and message intervals against MAVLink's definitions
(common.xml), driven by a bare pymavlink ground station: SET_MESSAGE_INTERVAL /
GET_MESSAGE_INTERVAL, ATTITUDE_QUATERNION (off by default on ArduPilot, streamed by
PX4), its quaternion against ATTITUDE's Euler angles (pymavlink's own quaternion class
as the independent judge) and against the simulator's truth, and CAMERA_IMAGE_CAPTURED.q
as the camera's earth-frame attitude."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.quaternion import Quaternion

from sim.config import VehicleConfig
from sim.vehicle import SimVehicle
from sim_testkit import BareGcs, next_base_port

M = mavlink
pytestmark = pytest.mark.timeout(30)
HOME = (47.0, 8.0, 400.0)


@pytest.fixture(params=["ardupilot", "px4"])
def vehicle_and_gcs(request):
    port = next_base_port(1)
    gcs = BareGcs(port)
    v = SimVehicle(1, home=HOME, gcs_port=port, config=VehicleConfig(autopilot=request.param)).start()
    gcs.collect(0.3, set())  # learn the vehicle's address from its heartbeats
    yield request.param, v, gcs
    v.stop()
    gcs.close()


def _ack(gcs: BareGcs, command: int, msgs: list) -> int:
    acks = [m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == command]
    assert acks, f"no COMMAND_ACK for {command}"
    return acks[-1].result


def _interval_us(gcs: BareGcs, msg_id: int) -> tuple[int, int]:
    gcs.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, msg_id)
    got = gcs.collect(0.3, {"MESSAGE_INTERVAL", "COMMAND_ACK"})
    reply = [m for m in got if m.get_type() == "MESSAGE_INTERVAL" and m.message_id == msg_id]
    assert reply, "no MESSAGE_INTERVAL"
    return reply[-1].interval_us, _ack(gcs, M.MAV_CMD_GET_MESSAGE_INTERVAL, got)


def test_attitude_quaternion_follows_each_autopilots_default_and_the_interval_asked(vehicle_and_gcs):
    autopilot, v, gcs = vehicle_and_gcs
    q_id = M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
    before = gcs.collect(0.5, {"ATTITUDE_QUATERNION", "ATTITUDE"})
    n_q = sum(1 for m in before if m.get_type() == "ATTITUDE_QUATERNION")
    assert sum(1 for m in before if m.get_type() == "ATTITUDE") >= 3  # both stream ATTITUDE
    interval, res = _interval_us(gcs, q_id)
    if autopilot == "ardupilot":  # SRn_EXTRA1 has ATTITUDE only: the quaternion is off
        assert n_q == 0 and interval == -1 and res == M.MAV_RESULT_ACCEPTED
    else:  # PX4 streams it by default at the attitude rate
        assert n_q >= 3 and interval == int(round(1e6 / v._rate(30)))
    # ask for 20 Hz: ACCEPTED, and it streams at about that (wall-clock) rate
    gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, q_id, 50_000)
    got = gcs.collect(0.2, {"COMMAND_ACK"})
    assert _ack(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, got) == M.MAV_RESULT_ACCEPTED
    t0 = time.monotonic()
    qs = gcs.collect(1.0, {"ATTITUDE_QUATERNION"})
    rate = len(qs) / (time.monotonic() - t0)
    assert 12 <= rate <= 24, rate
    assert _interval_us(gcs, q_id) == (50_000, M.MAV_RESULT_ACCEPTED)
    # -1 disables it, 0 restores the autopilot's default
    gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, q_id, -1)
    gcs.collect(0.2, set())
    assert gcs.collect(0.4, {"ATTITUDE_QUATERNION"}) == []
    assert _interval_us(gcs, q_id)[0] == -1
    gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, q_id, 0)
    gcs.collect(0.2, set())
    n_default = len(gcs.collect(0.5, {"ATTITUDE_QUATERNION"}))
    assert (n_default == 0) if autopilot == "ardupilot" else (n_default >= 3)


def test_unknown_message_interval_is_refused_as_the_autopilots_do(vehicle_and_gcs):
    _, v, gcs = vehicle_and_gcs
    gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 100_000)
    assert _ack(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, gcs.collect(0.3, {"COMMAND_ACK"})) == M.MAV_RESULT_UNSUPPORTED
    # ArduPilot's handle_command_get_message_interval: interval 0 ("not available"), FAILED
    assert _interval_us(gcs, 9999) == (0, M.MAV_RESULT_FAILED)


def test_quaternion_is_the_attitude_of_attitude_and_of_the_truth(vehicle_and_gcs):
    """ATTITUDE_QUATERNION q1..q4 = w x y z of body FRD -> NED (common.xml), the same
    rotation as ATTITUDE's roll, pitch, yaw; both at the truth of their time_boot_ms."""
    _, v, gcs = vehicle_and_gcs
    gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 40_000)
    with v._lock:  # the test drives the vehicle's heading directly: a known truth
        v.pm.heading_deg = 237.5
        t_set_ms = v.sim_time_s * 1000
    # messages of a later simulated instant (one sent at the instant of the change may
    # carry the heading before it: the change happened between two steps, not in one)
    got = [m for m in gcs.collect(0.8, {"ATTITUDE_QUATERNION", "ATTITUDE"}) if m.time_boot_ms > t_set_ms + 1]
    truth = {round(s.time_s * 1000): s for s in v.truth.samples()}
    quats = [m for m in got if m.get_type() == "ATTITUDE_QUATERNION"]
    eulers = {m.time_boot_ms: m for m in got if m.get_type() == "ATTITUDE"}
    assert len(quats) >= 5
    matched = 0
    for m in quats:
        q = [m.q1, m.q2, m.q3, m.q4]
        assert math.isclose(sum(c * c for c in q), 1.0, abs_tol=1e-5)
        assert list(m.repr_offset_q) == [0.0, 0.0, 0.0, 0.0]  # "not supported"
        roll, pitch, yaw = (math.degrees(a) for a in Quaternion(q).euler)
        e = eulers.get(m.time_boot_ms)
        if e is not None:
            assert roll == pytest.approx(math.degrees(e.roll), abs=1e-3)
            assert pitch == pytest.approx(math.degrees(e.pitch), abs=1e-3)
            assert yaw == pytest.approx(math.degrees(e.yaw), abs=1e-3)
        s = truth.get(m.time_boot_ms)
        if s is not None and m.time_boot_ms > 0:
            matched += 1
            assert (yaw - s.heading_deg + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-3)
            assert s.heading_deg == pytest.approx(237.5)
    assert matched >= 3


def test_request_message_sends_one_attitude_quaternion(vehicle_and_gcs):
    autopilot, v, gcs = vehicle_and_gcs
    if autopilot == "px4":
        gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, -1)
        gcs.collect(0.3, set())
    gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION)
    got = gcs.collect(0.4, {"ATTITUDE_QUATERNION", "COMMAND_ACK"})
    assert _ack(gcs, M.MAV_CMD_REQUEST_MESSAGE, got) == M.MAV_RESULT_ACCEPTED
    assert sum(1 for m in got if m.get_type() == "ATTITUDE_QUATERNION") == 1


def test_camera_image_captured_q_is_the_cameras_earth_frame_attitude():
    """q rotates the camera frame (x the optical axis) into NED: yaw = heading + gimbal
    yaw, pitch = gimbal pitch (the gimbal holds it level in roll and pitch)."""
    port = next_base_port(1)
    gcs = BareGcs(port)
    v = SimVehicle(1, home=HOME, gcs_port=port, config=VehicleConfig(autopilot="px4")).start()
    try:
        gcs.collect(0.3, set())
        with v._lock:
            v.pm.heading_deg = 300.0
        gcs.command(M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, -35.0, 50.0, math.nan, math.nan, 0)
        gcs.collect(1.2, set())  # the gimbal slews at 90 deg/s
        gcs.command(M.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 0)
        got = gcs.collect(0.4, {"CAMERA_IMAGE_CAPTURED"})
        assert len(got) == 1
        photo = v.photos[-1]
        q = list(got[0].q)
        assert q == pytest.approx(photo.camera_q_wxyz, abs=1e-6)
        roll, pitch, yaw = (math.degrees(a) for a in Quaternion(q).euler)
        assert roll == pytest.approx(0.0, abs=1e-3)
        assert pitch == pytest.approx(-35.0, abs=0.1)
        assert yaw % 360 == pytest.approx(350.0, abs=0.1)  # 300 + 50
        assert photo.bearing_deg == pytest.approx(350.0, abs=0.1)
        # the optical axis (camera x) in NED: north-west-ish and down
        axis = Quaternion(q).transform([1.0, 0.0, 0.0])
        assert axis[2] == pytest.approx(math.sin(math.radians(35.0)), abs=1e-3)  # down
        assert math.degrees(math.atan2(axis[1], axis[0])) % 360 == pytest.approx(350.0, abs=0.1)
    finally:
        v.stop()
        gcs.close()
