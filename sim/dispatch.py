"""MAVLink message dispatch: what the vehicle does with each message it receives.

Every datagram is parsed (robustly: bad data is counted and skipped); a message
addressed to another system is ignored. HEARTBEATs from the ground station feed the
link-loss failsafe; the mission protocol goes to ``sim.mission_store``; COMMAND_LONG /
COMMAND_INT addressed to component 0 or 1 go to ``sim.commands``; SET_MODE,
MISSION_SET_CURRENT, the parameter protocol (PARAM_REQUEST_LIST / _READ, PARAM_SET:
the personality's parameters, encoded as the real firmware does) and
SET_POSITION_TARGET_GLOBAL_INT (GUIDED / LOITER, in flight) are answered here.
Unknown parameters are remembered in ``unknown_params``.
"""

from __future__ import annotations

import logging

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.mission_item import AMSL_FRAMES
from sim.results import DENIED

log = logging.getLogger("sim.vehicle")
M = mavlink


class DispatchMixin:
    """Message dispatch of :class:`sim.vehicle.SimVehicle`.

    Reads with ``_parser``; counts into ``rx_counts``; sets ``_last_gcs_hb``; sends
    COMMAND_ACK, STATUSTEXT (kept in ``statustexts``) and PARAM_VALUE.
    """

    def _receive(self, data: bytes, now: float) -> None:
        try:
            msgs = self._parser.parse_buffer(data) or []
        except M.MAVError:
            return
        for m in msgs:
            t = m.get_type()
            self.rx_counts[t] = self.rx_counts.get(t, 0) + 1
            if t == "BAD_DATA":
                continue
            ts = getattr(m, "target_system", None)
            if ts not in (None, 0, self.sysid):
                continue
            try:
                self._handle(m, now)
            except Exception:
                log.exception("vehicle %d: error handling %s", self.sysid, m.get_type())

    def _handle(self, m, now: float) -> None:
        t = m.get_type()
        if t == "HEARTBEAT":
            if m.get_srcSystem() != self.sysid:
                self._last_gcs_hb = now
                self._linkloss_latched = self._linkloss_latched and self.mode == "RTL"
            return
        if self.store.handle(m, now):
            return
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            if m.target_component not in (0, 1):
                return
            self._command(m, now)
        elif t == "SET_MODE":
            mode = self._decode_set_mode(m.base_mode, m.custom_mode)
            res = self.set_mode(mode) if mode else DENIED
            self._ack(11, res, m)
        elif t == "MISSION_SET_CURRENT":
            if self.executor.set_current(m.seq):
                self._next_send["mission_now"] = 0.0
        elif t == "PARAM_REQUEST_LIST":
            for i, name in enumerate(self._param_names):
                self._send_param(name, i)
        elif t == "PARAM_REQUEST_READ":
            name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id
            if m.param_index >= 0 and m.param_index < len(self._param_names) and not name:
                name = self._param_names[m.param_index]
            if name in self.personality.params:
                self._send_param(name)
            elif m.param_index >= 0 and m.param_index < len(self._param_names) and name == "":
                self._send_param(self._param_names[m.param_index])
            else:
                self.unknown_params.add(name)
                log.debug("vehicle %d: unknown parameter %r requested", self.sysid, name)
        elif t == "PARAM_SET":
            name = m.param_id.rstrip("\x00")
            spec = self.personality.params.get(name)
            if spec is None:
                self.unknown_params.add(name)
                return
            attr, scale, is_int = spec
            value = self.personality.decode_param(m.param_value, m.param_type, is_int) / scale
            if attr != "sysid":
                setattr(self.settings, attr, value)
            self._send_param(name)
        elif t == "SET_POSITION_TARGET_GLOBAL_INT":
            if self.armed and not self.pm.landed and self.mode in ("GUIDED", "LOITER"):
                e, n = self._enu(m.lat_int / 1e7, m.lon_int / 1e7)
                up = m.alt if m.coordinate_frame in AMSL_FRAMES else m.alt + self._home_up()
                if m.coordinate_frame in AMSL_FRAMES:
                    up = m.alt - self._origin[2]
                self.guide_goto((e, n, up))

    def _ack(self, cmd: int, result: int, m) -> None:
        self._send(self._mav.command_ack_encode(cmd, result, 0, 0, m.get_srcSystem(),
                                                m.get_srcComponent()))

    def _statustext(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        self.statustexts.append(text)
        log.info("vehicle %d: %s", self.sysid, text)
        self._send(self._mav.statustext_encode(severity, text.encode()[:50]))

    def _send_param(self, name: str, index: int | None = None) -> None:
        attr, scale, is_int = self.personality.params[name]
        value = getattr(self.settings, attr) * scale
        raw, ptype = self.personality.encode_param(value, is_int)
        idx = self._param_names.index(name) if index is None else index
        self._send(self._mav.param_value_encode(name.encode(), raw, ptype,
                                                len(self._param_names), idx))

