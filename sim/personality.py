"""The two autopilot personalities: ArduCopter (default, the 3DR Solo) and PX4.

A personality says how the vehicle identifies itself (HEARTBEAT autopilot and type),
how flight modes are numbered (ArduCopter's flat custom modes; PX4's main/sub modes
packed as ``custom_mode = sub << 24 | main << 16``), which modes allow arming, whether
mission item 0 is home, how mission items are scheduled, and which parameters exist
(names, units and integer/float encoding as the real firmware).

Modes (internal name -> ArduCopter number / PX4 main.sub):
STABILIZE 0 / MANUAL 1; GUIDED 4 / (not offered, OFFBOARD refused); LOITER 5 /
AUTO.LOITER 4.3 (MAVSDK "Hold"); AUTO 3 / AUTO.MISSION 4.4; RTL 6 / AUTO.RTL 4.5;
LAND 9 / AUTO.LAND 4.6; TAKEOFF (PX4 only) AUTO.TAKEOFF 4.2; POSCTL (PX4 only, the
boot mode) 3. ArduCopter boots in STABILIZE, PX4 in POSCTL (both hold position in
the simulator: there is no pilot).

Arming: ArduCopter refuses to arm in AUTO, RTL and LAND (MAVSDK's ``Action.arm()``
first switches to Hold=LOITER in those modes, as it must); PX4 refuses in AUTO.RTL and
AUTO.LAND. Mode switches are refused (MAV_RESULT_DENIED) only for unknown modes, for
AUTO/MISSION without a mission, and (PX4) for OFFBOARD; a switch to LOITER/Hold is
always accepted while the vehicle has a position (always, in the simulator), so
MAVSDK's arm-after-Hold sequence never meets a refused Hold.

ArduCopter versions (``VehicleConfig.ardupilot_version``, :data:`ARDUPILOT_VERSIONS`):
the yaw and mount behaviour a mission item sees changed between firmware generations,
and the simulator follows the one it is told (the mission side's dialect documents why
it is right on all three, :mod:`mission.formats.dialects`):

==========  ==================================================================================
``"3.5"``   ArduCopter 3.3-3.5 (the 3DR Solo's): a waypoint start resets every yaw mode but ROI
            (``Copter::auto_wp_start``); CONDITION_YAW turns at ATC_SLEW_YAW whatever its rate
            parameter; DO_MOUNT_CONTROL only moves the mount (``Copter::do_mount_control``);
            DO_SET_ROI (201) only (no 195 / 197); AUTOPILOT_VERSION 3.5.7
``"4.5"``   ArduCopter 3.6-4.5 (default): a waypoint start also keeps a CONDITION_YAW heading
            when WP_YAW_BEHAVIOR = 0 (``ModeAuto::wp_start``); CONDITION_YAW turns at
            ``MIN(ATC_SLEW_YAW, p2)`` (``AutoYaw::set_fixed_yaw``); DO_MOUNT_CONTROL on a
            mount without pan control also turns the vehicle to its yaw as an absolute
            heading (PR 7446, ``auto_yaw.set_yaw_angle_rate``); DO_SET_ROI_LOCATION (195)
            and DO_SET_ROI_NONE (197) too; AUTOPILOT_VERSION 4.5.7
``"master"`` as 4.5, but DO_MOUNT_CONTROL's yaw is a body-frame offset to the current yaw
            target (PR 27071, ``set_yaw_angle_offset_deg``); AUTOPILOT_VERSION 4.7.0 dev
==========  ==================================================================================
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.validation import check_choice

PX4_MAIN = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6,
            "STABILIZED": 7}
PX4_SUB = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}
# internal mode -> (px4 main, px4 sub, px4 name)
PX4_MODES = {
    "STABILIZE": (1, 0, "MANUAL"),
    "POSCTL": (3, 0, "POSCTL"),
    "TAKEOFF": (4, 2, "AUTO.TAKEOFF"),
    "LOITER": (4, 3, "AUTO.LOITER"),
    "AUTO": (4, 4, "AUTO.MISSION"),
    "RTL": (4, 5, "AUTO.RTL"),
    "LAND": (4, 6, "AUTO.LAND"),
}
APM_MODES = {"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
             "LAND": 9, "POSHOLD": 16, "BRAKE": 17}
# ArduCopter modes the simulator flies as "hold position"
APM_HOLD_LIKE = {"ALT_HOLD": "LOITER", "POSHOLD": "LOITER", "BRAKE": "LOITER"}


@dataclass
class Settings:
    """Live, parameter-backed settings of one vehicle, in SI units (mutable)."""

    cruise_speed_m_s: float
    max_speed_m_s: float
    climb_rate_m_s: float
    descent_rate_m_s: float
    land_speed_m_s: float
    accel_m_s2: float
    yaw_rate_deg_s: float
    acceptance_radius_m: float
    takeoff_alt_m: float
    rtl_alt_m: float
    fence_enabled: int
    fence_type: int
    fence_alt_max_m: float
    fence_radius_m: float
    fence_action: int
    gcs_failsafe: int
    link_loss_timeout_wall_s: float
    low_battery_percent: float
    battery_failsafe: int
    wp_yaw_behavior: int
    yaw_error_deg: float
    auto_disarm_wall_s: float
    capacity_mah: float
    sysid: int

    @property
    def low_battery_mah(self) -> float:
        return self.capacity_mah * self.low_battery_percent / 100.0

    @low_battery_mah.setter
    def low_battery_mah(self, v: float) -> None:
        self.low_battery_percent = 100.0 * v / self.capacity_mah

    @property
    def low_battery_fraction(self) -> float:
        return self.low_battery_percent / 100.0

    @low_battery_fraction.setter
    def low_battery_fraction(self, v: float) -> None:
        self.low_battery_percent = 100.0 * v


# name -> (Settings attribute, scale from SI to parameter units, integer?)
APM_PARAMS = {
    "SYSID_THISMAV": ("sysid", 1, True),
    "WPNAV_SPEED": ("cruise_speed_m_s", 100, False),
    "WPNAV_SPEED_UP": ("climb_rate_m_s", 100, False),
    "WPNAV_SPEED_DN": ("descent_rate_m_s", 100, False),
    "WPNAV_ACCEL": ("accel_m_s2", 100, False),
    "WPNAV_RADIUS": ("acceptance_radius_m", 100, False),
    "LAND_SPEED": ("land_speed_m_s", 100, False),
    "RTL_ALT": ("rtl_alt_m", 100, False),
    "PILOT_TKOFF_ALT": ("takeoff_alt_m", 100, False),
    "ATC_SLEW_YAW": ("yaw_rate_deg_s", 100, False),
    "FENCE_ENABLE": ("fence_enabled", 1, True),
    "FENCE_TYPE": ("fence_type", 1, True),
    "FENCE_ALT_MAX": ("fence_alt_max_m", 1, False),
    "FENCE_RADIUS": ("fence_radius_m", 1, False),
    "FENCE_ACTION": ("fence_action", 1, True),
    "FS_GCS_ENABLE": ("gcs_failsafe", 1, True),
    "FS_GCS_TIMEOUT": ("link_loss_timeout_wall_s", 1, False),
    "BATT_CAPACITY": ("capacity_mah", 1, True),
    "BATT_LOW_MAH": ("low_battery_mah", 1, False),
    "BATT_FS_LOW_ACT": ("battery_failsafe", 1, True),
    "WP_YAW_BEHAVIOR": ("wp_yaw_behavior", 1, True),
    "DISARM_DELAY": ("auto_disarm_wall_s", 1, True),
}
PX4_PARAMS = {
    "MAV_SYS_ID": ("sysid", 1, True),
    "MPC_XY_CRUISE": ("cruise_speed_m_s", 1, False),
    "MPC_XY_VEL_MAX": ("max_speed_m_s", 1, False),
    "MPC_Z_VEL_MAX_UP": ("climb_rate_m_s", 1, False),
    "MPC_Z_VEL_MAX_DN": ("descent_rate_m_s", 1, False),
    "MPC_LAND_SPEED": ("land_speed_m_s", 1, False),
    "MPC_ACC_HOR": ("accel_m_s2", 1, False),
    "MPC_YAWRAUTO_MAX": ("yaw_rate_deg_s", 1, False),
    "NAV_ACC_RAD": ("acceptance_radius_m", 1, False),
    "MIS_TAKEOFF_ALT": ("takeoff_alt_m", 1, False),
    "MIS_YAW_ERR": ("yaw_error_deg", 1, False),
    "RTL_RETURN_ALT": ("rtl_alt_m", 1, False),
    "GF_ACTION": ("fence_action", 1, True),
    "GF_MAX_VER_DIST": ("fence_alt_max_m", 1, False),
    "GF_MAX_HOR_DIST": ("fence_radius_m", 1, False),
    "NAV_DLL_ACT": ("gcs_failsafe", 1, True),
    "COM_DL_LOSS_T": ("link_loss_timeout_wall_s", 1, True),
    "BAT_LOW_THR": ("low_battery_fraction", 1, False),
    "COM_LOW_BAT_ACT": ("battery_failsafe", 1, True),
    "COM_DISARM_PRFLT": ("auto_disarm_wall_s", 1, False),
}


class Personality:
    name = "base"
    autopilot = mavlink.MAV_AUTOPILOT_GENERIC
    version = ""
    default_fence_type = 0
    wp_start_keeps_fixed_yaw = True
    condition_yaw_rate = True
    mount_control_yaw: str | None = None
    roi_commands: tuple[int, ...] = ()
    home_at_seq0 = False
    boot_mode = "STABILIZE"
    params: dict = {}
    not_armable: tuple[str, ...] = ()

    def custom_mode(self, mode: str) -> int:
        raise NotImplementedError

    def mode_name(self, mode: str) -> str:
        raise NotImplementedError

    def decode_mode(self, p1: float, p2: float, p3: float) -> str | None:
        """Internal mode name for DO_SET_MODE / SET_MODE parameters, None if unknown."""
        raise NotImplementedError

    def encode_param(self, value: float, is_int: bool) -> tuple[float, int]:
        if is_int:
            return float(int(round(value))), mavlink.MAV_PARAM_TYPE_INT32
        return float(value), mavlink.MAV_PARAM_TYPE_REAL32

    def decode_param(self, raw: float, param_type: int, is_int: bool) -> float:
        return float(raw)


#: The ArduCopter generations the simulator can be (module docstring).
ARDUPILOT_VERSIONS = ("3.5", "4.5", "master")
#: AUTOPILOT_VERSION.flight_sw_version of each: (major, minor, patch, type; 255 official, 0 dev)
_APM_SW_VERSION = {"3.5": (3, 5, 7, 255), "4.5": (4, 5, 7, 255), "master": (4, 7, 0, 0)}
#: FENCE_TYPE default: AC_FENCE_TYPE_DEFAULT (3.x: max altitude | circle; 4.x: | polygon)
_APM_FENCE_TYPE = {"3.5": 3, "4.5": 7, "master": 7}


class ArduCopter(Personality):
    name = "ardupilot"
    autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    home_at_seq0 = True
    boot_mode = "STABILIZE"
    params = APM_PARAMS
    not_armable = ("AUTO", "RTL", "LAND")

    def __init__(self, version: str = "4.5") -> None:
        check_choice("ardupilot_version", version, ARDUPILOT_VERSIONS)
        self.version = version
        major, minor, patch, kind = _APM_SW_VERSION[version]
        self.flight_sw_version = (major << 24) | (minor << 16) | (patch << 8) | kind
        self.default_fence_type = _APM_FENCE_TYPE[version]

    @property
    def wp_start_keeps_fixed_yaw(self) -> bool:
        """A waypoint start keeps a CONDITION_YAW heading when WP_YAW_BEHAVIOR = 0 (4.x)."""
        return self.version != "3.5"

    @property
    def condition_yaw_rate(self) -> bool:
        """CONDITION_YAW's rate parameter is honoured (capped at ATC_SLEW_YAW; 4.x)."""
        return self.version != "3.5"

    @property
    def mount_control_yaw(self) -> str | None:
        """What DO_MOUNT_CONTROL's yaw does to a vehicle whose mount cannot pan: None
        (3.x), 'absolute' heading (3.6-4.5) or 'offset' to the yaw target (master)."""
        return {"3.5": None, "4.5": "absolute", "master": "offset"}[self.version]

    @property
    def roi_commands(self) -> tuple[int, ...]:
        """The ROI commands this version's ``start_command`` knows."""
        if self.version == "3.5":
            return (mavlink.MAV_CMD_DO_SET_ROI,)
        return (mavlink.MAV_CMD_DO_SET_ROI, mavlink.MAV_CMD_DO_SET_ROI_LOCATION, mavlink.MAV_CMD_DO_SET_ROI_NONE)

    def custom_mode(self, mode: str) -> int:
        return APM_MODES.get(mode, 0)

    def mode_name(self, mode: str) -> str:
        return mode

    def decode_mode(self, p1, p2, p3):
        num = int(round(p2))
        for name, n in APM_MODES.items():
            if n == num:
                return APM_HOLD_LIKE.get(name, name)
        return None


class PX4(Personality):
    name = "px4"
    autopilot = mavlink.MAV_AUTOPILOT_PX4
    home_at_seq0 = False
    boot_mode = "POSCTL"
    params = PX4_PARAMS
    not_armable = ("RTL", "LAND")
    flight_sw_version = (1 << 24) | (15 << 16) | (0 << 8) | 255  # 1.15.0 release

    def custom_mode(self, mode: str) -> int:
        main, sub, _ = PX4_MODES.get(mode, (3, 0, "POSCTL"))
        return (sub << 24) | (main << 16)

    def mode_name(self, mode: str) -> str:
        return PX4_MODES.get(mode, (0, 0, mode))[2]

    def decode_mode(self, p1, p2, p3):
        main, sub = int(round(p2)), int(round(p3))
        if main == PX4_MAIN["AUTO"]:
            for name, (m, s, _) in PX4_MODES.items():
                if m == main and s == sub:
                    return name
            return None
        if main in (PX4_MAIN["POSCTL"], PX4_MAIN["ALTCTL"]):
            return "POSCTL"
        if main in (PX4_MAIN["MANUAL"], PX4_MAIN["STABILIZED"]):
            return "STABILIZE"
        return None

    def encode_param(self, value, is_int):
        if is_int:  # PX4 sends integers byte-wise in the float field
            raw = struct.unpack("<f", struct.pack("<i", int(round(value))))[0]
            return raw, mavlink.MAV_PARAM_TYPE_INT32
        return float(value), mavlink.MAV_PARAM_TYPE_REAL32

    def decode_param(self, raw, param_type, is_int):
        if param_type in (mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_UINT32,
                          mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_INT16,
                          mavlink.MAV_PARAM_TYPE_UINT8, mavlink.MAV_PARAM_TYPE_UINT16):
            return float(struct.unpack("<i", struct.pack("<f", raw))[0])
        return float(raw)


#: autopilot name -> personality class: the one table of the autopilots the simulator knows
PERSONALITIES: dict[str, type[Personality]] = {p.name: p for p in (ArduCopter, PX4)}
#: the names ``VehicleConfig.autopilot``, ``SimFleet`` and ``sim-fleet`` accept
AUTOPILOTS: tuple[str, ...] = tuple(PERSONALITIES)


def make_personality(autopilot: str, *, ardupilot_version: str = "4.5") -> Personality:
    """A new personality for ``autopilot`` (one of :data:`AUTOPILOTS`); ArduCopter
    behaves as ``ardupilot_version`` (one of :data:`ARDUPILOT_VERSIONS`)."""
    check_choice("autopilot", autopilot, AUTOPILOTS)
    if autopilot == "ardupilot":
        return ArduCopter(ardupilot_version)
    return PERSONALITIES[autopilot]()
