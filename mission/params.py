"""Mission-level settings: launch points, transit altitude, safety margins. STUB: mission work."""

from __future__ import annotations

from dataclasses import dataclass

from planner.validation import check_number


@dataclass(frozen=True)
class MissionParams:
    """``home_m``: the launch point in the planning frame (None: a default beside the model)."""

    home_m: tuple[float, float, float] | None = None
    safety_margin_m: float = 5.0
    min_separation_m: float = 5.0
    max_alt_m: float = 120.0

    def __post_init__(self) -> None:
        check_number("safety_margin_m", self.safety_margin_m, lo=0)
        check_number("min_separation_m", self.min_separation_m, lo=0)
        check_number("max_alt_m", self.max_alt_m, lo=0, lo_open=True)
