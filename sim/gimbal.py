"""A two-axis (pitch, yaw) gimbal with angle limits and a slew rate.

Angles in degrees: pitch 0 is level, negative down; yaw is relative to the vehicle's
nose (body frame), positive clockwise. Commands outside the limits are clamped (as
ArduPilot's mount library and PX4's gimbal manager do). An earth-frame yaw command
(``yaw_lock``) is converted to body frame at every step. A gimbal whose yaw range is
empty (``yaw_min_deg == yaw_max_deg``) has no yaw axis (:attr:`has_pan`: ArduPilot's
``AP_Mount_Backend::has_pan_control()``), like the 3DR Solo's.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim.pointmass import wrap_deg


@dataclass
class Gimbal:
    pitch_min_deg: float = -90.0
    pitch_max_deg: float = 30.0
    yaw_min_deg: float = -180.0
    yaw_max_deg: float = 180.0
    rate_deg_s: float = 90.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0
    target_pitch_deg: float = 0.0
    target_yaw_deg: float = 0.0
    yaw_earth_deg: float | None = None

    def command(self, pitch_deg: float, yaw_deg: float, *, yaw_lock: bool = False) -> None:
        self.target_pitch_deg = min(self.pitch_max_deg, max(self.pitch_min_deg, pitch_deg))
        if yaw_lock:
            self.yaw_earth_deg = yaw_deg % 360.0
        else:
            self.yaw_earth_deg = None
            self.target_yaw_deg = self._clamp_yaw(yaw_deg)

    def _clamp_yaw(self, yaw_deg: float) -> float:
        y = wrap_deg(yaw_deg) if self.yaw_max_deg - self.yaw_min_deg <= 360.0 else yaw_deg
        return min(self.yaw_max_deg, max(self.yaw_min_deg, y))

    def step(self, dt_s: float, vehicle_heading_deg: float) -> None:
        if self.yaw_earth_deg is not None:
            self.target_yaw_deg = self._clamp_yaw(self.yaw_earth_deg - vehicle_heading_deg)
        lim = self.rate_deg_s * dt_s
        self.pitch_deg += max(-lim, min(lim, self.target_pitch_deg - self.pitch_deg))
        self.yaw_deg += max(-lim, min(lim, self.target_yaw_deg - self.yaw_deg))

    @property
    def has_pan(self) -> bool:
        """The gimbal has a yaw axis."""
        return self.yaw_max_deg > self.yaw_min_deg

    @property
    def settled(self) -> bool:
        return (abs(self.pitch_deg - self.target_pitch_deg) < 0.5
                and abs(self.yaw_deg - self.target_yaw_deg) < 0.5)
