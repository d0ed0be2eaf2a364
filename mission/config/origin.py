"""Where the planning frame lies on Earth (scenario ``origin:``).

The conversions that use it are in :mod:`mission.paths.geodetic`.
"""

from __future__ import annotations

from dataclasses import dataclass

from mission.config.validation import check_number


@dataclass(frozen=True)
class GeoOrigin:
    """Where the planning frame's origin is on Earth, and how the model is turned.

    Scenario section ``origin:``.

    lat_deg, lon_deg : WGS-84 position of the planning frame's origin
        (latitude in [-90, 90], longitude in [-180, 180]).
    alt_amsl_m : altitude above mean sea level of the origin (the model's z = 0).
    heading_deg : compass bearing (clockwise from true north) of the model's +y axis.

    The default is the PX4/ArduPilot SITL field in Zurich (QGroundControl's samples).
    """

    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    alt_amsl_m: float = 488.0
    heading_deg: float = 0.0

    def __post_init__(self) -> None:
        check_number("lat_deg", self.lat_deg, lo=-90, hi=90)
        check_number("lon_deg", self.lon_deg, lo=-180, hi=180)
        check_number("alt_amsl_m", self.alt_amsl_m, lo=-500, hi=9000)
        check_number("heading_deg", self.heading_deg, lo=-360, hi=360)


__all__ = ["GeoOrigin"]
