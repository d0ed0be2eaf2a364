"""Command execution: COMMAND_LONG / COMMAND_INT, each answered with one COMMAND_ACK.

Commands the simulator does not know are answered MAV_RESULT_UNSUPPORTED. A
retransmission (``confirmation`` > 0) of a command answered in the last 3 s is answered
with the cached result and not executed again (so a lost ACK does not turn a takeoff
into a "denied: already flying"). COMMAND_INT carries latitude/longitude in degE7 in
x/y and a frame; COMMAND_LONG degrees in p5/p6 (AMSL altitude in p7 for DO_REPOSITION).
Known: arm/disarm (force with p2 21196), DO_SET_MODE, NAV_TAKEOFF (ArduPilot: GUIDED,
on the ground; PX4: switches to AUTO.TAKEOFF), NAV_LAND, NAV_RETURN_TO_LAUNCH,
MISSION_START, DO_SET_MISSION_CURRENT, DO_REPOSITION, CONDITION_YAW, the payload DO
commands and the ROI commands (``sim.payload``), SET_MESSAGE_INTERVAL (wall-clock rates, at most 50 Hz; -1
disables a stream, 0 restores its default; an unknown stream is UNSUPPORTED) and
GET_MESSAGE_INTERVAL (answered with MESSAGE_INTERVAL before the ACK, interval 0 and
MAV_RESULT_FAILED for a message it does not send, as ArduPilot's
``GCS_MAVLINK::handle_command_get_message_interval`` does), REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION, DO_SET_HOME and
PREFLIGHT_REBOOT_SHUTDOWN (accepted, and ignored, when disarmed).
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.executor import (ACTIVE, DO_CHANGE_SPEED, DO_DIGICAM_CONTROL,
                          DO_GIMBAL_MANAGER_PITCHYAW, DO_MOUNT_CONTROL, IMAGE_START_CAPTURE,
                          IMAGE_STOP_CAPTURE)
from sim.mission_item import AMSL_FRAMES, FRAME_GLOBAL_RELATIVE_ALT
from sim.payload import ROI_COMMANDS
from sim.results import ACCEPTED, DENIED, FAILED, UNSUPPORTED
from sim.telemetry import KNOWN_STREAMS

M = mavlink


class CommandsMixin:
    """Command execution of :class:`sim.vehicle.SimVehicle`.

    Owns ``_cmd_cache`` (command -> (result, wall time)) and ``received_commands``;
    sets ``_msg_rates`` (SET_MESSAGE_INTERVAL), ``home`` (DO_SET_HOME) and
    ``_speed_m_s``; everything else goes through modes, guidance, payload, executor and
    the telemetry senders.
    """

    def _command(self, m, now: float) -> None:
        cmd = m.command
        self.received_commands.append(cmd)
        if getattr(m, "confirmation", 0) and cmd in self._cmd_cache:
            res, when = self._cmd_cache[cmd]
            if now - when < 3.0:
                self._ack(cmd, res, m)
                return
        if m.get_type() == "COMMAND_INT":
            p = (m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z)
            frame = m.frame
        else:
            p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
            frame = 0
        res = self._execute(cmd, p, m, frame, now)
        if res is None:
            return
        self._cmd_cache[cmd] = (res, now)
        self._ack(cmd, res, m)

    def _set_message_interval(self, msg_id: int, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL (common.xml): -1 disables the stream, 0 restores
        its default rate, > 0 is the interval in microseconds (a wall-clock rate here, at
        most 50 Hz)."""
        if msg_id not in KNOWN_STREAMS:
            return UNSUPPORTED if msg_id not in (0, 2) else ACCEPTED
        if not math.isfinite(interval_us):
            return DENIED
        if interval_us < 0:
            self._msg_rates[msg_id] = 0.0
        elif interval_us == 0:
            self._msg_rates.pop(msg_id, None)
        else:
            self._msg_rates[msg_id] = min(50.0, 1e6 / interval_us)
        return ACCEPTED

    def _execute(self, cmd: int, p, m, frame: int, now: float) -> int | None:
        apm = self.personality.name == "ardupilot"
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            force = abs(p[1] - 21196) < 0.5
            return self.arm(force) if p[0] >= 0.5 else self.disarm(force)
        if cmd == M.MAV_CMD_DO_SET_MODE:
            mode = self.personality.decode_mode(p[0], p[1], p[2])
            return self.set_mode(mode) if mode else DENIED
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            if not self.armed:
                return FAILED
            alt = p[6] if math.isfinite(p[6]) and p[6] > 0 else self.settings.takeoff_alt_m
            if apm:
                if self.mode != "GUIDED" or not self.pm.landed:
                    return FAILED
                self.guide_takeoff(alt)
                return ACCEPTED
            if not self.pm.landed:
                return FAILED
            self.mode = "TAKEOFF"
            self.guide_takeoff(alt)
            self._after_mode_change()
            return ACCEPTED
        if cmd == M.MAV_CMD_NAV_LAND:
            return self.set_mode("LAND")
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.set_mode("RTL")
        if cmd == M.MAV_CMD_MISSION_START:
            if not self.executor.has_mission:
                return DENIED
            first = int(p[0])
            if first > 0:
                self.executor.set_current(first)
            if self.mode != "AUTO":
                return self.set_mode("AUTO")
            if self.armed and self.executor.state(True) != ACTIVE:
                self.executor.start_or_resume()
            return ACCEPTED
        if cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            ok = self.executor.set_current(int(p[0]))
            self._next_send["mission_now"] = 0.0
            return ACCEPTED if ok else DENIED
        if cmd == M.MAV_CMD_DO_REPOSITION:
            if not self.armed or self.pm.landed:
                return DENIED
            lat = p[4] / 1e7 if m.get_type() == "COMMAND_INT" else p[4]
            lon = p[5] / 1e7 if m.get_type() == "COMMAND_INT" else p[5]
            e, n = self._enu(lat, lon)
            up = (p[6] - self._origin[2]) if frame in AMSL_FRAMES else p[6] + self._home_up()
            self.mode = "GUIDED" if apm else "LOITER"
            yaw = math.degrees(p[3]) % 360 if math.isfinite(p[3]) else None
            self.guide_goto((e, n, up), yaw_deg=yaw)
            if p[0] > 0:
                self._speed_m_s = min(p[0], self.settings.max_speed_m_s)
            self._after_mode_change()
            return ACCEPTED
        if cmd == M.MAV_CMD_CONDITION_YAW:
            target = (self.pm.heading_deg + (p[0] if p[2] >= 0 else -p[0])) if p[3] else p[0]
            self.set_fixed_yaw(target % 360, rate_deg_s=p[1] if p[1] > 0 else None)
            return ACCEPTED
        if cmd in (DO_CHANGE_SPEED, DO_MOUNT_CONTROL, DO_GIMBAL_MANAGER_PITCHYAW,
                   DO_DIGICAM_CONTROL, IMAGE_START_CAPTURE, IMAGE_STOP_CAPTURE):
            return self.do_command(cmd, p)
        if cmd in ROI_COMMANDS:
            # COMMAND_LONG carries degrees and an altitude above home (ArduPilot converts it
            # to a COMMAND_INT in MAV_FRAME_GLOBAL_RELATIVE_ALT); COMMAND_INT its own frame
            is_int = m.get_type() == "COMMAND_INT"
            return self.do_command(cmd, p, frame=frame if is_int else FRAME_GLOBAL_RELATIVE_ALT, int_coords=is_int)
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_message_interval(int(p[0]), p[1])
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = int(p[0])
            self._send(self._mav.message_interval_encode(msg_id, self._message_interval_us(msg_id)))
            return ACCEPTED if msg_id in KNOWN_STREAMS else FAILED  # interval 0: not available
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            return ACCEPTED if self._send_requested(int(p[0])) else UNSUPPORTED
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_autopilot_version()
            return ACCEPTED
        if cmd == M.MAV_CMD_GET_HOME_POSITION:
            self._send_home()
            return ACCEPTED
        if cmd == M.MAV_CMD_DO_SET_HOME:
            if p[0] >= 0.5:
                lat, lon, _ = self._geodetic(self.pm.e_m, self.pm.n_m, 0.0)
                self.home = (lat, lon, self._origin[2] + self.pm.u_m)
            else:
                lat = p[4] / 1e7 if m.get_type() == "COMMAND_INT" else p[4]
                lon = p[5] / 1e7 if m.get_type() == "COMMAND_INT" else p[5]
                self.home = (lat, lon, p[6])
            self._send_home()
            return ACCEPTED
        if cmd == M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            return DENIED if self.armed else ACCEPTED
        return UNSUPPORTED

