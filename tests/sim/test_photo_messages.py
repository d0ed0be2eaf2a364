"""Which messages report a photo and the gimbal, per simulated autopilot and ArduCopter
generation (sim.personality), driven by a bare pymavlink ground station: ArduCopter
sends CAMERA_FEEDBACK (the vehicle's attitude, its GPS time) and never
CAMERA_IMAGE_CAPTURED, MOUNT_STATUS on 3.5 and GIMBAL_DEVICE_ATTITUDE_STATUS from 4.5;
PX4 sends CAMERA_IMAGE_CAPTURED; SYSTEM_TIME relates the GPS time to the boot clock.
Each message against the simulator's own photo record."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sim_testkit import BareGcs, next_base_port

from sim.config import VehicleConfig
from sim.vehicle import SimVehicle

M = mavlink
pytestmark = pytest.mark.timeout(30)
HOME = (47.0, 8.0, 400.0)
PHOTO_TYPES = {"CAMERA_FEEDBACK", "CAMERA_IMAGE_CAPTURED", "MOUNT_STATUS", "GIMBAL_DEVICE_ATTITUDE_STATUS",
               "SYSTEM_TIME"}


@pytest.mark.parametrize("autopilot,version", [("ardupilot", "3.5"), ("ardupilot", "4.5"), ("ardupilot", "master"),
                                               ("px4", "4.5")])
def test_each_autopilot_reports_a_photo_and_its_gimbal_as_its_firmware_does(autopilot, version):
    port = next_base_port(1)
    gcs = BareGcs(port)
    cfg = VehicleConfig(autopilot=autopilot, ardupilot_version=version)
    v = SimVehicle(1, home=HOME, gcs_port=port, config=cfg).start()
    try:
        gcs.collect(0.3, set())
        with v._lock:
            v.pm.heading_deg = 250.0  # past 180: the two ArduCopter yaw ranges differ
        gcs.command(M.MAV_CMD_DO_MOUNT_CONTROL, -40.0, 0, 0, 0, 0, 0, M.MAV_MOUNT_MODE_MAVLINK_TARGETING)
        gcs.collect(0.6, set())  # the gimbal slews (0.45 s)
        gcs.command(M.MAV_CMD_DO_DIGICAM_CONTROL, 0, 0, 0, 0, 1, 0, 0)
        got = gcs.collect(0.7, PHOTO_TYPES)  # the gimbal status and SYSTEM_TIME at 2 Hz
    finally:
        v.stop()
        gcs.close()
    kinds = {m.get_type() for m in got}
    (ph,) = v.photos
    apm = autopilot == "ardupilot"
    assert ("CAMERA_FEEDBACK" in kinds) is apm
    assert ("CAMERA_IMAGE_CAPTURED" in kinds) is not apm
    assert ("MOUNT_STATUS" in kinds) is (version == "3.5" and apm)
    assert ("GIMBAL_DEVICE_ATTITUDE_STATUS" in kinds) is not (version == "3.5" and apm)
    systime = [m for m in got if m.get_type() == "SYSTEM_TIME"]
    assert systime, "no SYSTEM_TIME"
    utc_at_boot_us = systime[-1].time_unix_usec - systime[-1].time_boot_ms * 1000
    if apm:
        (fb,) = [m for m in got if m.get_type() == "CAMERA_FEEDBACK"]
        assert fb.img_idx == ph.index + 1 and fb.cam_idx == 0 and fb.flags == M.CAMERA_FEEDBACK_PHOTO
        assert (fb.lat, fb.lng) == (round(ph.lat * 1e7), round(ph.lon * 1e7))
        assert (fb.alt_msl, fb.alt_rel) == (pytest.approx(ph.alt, abs=1e-3), pytest.approx(ph.rel_alt, abs=1e-3))
        # the vehicle's attitude, not the camera's: 3.x yaw_sensor in [0, 360), 4.x (-180, 180]
        assert fb.yaw == pytest.approx(250.0 if version == "3.5" else -110.0, abs=1e-3)
        assert (fb.roll, fb.pitch) == (pytest.approx(0.0, abs=1e-3), pytest.approx(0.0, abs=1e-3))
        assert (fb.time_usec - utc_at_boot_us) / 1e6 == pytest.approx(ph.time_s, abs=0.002)
        assert ph.gimbal_pitch_deg == pytest.approx(-40.0, abs=0.1)
    else:
        (cap,) = [m for m in got if m.get_type() == "CAMERA_IMAGE_CAPTURED"]
        assert list(cap.q) == pytest.approx(ph.camera_q_wxyz, abs=1e-6)
        assert (cap.time_utc - utc_at_boot_us) / 1e6 == pytest.approx(ph.time_s, abs=0.002)
    gimbal = [m for m in got if m.get_type() in ("MOUNT_STATUS", "GIMBAL_DEVICE_ATTITUDE_STATUS")]
    last = gimbal[-1]
    pitch = last.pointing_a / 100 if last.get_type() == "MOUNT_STATUS" else math.degrees(
        math.asin(2 * (last.q[0] * last.q[2] - last.q[3] * last.q[1])))
    assert pitch == pytest.approx(ph.gimbal_pitch_deg, abs=0.02)
