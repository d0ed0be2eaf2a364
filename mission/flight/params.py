"""The settings of one fleet flight (:class:`FlightParams`); a bad one raises
:class:`mission.errors.FieldError` (``FlightParamError`` is its name here)."""

from __future__ import annotations

from dataclasses import dataclass

from mission.config.validation import check_bool, check_choice, check_number
from mission.errors import FieldError

#: What the fleet does, without an operator, when a drone stopped.
ON_STOP = ("hold", "return", "land")


#: A bad flight setting: mission's one error for a field out of range.
FlightParamError = FieldError


@dataclass(frozen=True)
class FlightParams:
    """Settings of one fleet flight.

    min_battery_percent : pre-flight battery threshold.
    max_home_offset_m : largest horizontal distance between a vehicle's home and its
        planned launch point.
    gps_min_fix : smallest GPS fix type accepted (3: 3D fix).
    check_timeout_s : wall seconds to wait for the checks to pass before failing them.
    upload_attempts : uploads tried per vehicle and sortie.
    download_attempts : verifying downloads tried after each upload.
    lag_waypoints : a drone this many waypoints behind the most advanced one pauses the
        fleet (the formation flies waypoint k together).
    link_timeout_s : wall seconds without telemetry after which a vehicle counts as lost
        (MAVSDK's own heartbeat timeout is about 3 s).
    takeoff_timeout_s, sortie_timeout_s, land_timeout_s : wall-clock limits.
    time_scale : log clock rate over the wall clock (the simulator's speedup).
    on_stop : what to do, without an operator, when a drone stopped: 'hold' waits
        ``decision_timeout_s`` then returns; 'return' all return home; 'land' all land.
    decision_timeout_s : wall seconds the operator has to answer before ``on_stop``.
    force : take off although pre-flight checks failed.
    set_fence : raise each vehicle's fence limits to what the plan needs instead of
        refusing to fly (:mod:`mission.flight.fence`; ``fly-mission --set-fence``).
    live_interval_s : wall seconds between live-view refreshes on a terminal.
    formation_clock : keep the drones on the plan's clock with speed commands
        (:mod:`mission.flight.formation_keeper`); False flies the synchronised speeds
        open-loop (the lag hold remains).

    A bad value raises :class:`FlightParamError` naming the field.
    """

    min_battery_percent: float = 60.0
    max_home_offset_m: float = 10.0
    gps_min_fix: int = 3
    check_timeout_s: float = 20.0
    upload_attempts: int = 4
    download_attempts: int = 3
    lag_waypoints: int = 2
    link_timeout_s: float = 3.0
    takeoff_timeout_s: float = 60.0
    sortie_timeout_s: float = 3600.0
    land_timeout_s: float = 300.0
    time_scale: float = 1.0
    on_stop: str = "return"
    decision_timeout_s: float = 30.0
    force: bool = False
    set_fence: bool = False
    live_interval_s: float = 0.5
    formation_clock: bool = True

    def __post_init__(self) -> None:
        check_number("min_battery_percent", self.min_battery_percent, lo=0, hi=100)
        check_number("max_home_offset_m", self.max_home_offset_m, lo=0, lo_open=True)
        check_number("gps_min_fix", self.gps_min_fix, lo=0, hi=6)
        check_number("check_timeout_s", self.check_timeout_s, lo=0)
        check_number("upload_attempts", self.upload_attempts, lo=1, hi=100)
        check_number("download_attempts", self.download_attempts, lo=1, hi=100)
        check_number("lag_waypoints", self.lag_waypoints, lo=1)
        check_number("link_timeout_s", self.link_timeout_s, lo=0, lo_open=True)
        check_number("takeoff_timeout_s", self.takeoff_timeout_s, lo=0, lo_open=True)
        check_number("sortie_timeout_s", self.sortie_timeout_s, lo=0, lo_open=True)
        check_number("land_timeout_s", self.land_timeout_s, lo=0, lo_open=True)
        check_number("time_scale", self.time_scale, lo=0, lo_open=True, hi=10000)
        check_choice("on_stop", self.on_stop, ON_STOP)
        check_number("decision_timeout_s", self.decision_timeout_s, lo=0)
        check_number("live_interval_s", self.live_interval_s, lo=0, lo_open=True)
        check_bool("formation_clock", self.formation_clock)
