"""The vehicle profile: autopilot dialect, speeds, gimbal, battery (scenario ``vehicle:``)."""

from __future__ import annotations

from dataclasses import dataclass

from mission.config.validation import check_bool, check_choice, check_number
from mission.errors import FieldError

PHOTO_COMMANDS = ("auto", "digicam", "image_start_capture")
#: How an ArduPilot mission aims the camera at a photo waypoint (see :mod:`mission.formats.dialects`).
AIM_SCHEMES = ("roi", "heading")

#: MAV_AUTOPILOT of each dialect, written as the .plan ``firmwareType``.
FIRMWARE_TYPE = {"ardupilot": 3, "px4": 12}
#: The autopilot dialects the mission side writes (the keys of :data:`FIRMWARE_TYPE`).
AUTOPILOTS = tuple(FIRMWARE_TYPE)


@dataclass(frozen=True)
class VehicleProfile:
    """How the drones fly and what their autopilot understands.

    Defaults are a 3DR Solo (ArduCopter 3.x/4.x) with its 3-axis gimbal and a GoPro.

    autopilot : 'ardupilot' (default, the Solo) | 'px4'; chooses the .plan item dialect
        and ``firmwareType`` (3 / 12).
    photo_command : 'digicam' (MAV_CMD_DO_DIGICAM_CONTROL, 203) |
        'image_start_capture' (MAV_CMD_IMAGE_START_CAPTURE, 2000, one image) |
        'auto' (digicam for ArduPilot, image_start_capture for PX4).
    max_speed_m_s : no commanded horizontal speed exceeds it.
    cruise_speed_m_s : speed of the drone with the longest leg (it sets the leg time).
    min_speed_m_s : commanded speeds are not below it (ArduCopter's WPNAV_SPEED floor
        is 0.2 m/s); a drone held at this floor arrives early (reported as spread).
    climb_rate_m_s, descent_rate_m_s : vertical speed limits (ArduCopter WPNAV_SPEED_UP
        2.5 m/s, WPNAV_SPEED_DN 1.5 m/s).
    land_speed_m_s : final descent speed of NAV_LAND (ArduCopter LAND_SPEED 0.5 m/s).
    accel_m_s2 : horizontal acceleration used for timing (ArduCopter WPNAV_ACCEL 2.5).
    yaw_rate_deg_s : the rate the vehicle's heading turns at, for the settle holds
        (:mod:`mission.paths.settle`) and the rate asked in CONDITION_YAW. ArduCopter turns
        toward an ROI or a CONDITION_YAW heading at ATC_SLEW_YAW (cdeg/s, so this is
        ATC_SLEW_YAW / 100; default 6000 on 3.4+ and 4.x, i.e. 60 deg/s; 4.x caps a
        CONDITION_YAW rate at it: ``AutoYaw::set_fixed_yaw``, 3.3-3.5 ignore the asked
        rate); PX4 turns at MPC_YAWRAUTO_MAX (deg/s, default 45). ``fly-mission`` warns
        when a vehicle's own rate is slower. Default 30: slower than both defaults, so
        the holds are long enough on a vehicle left at its defaults.
    hold_s : hover time at each photo waypoint once the heading and the gimbal have
        settled; the settle time (the turn left on arrival at ``yaw_rate_deg_s``, the
        gimbal's at ``gimbal_rate_deg_s``) is computed per waypoint and added
        (:mod:`mission.paths.settle`); the total is rounded up to whole seconds (ArduCopter
        stores NAV_WAYPOINT's hold as an integer: ``ModeAuto::verify_nav_wp``).
    gimbal_pitch_min_deg, gimbal_pitch_max_deg : the gimbal's pitch range (Solo gimbal:
        -90 straight down .. 0 horizontal); a look vector outside is clamped and reported.
    gimbal_yaw : False for the Solo gimbal (pitch only: the vehicle yaws to aim; ArduPilot
        ``AP_Mount_Backend::has_pan_control()`` false, so an ROI yaws the vehicle).
    gimbal_yaw_min_deg, gimbal_yaw_max_deg : with ``gimbal_yaw``, its range relative to
        the nose (clockwise positive); the vehicle heading takes what is beyond it
        (:func:`mission.paths.gimbal.split_aim`).
    gimbal_rate_deg_s : how fast the gimbal slews (for the settle holds). ArduPilot's mount
        drivers pass angle targets straight to the gimbal (no ArduPilot parameter limits
        it); 60 deg/s is a conservative figure for a Solo-class gimbal.
    has_mount : the autopilot drives a camera mount (ArduPilot MNT1_TYPE / MNT_TYPE != 0).
        False: no mount items are written (an ROI still yaws the vehicle: without a mount
        ArduCopter's ``AutoYaw::set_roi`` always turns the vehicle) and the gimbal pitch is
        whatever the camera is fixed at.
    aim : how an ArduPilot mission aims the camera at each photo waypoint (PX4 ignores it):
        'roi' (default) a DO_SET_ROI at a point on the planned optical axis, which every
        ArduCopter version keeps across waypoint starts and which also aims the mount;
        'heading' CONDITION_YAW and DO_MOUNT_CONTROL re-issued before every photo
        waypoint. :mod:`mission.formats.dialects` compares the two.
    endurance_s : usable flight time of a full battery (Solo with gimbal + GoPro: about
        20 minutes), flying ``cruise_speed_m_s`` in calm air.
    reserve_fraction : fraction of ``endurance_s`` kept in reserve; each sortie must fit
        in ``endurance_s * (1 - reserve_fraction)`` (in calm air, see ``design_wind_m_s``).
    hover_current_a, current_per_speed_a : the battery current, ``hover_current_a +
        current_per_speed_a * airspeed`` (a multirotor's power grows with its airspeed);
        the planner derates the budget with it for wind, and the simulator's battery is
        this one (its capacity: ``endurance_s`` at ``cruise_speed_m_s``), so the plan and
        the test bed agree on what a sortie costs. The defaults are the simulator's
        Solo-class figures (14 A hovering, 0.6 A per m/s).
    design_wind_m_s : the wind the sorties are budgeted for: every second is counted at
        the current of flying ``cruise_speed_m_s`` into it, so the budget shrinks by
        ``I(cruise) / I(cruise + design_wind)`` (0: calm air, the budget above). A plan
        flown in more wind than this can end a sortie on the battery failsafe.
    """

    autopilot: str = "ardupilot"
    photo_command: str = "auto"
    max_speed_m_s: float = 10.0
    cruise_speed_m_s: float = 5.0
    min_speed_m_s: float = 0.2
    climb_rate_m_s: float = 2.5
    descent_rate_m_s: float = 1.5
    land_speed_m_s: float = 0.5
    accel_m_s2: float = 2.5
    yaw_rate_deg_s: float = 30.0
    hold_s: float = 2.0
    gimbal_pitch_min_deg: float = -90.0
    gimbal_pitch_max_deg: float = 0.0
    gimbal_yaw: bool = False
    gimbal_yaw_min_deg: float = -180.0
    gimbal_yaw_max_deg: float = 180.0
    gimbal_rate_deg_s: float = 60.0
    has_mount: bool = True
    aim: str = "roi"
    endurance_s: float = 1200.0
    reserve_fraction: float = 0.25
    hover_current_a: float = 14.0
    current_per_speed_a: float = 0.6
    design_wind_m_s: float = 0.0

    def __post_init__(self) -> None:
        check_choice("autopilot", self.autopilot, AUTOPILOTS)
        check_choice("photo_command", self.photo_command, PHOTO_COMMANDS)
        check_number("max_speed_m_s", self.max_speed_m_s, lo=0, hi=40, lo_open=True)
        check_number("cruise_speed_m_s", self.cruise_speed_m_s, lo=0, hi=40, lo_open=True)
        if self.cruise_speed_m_s > self.max_speed_m_s:
            raise FieldError(
                "cruise_speed_m_s",
                f"must be in (0, max_speed_m_s={self.max_speed_m_s:g}], got {self.cruise_speed_m_s!r}",
            )
        check_number("min_speed_m_s", self.min_speed_m_s, lo=0, hi=self.cruise_speed_m_s, lo_open=True)
        check_number("climb_rate_m_s", self.climb_rate_m_s, lo=0, hi=20, lo_open=True)
        check_number("descent_rate_m_s", self.descent_rate_m_s, lo=0, hi=20, lo_open=True)
        check_number("land_speed_m_s", self.land_speed_m_s, lo=0, hi=10, lo_open=True)
        check_number("accel_m_s2", self.accel_m_s2, lo=0, hi=20, lo_open=True)
        check_number("yaw_rate_deg_s", self.yaw_rate_deg_s, lo=0, hi=360, lo_open=True)
        check_number("hold_s", self.hold_s, lo=0, hi=600)
        check_number("gimbal_pitch_min_deg", self.gimbal_pitch_min_deg, lo=-180, hi=90)
        check_number("gimbal_pitch_max_deg", self.gimbal_pitch_max_deg, lo=self.gimbal_pitch_min_deg, hi=90)
        check_bool("gimbal_yaw", self.gimbal_yaw)
        check_number("gimbal_yaw_min_deg", self.gimbal_yaw_min_deg, lo=-180, hi=0)
        check_number("gimbal_yaw_max_deg", self.gimbal_yaw_max_deg, lo=0, hi=180)
        check_number("gimbal_rate_deg_s", self.gimbal_rate_deg_s, lo=0, hi=720, lo_open=True)
        check_bool("has_mount", self.has_mount)
        check_choice("aim", self.aim, AIM_SCHEMES)
        check_number("endurance_s", self.endurance_s, lo=0, lo_open=True)
        check_number("reserve_fraction", self.reserve_fraction, lo=0, hi=1, hi_open=True)
        check_number("hover_current_a", self.hover_current_a, lo=0, hi=500, lo_open=True)
        check_number("current_per_speed_a", self.current_per_speed_a, lo=0, hi=100)
        check_number("design_wind_m_s", self.design_wind_m_s, lo=0, hi=30)

    @property
    def firmware_type(self) -> int:
        """MAV_AUTOPILOT of the dialect (3 ArduPilot, 12 PX4)."""
        return FIRMWARE_TYPE[self.autopilot]

    @property
    def photo(self) -> str:
        """The photo command actually used: 'digicam' or 'image_start_capture'."""
        if self.photo_command != "auto":
            return self.photo_command
        return "digicam" if self.autopilot == "ardupilot" else "image_start_capture"

    def current_a(self, airspeed_m_s: float) -> float:
        """Battery current at ``airspeed_m_s`` (the energy model of the class docstring)."""
        return self.hover_current_a + self.current_per_speed_a * max(0.0, float(airspeed_m_s))

    @property
    def capacity_mah(self) -> float:
        """The battery's charge: ``endurance_s`` at ``cruise_speed_m_s`` in calm air."""
        return self.current_a(self.cruise_speed_m_s) * self.endurance_s / 3.6

    @property
    def sortie_budget_s(self) -> float:
        """Flight time one sortie may use: ``endurance_s * (1 - reserve_fraction)``, less
        in wind: times ``I(cruise) / I(cruise + design_wind_m_s)``."""
        derate = self.current_a(self.cruise_speed_m_s) / self.current_a(self.cruise_speed_m_s + self.design_wind_m_s)
        return self.endurance_s * (1.0 - self.reserve_fraction) * derate
