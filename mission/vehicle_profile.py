"""The vehicle profile: autopilot dialect, speeds, battery. STUB: mission work."""

from __future__ import annotations

from dataclasses import dataclass

from planner.validation import check_choice, check_number


@dataclass(frozen=True)
class VehicleProfile:
    """Defaults are a 3DR Solo (ArduCopter) with its gimbal and camera."""

    autopilot: str = "ardupilot"
    max_speed_m_s: float = 10.0
    cruise_speed_m_s: float = 5.0
    endurance_s: float = 1200.0
    reserve_fraction: float = 0.25

    def __post_init__(self) -> None:
        check_choice("autopilot", self.autopilot, ("ardupilot", "px4"))
        check_number("max_speed_m_s", self.max_speed_m_s, lo=0, hi=40, lo_open=True)
        check_number("cruise_speed_m_s", self.cruise_speed_m_s, lo=0, hi=40, lo_open=True)
        check_number("endurance_s", self.endurance_s, lo=0, lo_open=True)
        check_number("reserve_fraction", self.reserve_fraction, lo=0, hi=1, hi_open=True)
