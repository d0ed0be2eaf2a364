"""What the vehicle sends on its own: heartbeat, telemetry streams, one-off messages.

Rates are wall-clock rates (so MAVSDK keeps the link at any speedup): HEARTBEAT at
1 Hz; GLOBAL_POSITION_INT and ATTITUDE at 10 Hz, or ``speedup`` Hz beyond speedup 10,
at most 50 Hz; SYS_STATUS, EXTENDED_SYS_STATE, GPS_RAW_INT, VFR_HUD,
LOCAL_POSITION_NED and the gimbal's status at ``status_rate_hz`` (2 Hz); BATTERY_STATUS
and MISSION_CURRENT at 1 Hz, plus MISSION_CURRENT on every change; HOME_POSITION at
0.5 Hz. Timestamps (``time_boot_ms``, ``time_usec``) are simulated time. GPS noise
(``gps_noise_m``, seeded) is a random offset redrawn 5 times a wall second. Everything
is sent from component 1, the way ArduPilot does it (no separate camera or gimbal
component).

Message intervals. MAV_CMD_SET_MESSAGE_INTERVAL (common.xml: param1 the message id,
param2 the interval in microseconds, -1 disables the stream, 0 restores its default)
sets the rate of any stream of :data:`KNOWN_STREAMS` (taken as a wall-clock rate, at
most 50 Hz; ``_msg_rates``), and MAV_CMD_GET_MESSAGE_INTERVAL answers MESSAGE_INTERVAL
(-1 disabled, > 0 the interval), as both autopilots do (``sim.commands``).

ATTITUDE_QUATERNION (the body FRD -> NED attitude, w x y z, of the same roll, pitch
and yaw as ATTITUDE) follows each autopilot's default:

* ArduPilot streams ATTITUDE, never ATTITUDE_QUATERNION, in its SRn_EXTRA1 group
  (ArduCopter/GCS_Mavlink.cpp, ``STREAM_EXTRA1_msgs``, 4.5 and master); it sends
  ATTITUDE_QUATERNION only when a ground station asks for it by SET_MESSAGE_INTERVAL
  or REQUEST_MESSAGE (libraries/GCS_MAVLink/GCS_Common.cpp,
  ``GCS_MAVLINK::mavlink_id_to_ap_message_id``: MAVLINK_MSG_ID_ATTITUDE_QUATERNION ->
  MSG_ATTITUDE_QUATERNION; ``send_attitude_quaternion``). Default rate here: off.
* PX4 streams it by default (src/modules/mavlink/mavlink_main.cpp,
  ``streams_mode_normal``: ATTITUDE 15 Hz, ATTITUDE_QUATERNION 10 Hz;
  ``streams_mode_onboard``: ATTITUDE 100 Hz, ATTITUDE_QUATERNION 50 Hz; v1.14-v1.15).
  Default rate here: the attitude rate.

``repr_offset_q`` is sent as [0, 0, 0, 0] ("field not supported", common.xml).

Truth. Every tick records the true position and attitude in ``truth``
(:class:`sim.truth.TruthTrack`), at the simulated time that tick's telemetry reports.
"""

from __future__ import annotations

import logging
import math
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.executor import COMPLETE
from sim.local_frame import q_from_euler
from sim.pointmass import heading_to_deg, wrap_deg
from sim.truth import TruthSample

log = logging.getLogger("sim.vehicle")
M = mavlink

SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
           | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_BATTERY
           | M.MAV_SYS_STATUS_PREARM_CHECK)
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)
KNOWN_STREAMS = {  # message id -> default wall rate key
    33: "pos", 30: "pos", 31: "pos", 74: "status", 24: "status", 1: "status", 245: "status",
    147: "batt", 242: "home", 42: "mission", 285: "status", 158: "status", 32: "status",
}
ATTITUDE_QUATERNION_ID = 31
#: Streams an autopilot sends only when asked (SET_MESSAGE_INTERVAL): see the module doc.
OFF_BY_DEFAULT = {"ardupilot": frozenset({ATTITUDE_QUATERNION_ID}), "px4": frozenset()}


class TelemetryMixin:
    """The senders of :class:`sim.vehicle.SimVehicle`.

    Owns ``_next_send`` (wall time each stream is next due, and the one-shot triggers
    ``hb_now`` / ``mission_now``), ``_rates`` (default wall rates), ``_msg_rates``
    (requested rates) and ``_gps_offset``; packs with ``_mav`` and sends over ``_link``;
    records every tick's true state into ``truth``.
    """

    def _send(self, msg, compid: int = 1) -> None:
        mav = self._mav
        try:
            buf = msg.pack(mav)
        except Exception:
            log.exception("vehicle %d: cannot pack %s", self.sysid, msg.get_type())
            return
        mav.seq = (mav.seq + 1) % 256
        self._link.send(buf, time.monotonic())

    def _boot_ms(self) -> int:
        return int(self.sim_time_s * 1000) & 0xFFFFFFFF

    def _due(self, key: str, rate_hz: float, now: float) -> bool:
        if rate_hz <= 0:
            return False
        nxt = self._next_send.get(key, 0.0)
        if now < nxt:
            return False
        self._next_send[key] = max(nxt + 1.0 / rate_hz, now) if nxt else now + 1.0 / rate_hz
        return True

    def _rate(self, msg_id: int) -> float:
        """The stream's wall rate: requested, else the autopilot's default (0: off)."""
        if msg_id in self._msg_rates:
            return self._msg_rates[msg_id]
        if msg_id in OFF_BY_DEFAULT.get(self.personality.name, ()):
            return 0.0
        return self._rates[KNOWN_STREAMS[msg_id]]

    def _telemetry(self, now: float) -> None:
        if self._next_send.pop("hb_now", None) is not None or self._due("hb", 1.0, now):
            self._send_heartbeat()
        if self.config.gps_noise_m > 0 and self._due("gps_noise", 5.0, now):
            sd = self.config.gps_noise_m
            r = self._rng.normal(0.0, 1.0, 3)
            self._gps_offset = (sd * r[0], sd * r[1], 1.5 * sd * r[2])
        if self._due("gpi", self._rate(33), now):
            self._send_position()
        self._record_truth()
        if self._due("att", self._rate(30), now):
            self._send_attitude()
        if self._due("att_q", self._rate(ATTITUDE_QUATERNION_ID), now):
            self._send_attitude_quaternion()
        if self._due("sys", self._rate(1), now):
            b = self.battery
            self._send(self._mav.sys_status_encode(
                SENSORS, SENSORS, SENSORS, 200, int(b.voltage_v * 1000), int(b.current_a * 100),
                int(b.percent), 0, 0, 0, 0, 0, 0, 0, 0, 0))
        if self._due("ext", self._rate(245), now):
            self._send(self._mav.extended_sys_state_encode(0, self._landed_state()))
        if self._due("gps", self._rate(24), now):
            e, n, u = self._gps_enu()
            lat, lon, alt = self._geodetic(e, n, u)
            cog = int(heading_to_deg(self.pm.ve_m_s, self.pm.vn_m_s) * 100) % 36000
            self._send(self._mav.gps_raw_int_encode(
                int(self.sim_time_s * 1e6), 3, int(round(lat * 1e7)), int(round(lon * 1e7)),
                int(alt * 1000), 80, 120, int(self.pm.ground_speed_m_s() * 100), cog, 12))
        if self._due("vfr", self._rate(74), now):
            self._send(self._mav.vfr_hud_encode(
                self.pm.ground_speed_m_s(), self.pm.ground_speed_m_s(),
                int(self.pm.heading_deg) % 360, 50 if self.armed else 0,
                self._origin[2] + self.pm.u_m, self.pm.vu_m_s))
        if self._due("lpn", self._rate(32), now):
            self._send(self._mav.local_position_ned_encode(
                self._boot_ms(), self.pm.n_m, self.pm.e_m, -self.pm.u_m, self.pm.vn_m_s,
                self.pm.ve_m_s, -self.pm.vu_m_s))
        if self._due("batt", self._rate(147), now):
            self._send_battery()
        if self._due("home", self._rate(242), now):
            self._send_home()
        if self._due("gimbal", self._rate(285), now):
            self._send_gimbal()
        if self._next_send.pop("mission_now", None) is not None \
                or self._due("mis", self._rate(42), now):
            self._send_mission_current()

    def _send_heartbeat(self) -> None:
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED \
            | M.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if self.mode == "AUTO":
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED
        status = M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY
        self._send(self._mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, self.personality.autopilot,
                                              base, self.personality.custom_mode(self.mode),
                                              status, 3))

    def _record_truth(self) -> None:
        roll, pitch = self.pm.tilt_deg()
        self.truth.record(TruthSample(self.sim_time_s, self.pm.e_m, self.pm.n_m, self.pm.u_m,
                                      roll, pitch, self.pm.heading_deg % 360.0))

    def _send_attitude(self) -> None:
        roll, pitch = self.pm.tilt_deg()
        yaw = math.radians(wrap_deg(self.pm.heading_deg))
        self._send(self._mav.attitude_encode(self._boot_ms(), math.radians(roll),
                                             math.radians(pitch), yaw, 0.0, 0.0, 0.0))

    def _send_attitude_quaternion(self) -> None:
        roll, pitch = self.pm.tilt_deg()
        q = q_from_euler(roll, pitch, wrap_deg(self.pm.heading_deg))
        self._send(self._mav.attitude_quaternion_encode(self._boot_ms(), *q, 0.0, 0.0, 0.0,
                                                        [0.0, 0.0, 0.0, 0.0]))

    def _message_interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL.interval_us of a stream: -1 disabled, 0 not available."""
        if msg_id not in KNOWN_STREAMS:
            return 0
        rate = self._rate(msg_id)
        return int(round(1e6 / rate)) if rate > 0 else -1

    def _send_position(self) -> None:
        e, n, u = self._gps_enu()
        lat, lon, alt = self._geodetic(e, n, u)
        self._send(self._mav.global_position_int_encode(
            self._boot_ms(), int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            int(round((u - self._home_up()) * 1000)), int(self.pm.vn_m_s * 100),
            int(self.pm.ve_m_s * 100), int(-self.pm.vu_m_s * 100),
            int(self.pm.heading_deg * 100) % 36000))

    def _send_battery(self) -> None:
        b = self.battery
        cell_mv = int(b.voltage_v / b.cells * 1000)
        volts = [cell_mv] * b.cells + [65535] * (10 - b.cells)
        pct = b.percent
        state = 1 if pct > self.settings.low_battery_percent else (2 if pct > 5 else 3)
        remaining_s = int(b.capacity_mah * b.remaining_fraction * 3.6 / max(b.current_a, 0.1))
        self._send(self._mav.battery_status_encode(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500, volts,
            int(b.current_a * 100), int(b.consumed_mah), -1, int(pct), remaining_s, state,
            [0, 0, 0, 0], 0, 0))

    def _send_home(self) -> None:
        lat, lon, alt = self.home
        he, hn, hu = self.home_enu()
        self._send(self._mav.home_position_encode(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), hn, he, -hu,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.sim_time_s * 1e6)))

    def _send_gimbal(self) -> None:
        gb = self.gimbal
        q = q_from_euler(0.0, gb.pitch_deg, gb.yaw_deg)  # body-frame (yaw relative)
        flags = M.GIMBAL_DEVICE_FLAGS_ROLL_LOCK | M.GIMBAL_DEVICE_FLAGS_PITCH_LOCK
        self._send(self._mav.gimbal_device_attitude_status_encode(
            0, 0, self._boot_ms(), flags, q, 0.0, 0.0, 0.0, 0,
            math.radians(self.pm.heading_deg), 0.0, 1))
        if self.personality.name == "ardupilot":
            self._send(self._mav.mount_status_encode(
                0, 0, int(gb.pitch_deg * 100), 0, int(gb.yaw_deg * 100),
                M.MAV_MOUNT_MODE_MAVLINK_TARGETING))

    def _send_mission_current(self) -> None:
        ex = self.executor
        state = ex.state(self.mode == "AUTO")
        total = len(ex.items)
        seq = ex.current if ex.items else 0
        if state == COMPLETE:
            seq = max(0, total - 1)
        self._send(self._mav.mission_current_encode(seq, total, state,
                                                    1 if self.mode == "AUTO" else 0))

    def _send_autopilot_version(self) -> None:
        caps = CAPABILITIES | (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                               if self.personality.name == "ardupilot"
                               else M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
        self._send(self._mav.autopilot_version_encode(
            caps, self.personality.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
            0, 0, 0x5157000000 + self.sysid, [0] * 18))

    def _send_requested(self, msg_id: int) -> bool:
        senders = {
            148: self._send_autopilot_version, 242: self._send_home, 33: self._send_position,
            147: self._send_battery, 42: self._send_mission_current, 0: self._send_heartbeat,
            285: self._send_gimbal, 30: self._send_attitude,
            ATTITUDE_QUATERNION_ID: self._send_attitude_quaternion,
        }
        fn = senders.get(msg_id)
        if fn is None:
            return False
        fn()
        return True
