"""Point-mass multicopter dynamics in a local East-North-Up frame around home.

The airframe is a point with a heading. A position controller turns a target point
into a desired ground velocity (capped by the commanded speed, the climb and descent
rates, and ``sqrt(2 a d)`` so it brakes in time), the air-relative velocity follows it
with bounded acceleration, and a steady wind is added (the controller compensates the
wind the way a real position loop does, as long as the airspeed limit allows).
Heading turns toward its target at a bounded yaw rate. No attitude dynamics: roll and
pitch reported in ATTITUDE are derived from the acceleration (small-angle tilt).

Differences from a real multicopter: no drag model, no overshoot, no cornering
(every waypoint is reached on the straight line), no terrain; the ground is the plane
``up = 0`` through home.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

GRAVITY_M_S2 = 9.80665


def wrap_deg(angle_deg: float) -> float:
    """Wrap an angle to [-180, 180)."""
    return (angle_deg + 180.0) % 360.0 - 180.0


def heading_to_deg(de_m: float, dn_m: float) -> float:
    """Compass bearing (0 north, 90 east) of the vector (east, north), in [0, 360)."""
    return math.degrees(math.atan2(de_m, dn_m)) % 360.0


@dataclass
class PointMass:
    """Mutable state: position ``(e, n, u)`` in metres, ground velocity in m/s, heading."""

    e_m: float = 0.0
    n_m: float = 0.0
    u_m: float = 0.0
    ve_m_s: float = 0.0
    vn_m_s: float = 0.0
    vu_m_s: float = 0.0
    heading_deg: float = 0.0
    ae_m_s2: float = 0.0
    an_m_s2: float = 0.0

    @property
    def landed(self) -> bool:
        return self.u_m <= 0.02 and abs(self.vu_m_s) < 0.05

    def ground_speed_m_s(self) -> float:
        return math.hypot(self.ve_m_s, self.vn_m_s)

    def step(
        self,
        dt_s: float,
        target: tuple[float, float, float] | None,
        *,
        speed_m_s: float,
        climb_m_s: float,
        descent_m_s: float,
        accel_m_s2: float,
        max_speed_m_s: float,
        wind_en_m_s: tuple[float, float] = (0.0, 0.0),
        heading_target_deg: float | None = None,
        yaw_rate_deg_s: float = 90.0,
        airborne: bool = True,
    ) -> float:
        """Advance by ``dt_s``; return the airspeed in m/s (for the battery model).

        ``target`` of ``None`` means brake to a stop (hover in place).
        ``airborne=False`` pins the vehicle to the ground (disarmed or landed).
        """
        if not airborne:
            self.ve_m_s = self.vn_m_s = self.vu_m_s = 0.0
            self.ae_m_s2 = self.an_m_s2 = 0.0
            self.u_m = max(self.u_m, 0.0)
            return 0.0
        we, wn = wind_en_m_s
        if target is None:
            de = dn = du = 0.0
        else:
            de, dn, du = target[0] - self.e_m, target[1] - self.n_m, target[2] - self.u_m
        dh = math.hypot(de, dn)
        # desired ground velocity, braking distance respected
        vh = min(speed_m_s, math.sqrt(2.0 * accel_m_s2 * dh)) if dh > 1e-6 else 0.0
        vde, vdn = (vh * de / dh, vh * dn / dh) if dh > 1e-6 else (0.0, 0.0)
        if du >= 0:
            vdu = min(climb_m_s, math.sqrt(2.0 * accel_m_s2 * du))
        else:
            vdu = -min(descent_m_s, math.sqrt(2.0 * accel_m_s2 * -du))
        # air-relative command (compensate the wind), capped by the airspeed limit
        ade, adn = vde - we, vdn - wn
        air = math.hypot(ade, adn)
        if air > max_speed_m_s:
            ade, adn = ade * max_speed_m_s / air, adn * max_speed_m_s / air
        cur_ae, cur_an = self.ve_m_s - we, self.vn_m_s - wn
        dve, dvn, dvu = ade - cur_ae, adn - cur_an, vdu - self.vu_m_s
        dv = math.sqrt(dve * dve + dvn * dvn + dvu * dvu)
        lim = accel_m_s2 * dt_s
        if dv > lim:
            k = lim / dv
            dve, dvn, dvu = dve * k, dvn * k, dvu * k
        self.ae_m_s2, self.an_m_s2 = dve / dt_s, dvn / dt_s
        cur_ae += dve
        cur_an += dvn
        self.vu_m_s += dvu
        self.ve_m_s, self.vn_m_s = cur_ae + we, cur_an + wn
        self.e_m += self.ve_m_s * dt_s
        self.n_m += self.vn_m_s * dt_s
        self.u_m += self.vu_m_s * dt_s
        if self.u_m < 0.0:
            self.u_m = 0.0
            self.vu_m_s = max(self.vu_m_s, 0.0)
        if heading_target_deg is not None:
            err = wrap_deg(heading_target_deg - self.heading_deg)
            step = yaw_rate_deg_s * dt_s
            self.heading_deg = (self.heading_deg + max(-step, min(step, err))) % 360.0
        return math.hypot(cur_ae, cur_an)

    def tilt_deg(self) -> tuple[float, float]:
        """(roll, pitch) in degrees from the horizontal acceleration, body frame."""
        h = math.radians(self.heading_deg)
        fwd = self.ae_m_s2 * math.sin(h) + self.an_m_s2 * math.cos(h)
        right = self.ae_m_s2 * math.cos(h) - self.an_m_s2 * math.sin(h)
        pitch = -math.degrees(math.atan2(fwd, GRAVITY_M_S2))
        roll = math.degrees(math.atan2(right, GRAVITY_M_S2))
        return roll, pitch
