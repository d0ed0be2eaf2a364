"""The attitude conventions of the flight log (mission.telemetry.attitude): MAVLink's
body FRD -> NED quaternions, Foxglove's FLU -> ENU poses, the camera's axes; round
trips, pymavlink's own quaternion class as an independent judge, and the attitude and
photo records written and read back against their schemas."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from pymavlink.quaternion import Quaternion

from mission.errors import LogError
from mission.flight.attitude_feed import _euler_deg, _quat
from mission.telemetry import attitude as A
from mission.telemetry.reader import read_flight_log, validate_flight_log
from mission.telemetry.writer import FlightLogWriter

T0 = 1_700_000_000 * 10**9
RNG = np.random.default_rng(7)
#: (roll, pitch, yaw) in degrees, away from the +-90 deg pitch singularity
EULERS = np.column_stack([RNG.uniform(-60, 60, 40), RNG.uniform(-80, 80, 40), RNG.uniform(-179, 179, 40)])


@pytest.mark.parametrize("rpy", EULERS[:12].tolist(), ids=lambda r: "r{:.0f}p{:.0f}y{:.0f}".format(*r))
def test_euler_quaternion_convention_is_mavlinks(rpy):
    """pymavlink's Quaternion (MAVLink's own ZYX, w x y z) agrees both ways."""
    q = A.quat_from_euler_deg(*rpy)
    ref = Quaternion([math.radians(a) for a in rpy])
    assert q == pytest.approx(list(ref.q), abs=1e-9) or q == pytest.approx([-c for c in ref.q], abs=1e-9)
    assert [float(a) for a in A.euler_deg_from_quat(q)] == pytest.approx(rpy, abs=1e-7)
    assert [math.degrees(a) for a in Quaternion(list(q)).euler] == pytest.approx(rpy, abs=1e-7)


def test_round_trips_on_arrays():
    q = A.quat_from_euler_deg(EULERS[:, 0], EULERS[:, 1], EULERS[:, 2])
    back = np.column_stack(A.euler_deg_from_quat(q))
    assert back == pytest.approx(EULERS, abs=1e-7)
    assert A.ned_from_enu(A.enu_from_ned(q)) == pytest.approx(q, abs=1e-12)
    # the scalar forms the vehicle uses are the same functions
    for (r, p, y), qq in zip(EULERS, q):
        assert _quat(r, p, y) == pytest.approx(qq, abs=1e-12)
        assert _euler_deg(*qq) == pytest.approx((r, p, y), abs=1e-7)


@pytest.mark.parametrize("heading, east, north", [(0.0, 0.0, 1.0), (90.0, 1.0, 0.0), (180.0, 0.0, -1.0),
                                                  (270.0, -1.0, 0.0), (45.0, math.sqrt(0.5), math.sqrt(0.5))])
def test_ned_to_enu_pose_points_the_nose_along_the_heading(heading, east, north):
    """A vehicle heading h (NED yaw) has its FLU x axis along bearing h in ENU."""
    q_enu = A.enu_from_ned(A.quat_from_euler_deg(0.0, 0.0, heading))
    nose = A.rotate(q_enu, [1.0, 0.0, 0.0])
    assert nose == pytest.approx([east, north, 0.0], abs=1e-12)
    assert A.rotate(q_enu, [0.0, 0.0, 1.0]) == pytest.approx([0.0, 0.0, 1.0], abs=1e-12)  # FLU z up
    assert float(A.heading_deg_from_enu(q_enu)) == pytest.approx(heading % 360.0, abs=1e-9)


def test_ned_to_enu_pitch_and_roll():
    # nose up 20 deg, heading east: the FLU x axis climbs eastwards
    nose = A.rotate(A.enu_from_ned(A.quat_from_euler_deg(0.0, 20.0, 90.0)), [1.0, 0.0, 0.0])
    assert nose == pytest.approx([math.cos(math.radians(20)), 0.0, math.sin(math.radians(20))], abs=1e-12)
    # right wing down 30 deg, heading north: the FLU y (left) axis rises
    left = A.rotate(A.enu_from_ned(A.quat_from_euler_deg(30.0, 0.0, 0.0)), [0.0, 1.0, 0.0])
    assert left == pytest.approx([-math.cos(math.radians(30)), 0.0, math.sin(math.radians(30))], abs=1e-12)


def test_camera_axes_and_attitude():
    """CAMERA_IMAGE_CAPTURED.q: camera x is the optical axis; ENU forward / left / up."""
    f, left, up = A.camera_axes_enu(A.quat_from_euler_deg(0.0, -30.0, 90.0))
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    assert f == pytest.approx([c, 0.0, -s], abs=1e-12)
    assert left == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)
    assert up == pytest.approx([s, 0.0, c], abs=1e-12)
    for r, p, y in EULERS:
        h, pp, rr = (float(a) for a in A.camera_attitude_deg(A.quat_from_euler_deg(r, p, y)))
        assert (h, pp, rr) == pytest.approx((y % 360.0, p, r), abs=1e-6)


@pytest.mark.parametrize("pitch", [-90.0, -89.999, 90.0])
def test_camera_heading_straight_down_is_the_image_tops_bearing(pitch):
    """Looking straight down ZYX loses the yaw; the image's top edge still has it."""
    q = A.quat_from_euler_deg(0.0, pitch, 123.0).astype(np.float32)  # as MAVLink carries it
    h, p, r = (float(a) for a in A.camera_attitude_deg(q))
    assert h == pytest.approx(123.0, abs=0.05) and p == pytest.approx(pitch, abs=0.05) and r == 0.0


def test_unknown_quaternions_are_not_attitudes():
    assert A.valid_quat((1.0, 0.0, 0.0, 0.0))
    for bad in [(0.0, 0.0, 0.0, 0.0), (math.nan, 0, 0, 0), (1.0, 0.0, 0.0), None, "abcd"]:
        assert not A.valid_quat(bad)


def test_attitude_and_photo_records_read_back_valid():
    buf = io.BytesIO()
    q = tuple(float(c) for c in A.quat_from_euler_deg(0.0, -30.0, 250.0))
    with FlightLogWriter(buf) as w:
        w.attitude(1, T0, roll_deg=1.0, pitch_deg=-2.0, heading_deg=359.9999, source="quaternion",
                   vehicle_time_s=12.5)
        w.attitude(1, T0 + 1, roll_deg=0.0, pitch_deg=0.0, heading_deg=-90.0, source="heading")
        w.photo(1, T0, index=0, lat_deg=47.39, lon_deg=8.54, alt_amsl_m=500.0, camera_q_ned=q,
                camera_heading_deg=250.0, camera_pitch_deg=-30.0, camera_roll_deg=0.0, vehicle_time_s=12.5)
        w.photo(1, T0 + 1, index=1, lat_deg=47.39, lon_deg=8.54, alt_amsl_m=500.0,
                camera_q_ned=(math.nan, 0.0, 0.0, 0.0), camera_heading_deg=math.nan)
        with pytest.raises(LogError, match="finite angles"):
            w.attitude(1, T0, roll_deg=math.nan, pitch_deg=0.0, heading_deg=0.0, source="euler")
    flog = read_flight_log(io.BytesIO(buf.getvalue()))
    assert validate_flight_log(flog) == []
    att = [m.data for m in flog.drone(1, "attitude")]
    assert [a["heading_deg"] for a in att] == pytest.approx([359.9999, 270.0])
    assert att[0]["vehicle_time_s"] == 12.5 and att[1]["vehicle_time_s"] is None
    photos = [m.data for m in flog.drone(1, "photo")]
    assert photos[0]["camera_q_ned"] == pytest.approx(list(q))
    assert photos[1]["camera_q_ned"] is None and photos[1]["camera_heading_deg"] is None
