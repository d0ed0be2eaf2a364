"""A simple battery: charge counted in mAh, current from hover plus airspeed.

Current draw is ``hover_current_a + current_per_speed_a * airspeed`` in flight and a
small idle draw on the ground (0.5 A disarmed, 3 A armed). Voltage follows a linear
open-circuit curve per cell from 4.2 V (full) to 3.5 V (empty) minus a small sag
proportional to the current. Differences from a real LiPo: no non-linear discharge
knee, no temperature, no ageing; percent remaining is exactly the charge fraction.
"""

from __future__ import annotations

from dataclasses import dataclass

CELL_FULL_V = 4.2
CELL_EMPTY_V = 3.5
SAG_OHM = 0.01


@dataclass
class Battery:
    capacity_mah: float = 5200.0
    cells: int = 4
    hover_current_a: float = 14.0
    current_per_speed_a: float = 0.6
    consumed_mah: float = 0.0
    current_a: float = 0.0

    @property
    def remaining_fraction(self) -> float:
        return max(0.0, 1.0 - self.consumed_mah / self.capacity_mah)

    @property
    def percent(self) -> float:
        return 100.0 * self.remaining_fraction

    @property
    def voltage_v(self) -> float:
        cell = CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * self.remaining_fraction
        return max(0.0, self.cells * cell - SAG_OHM * self.current_a)

    def set_percent(self, percent: float) -> None:
        self.consumed_mah = self.capacity_mah * (1.0 - max(0.0, min(100.0, percent)) / 100.0)

    def step(self, dt_s: float, *, airborne: bool, armed: bool, airspeed_m_s: float) -> None:
        if airborne:
            self.current_a = self.hover_current_a + self.current_per_speed_a * airspeed_m_s
        else:
            self.current_a = 3.0 if armed else 0.5
        self.consumed_mah = min(self.capacity_mah,
                                self.consumed_mah + self.current_a * dt_s / 3.6)
