"""Planning frame (ENU metres around a geodetic origin) <-> WGS-84. STUB: mission work."""

from __future__ import annotations

from dataclasses import dataclass

from planner.validation import check_number


@dataclass(frozen=True)
class GeoOrigin:
    """Where the planning frame's origin is on Earth, and how the model is turned.

    ``heading_deg``: compass bearing (clockwise from true north) of the model's +y axis.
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
