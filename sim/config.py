"""Vehicle settings of the simulator: one frozen, validated dataclass.

Defaults are a 3DR Solo-like quadcopter (ArduCopter): 5 m/s cruise, 2.5 m/s climb,
1.5 m/s descent, a 5200 mAh 4S battery good for about 20 minutes of hover with a
gimbal and camera. :func:`wind_config` gives the wind fields of a wind given as speed
and direction, with the gusts of the Dryden low-altitude model. Every rate and timeout that the ground station experiences in wall
time (heartbeats, telemetry, link-loss and auto-disarm timeouts, mission-protocol
retries) is in wall-clock seconds; everything the vehicle flies (speeds, battery
drain, hold times) is in simulated seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim.errors import ConfigError
from sim.personality import ARDUPILOT_VERSIONS, AUTOPILOTS
from sim.validation import check_choice, check_number


@dataclass(frozen=True)
class VehicleConfig:
    """Limits, battery, failsafes and faults of one simulated vehicle.

    Speeds in m/s, accelerations in m/s^2, angles in degrees, capacities in mAh.
    ``*_wall_s`` values are wall-clock seconds (what the ground station sees),
    the others simulated seconds.
    """

    autopilot: str = "ardupilot"
    ardupilot_version: str = "4.5"  # sim.personality.ARDUPILOT_VERSIONS: the yaw and mount rules followed
    speedup: float = 1.0
    sim_dt_s: float = 0.05
    tick_wall_s: float = 0.02
    # flight envelope
    cruise_speed_m_s: float = 5.0
    max_speed_m_s: float = 12.0
    climb_rate_m_s: float = 2.5
    descent_rate_m_s: float = 1.5
    land_speed_m_s: float = 0.5
    accel_m_s2: float = 2.5
    yaw_rate_deg_s: float = 90.0
    acceptance_radius_m: float = 2.0
    takeoff_alt_m: float = 2.5
    rtl_alt_m: float | None = None  # None: the personality's default (15 m ArduCopter, 60 m PX4)
    # environment: a steady wind (where it blows to) and a gust per vehicle
    # (sim.pointmass.Wind: first-order Gauss-Markov per horizontal axis)
    wind_n_m_s: float = 0.0
    wind_e_m_s: float = 0.0
    gust_sigma_m_s: float = 0.0
    gust_tau_s: float = 25.0
    gps_noise_m: float = 0.0
    # battery
    capacity_mah: float = 5200.0
    cells: int = 4
    hover_current_a: float = 14.0
    current_per_speed_a: float = 0.6
    battery_start_percent: float = 100.0
    low_battery_percent: float = 20.0
    # gimbal
    gimbal_pitch_min_deg: float = -90.0
    gimbal_pitch_max_deg: float = 30.0
    gimbal_yaw_min_deg: float = -180.0
    gimbal_yaw_max_deg: float = 180.0
    gimbal_rate_deg_s: float = 90.0
    mount: bool = True  # the autopilot drives the gimbal (False: mount commands are ignored)
    # failsafes
    link_loss_timeout_wall_s: float = 5.0
    link_loss_action: str = "rtl"
    auto_disarm_wall_s: float | None = 10.0
    fence_enabled: bool = True
    fence_alt_max_m: float = 120.0
    fence_radius_m: float = 500.0
    # telemetry (wall Hz)
    position_rate_hz: float = 10.0
    status_rate_hz: float = 2.0
    # mission protocol (vehicle-driven upload retries)
    mission_retry_wall_s: float = 0.1
    mission_max_retries: int = 10

    def __post_init__(self) -> None:
        check_choice("autopilot", self.autopilot, AUTOPILOTS)
        check_choice("ardupilot_version", self.ardupilot_version, ARDUPILOT_VERSIONS)
        if not isinstance(self.mount, bool):
            raise ConfigError("mount", f"must be true or false, got {self.mount!r}")
        check_number("speedup", self.speedup, lo=0, hi=1000, lo_open=True)
        check_number("sim_dt_s", self.sim_dt_s, lo=0.001, hi=0.5)
        check_number("tick_wall_s", self.tick_wall_s, lo=0.001, hi=0.5)
        for name in ("cruise_speed_m_s", "max_speed_m_s", "climb_rate_m_s", "descent_rate_m_s",
                     "land_speed_m_s", "accel_m_s2", "yaw_rate_deg_s", "acceptance_radius_m",
                     "takeoff_alt_m", "capacity_mah", "hover_current_a", "gimbal_rate_deg_s",
                     "link_loss_timeout_wall_s", "fence_alt_max_m", "fence_radius_m",
                     "position_rate_hz", "status_rate_hz", "mission_retry_wall_s"):
            check_number(name, getattr(self, name), lo=0, lo_open=True)
        check_number("cruise_speed_m_s", self.cruise_speed_m_s, lo=0, hi=self.max_speed_m_s,
                     lo_open=True)
        if self.rtl_alt_m is not None:
            check_number("rtl_alt_m", self.rtl_alt_m, lo=0, hi=1000)
        if self.auto_disarm_wall_s is not None:
            check_number("auto_disarm_wall_s", self.auto_disarm_wall_s, lo=0, lo_open=True)
        check_number("wind_n_m_s", self.wind_n_m_s, lo=-30, hi=30)
        check_number("wind_e_m_s", self.wind_e_m_s, lo=-30, hi=30)
        check_number("gust_sigma_m_s", self.gust_sigma_m_s, lo=0, hi=15)
        check_number("gust_tau_s", self.gust_tau_s, lo=0.1, hi=3600)
        check_number("gps_noise_m", self.gps_noise_m, lo=0, hi=50)
        check_number("cells", self.cells, lo=1, hi=14, integer=True)
        check_number("current_per_speed_a", self.current_per_speed_a, lo=0)
        check_number("battery_start_percent", self.battery_start_percent, lo=0, hi=100)
        check_number("low_battery_percent", self.low_battery_percent, lo=0, hi=100)
        check_number("gimbal_pitch_min_deg", self.gimbal_pitch_min_deg, lo=-180, hi=180)
        check_number("gimbal_pitch_max_deg", self.gimbal_pitch_max_deg,
                     lo=self.gimbal_pitch_min_deg, hi=180)
        check_number("gimbal_yaw_min_deg", self.gimbal_yaw_min_deg, lo=-360, hi=360)
        check_number("gimbal_yaw_max_deg", self.gimbal_yaw_max_deg,
                     lo=self.gimbal_yaw_min_deg, hi=360)
        check_choice("link_loss_action", self.link_loss_action, ("rtl", "land", "none"))
        check_number("mission_max_retries", self.mission_max_retries, lo=1, hi=1000,
                     integer=True)


#: Gust standard deviation per m/s of mean wind: the Dryden low-altitude model's
#: horizontal intensity (MIL-HDBK-1797), 0.1 W20 / (0.177 + 0.000823 h)^0.4 with h in
#: feet, at 30 m above the ground.
GUST_SIGMA_PER_WIND = 0.17
#: The Dryden model's horizontal scale length at 30 m, h / (0.177 + 0.000823 h)^1.2 ft (m).
GUST_LENGTH_M = 150.0


def wind_config(speed_m_s: float, from_deg: float = 0.0, *, gust_sigma_m_s: float | None = None) -> dict:
    """The :class:`VehicleConfig` wind fields of a wind of ``speed_m_s`` blowing from
    ``from_deg`` (degrees clockwise from north, meteorological), with gusts of
    ``gust_sigma_m_s`` (default :data:`GUST_SIGMA_PER_WIND` of the speed) and the
    correlation time :data:`GUST_LENGTH_M` / speed (the gusts blow past at the wind's
    speed; at least 1 m/s). Raises :class:`sim.errors.ConfigError` naming the value."""
    from sim.pointmass import wind_components

    check_number("wind speed", speed_m_s, lo=0, hi=30)
    check_number("wind direction", from_deg, lo=0, hi=360, hi_open=True)
    sigma = GUST_SIGMA_PER_WIND * speed_m_s if gust_sigma_m_s is None else gust_sigma_m_s
    check_number("gust", sigma, lo=0, hi=15)
    north, east = wind_components(speed_m_s, from_deg)
    return {"wind_n_m_s": round(north, 6), "wind_e_m_s": round(east, 6), "gust_sigma_m_s": float(sigma),
            "gust_tau_s": GUST_LENGTH_M / max(1.0, float(speed_m_s))}
