"""Point-mass multicopter dynamics in a local East-North-Up frame around home.

The airframe is a point with a heading. A position controller turns a target point
into a desired ground velocity, the air-relative velocity follows it with bounded
acceleration, and a steady wind is added (the controller compensates the wind the way
a real position loop does, as long as the airspeed limit allows). Heading turns toward
its target at a bounded yaw rate. No attitude dynamics: roll and pitch reported in
ATTITUDE are derived from the acceleration (small-angle tilt).

Straight legs. Every target is flown along the straight 3D segment from the *leg
origin* to the target, as ArduCopter's AC_WPNav and PX4's position controller fly the
line between waypoints (a climbing or descending leg is not a dog-leg). The leg origin
is set when the target changes (by more than ``LEG_CHANGE_M``): the previous target if
the vehicle is within ``LEG_JOIN_RADIUS_M`` of it (the previous waypoint, reached within
its acceptance radius: the vehicle then tracks the planned polyline), otherwise the
current position (a leg started from wherever the vehicle is, e.g. after a hold or a
mode change); a target below the ground (a descent to touchdown) has the vertical
line through it. The desired velocity is

* along the line: ``min(v_line, sqrt_controller(r))`` with ``r`` the distance left
  along the line (about ``sqrt(2 a r)``: it brakes to stop at the target) and
  ``v_line`` the largest speed whose horizontal component is within the commanded
  horizontal speed and whose vertical component is within the climb or descent rate
  (WPNAV_SPEED, WPNAV_SPEED_UP / _DN applied to the 3D segment's components, as
  AC_WPNav does);
* plus a cross-track correction toward the closest point of the segment, from a
  square-root controller (gain ``CROSS_TRACK_GAIN_1_S``, braking at ``a``), like
  ArduCopter's ``sqrt_controller`` on the position error, using at most
  ``CROSS_TRACK_SHARE`` of each speed limit. Past the end of the segment the
  correction points at the target itself.

The along-line speed is reduced as far as needed for the sum to keep the horizontal
and vertical limits (the correction has priority), and the components are finally
clamped to their limits. The acceleration limit caps the change of the 3D velocity,
scaled as a whole (giving the part across the leg priority tracks turns tighter but
makes a fast drone lose ~1 s more than a slow one at every sharp non-stop turn, which
desynchronises a formation whose legs were timed rest to rest). Targets that move
every step (RTL's climb above the current point, LAND's reposition) become a new leg
from the current position each step, i.e. direct pursuit: takeoff, land and RTL's
climb and descent are vertical, RTL's return is level, as on the real autopilots
(those phases are chosen by sim.guidance, which sets the targets).

Wind (:class:`Wind`): a steady wind plus a gust per vehicle, added to the air-relative
velocity. The position controller compensates it (the desired *ground* velocity is
flown, the air velocity being that less the wind), as ArduCopter's AC_PosControl does:
the ground track is held and the commanded speed is over the ground, so a wind changes
the ground speed only where the airspeed limit (``max_speed_m_s``) cuts in (into a head
wind) and, while the air velocity catches up at ``accel_m_s2``, when it changes (a
gust). A real copter's limit is its lean angle (ANGLE_MAX, the drag at that tilt), not
a fixed airspeed; the point mass has no drag, so the cap stands for it.

Differences from a real multicopter: one acceleration limit for all axes (no separate
WPNAV_ACCEL_Z / jerk limit, so no S-curves), no drag model, no corner blending: at a
waypoint passed without a hold the next leg starts at the acceptance radius with the
vehicle still moving (about 3 m/s at 2 m for 5 m/s legs), so it swings out of the
corner by up to ~v^2 / 2a = 2 m before the cross-track correction has it back on the
line (ArduCopter 4.x's S-curves round the corner on the inside instead); no terrain;
the ground is the plane ``up = 0`` through home.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

GRAVITY_M_S2 = 9.80665
# a target that moved less than this is the same leg
LEG_CHANGE_M = 1e-3
# a new leg starts from the previous target if the vehicle is this close to it (the
# acceptance radius, 2 m by default, reached it), else from the vehicle's position
LEG_JOIN_RADIUS_M = 5.0
# legs shorter than this are flown straight at the target (no line to track)
MIN_LEG_M = 0.05
# gains of the square-root position controllers (ArduCopter's POS_XY_P is 1 /s; the
# point mass has no attitude lag, so a stiffer loop is stable: e' = -k e, k dt = 0.1
# at 50 ms): the cross-track correction, and the braking along the line (linear in the
# last a / k^2 = 0.6 m at 2.5 m/s^2, so the stop does not overshoot the waypoint)
CROSS_TRACK_GAIN_1_S = 2.0
POSITION_GAIN_1_S = 2.0
# the cross-track correction uses at most this share of each speed limit, so the
# vehicle keeps moving along its line while it returns to it
CROSS_TRACK_SHARE = 0.5
# slack on the speed limits when fitting the cross-track correction (m/s)
_LIMIT_TOL_M_S = 1e-6


def wind_components(speed_m_s: float, from_deg: float) -> tuple[float, float]:
    """(north, east) velocity in m/s of a wind of ``speed_m_s`` blowing *from* the
    compass direction ``from_deg`` (meteorological: 0 from the north, 90 from the east)."""
    r = math.radians(from_deg)
    return -speed_m_s * math.cos(r), -speed_m_s * math.sin(r)


class Wind:
    """A steady wind and a gust, per vehicle (each its own seeded generator).

    The gust is a first-order Gauss-Markov process on each horizontal axis (the
    Dryden model's horizontal spectrum to first order): stationary standard deviation
    ``gust_sigma_m_s``, correlation time ``gust_tau_s``, drawn exactly for each step
    ``dt``: ``g <- g exp(-dt / tau) + sigma sqrt(1 - exp(-2 dt / tau)) N(0, 1)``,
    starting from its stationary distribution. Horizontal only.

    Parameters
    ----------
    north_m_s, east_m_s : the steady wind's velocity (where it blows to).
    gust_sigma_m_s, gust_tau_s : the gust's standard deviation and correlation time.
    rng : numpy.random.Generator of this vehicle's gust (not shared with the link's
        losses, so the gusts do not depend on packet timing).
    """

    def __init__(self, north_m_s: float = 0.0, east_m_s: float = 0.0, *, gust_sigma_m_s: float = 0.0,
                 gust_tau_s: float = 25.0, rng: np.random.Generator | None = None) -> None:
        self.north_m_s = float(north_m_s)
        self.east_m_s = float(east_m_s)
        self.sigma = float(gust_sigma_m_s)
        self.tau = float(gust_tau_s)
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self.gust_en = tuple(self._rng.normal(0.0, self.sigma, 2)) if self.sigma > 0 else (0.0, 0.0)

    def step(self, dt_s: float) -> tuple[float, float]:
        """Advance the gust by ``dt_s`` (simulated); the wind (east, north) in m/s."""
        if self.sigma > 0 and dt_s > 0:
            k = math.exp(-dt_s / self.tau)
            w = self.sigma * math.sqrt(1.0 - k * k)
            r = self._rng.normal(0.0, 1.0, 2)
            self.gust_en = (self.gust_en[0] * k + w * r[0], self.gust_en[1] * k + w * r[1])
        return self.east_m_s + self.gust_en[0], self.north_m_s + self.gust_en[1]


def wrap_deg(angle_deg: float) -> float:
    """Wrap an angle to [-180, 180)."""
    return (angle_deg + 180.0) % 360.0 - 180.0


def heading_to_deg(de_m: float, dn_m: float) -> float:
    """Compass bearing (0 north, 90 east) of the vector (east, north), in [0, 360)."""
    return math.degrees(math.atan2(de_m, dn_m)) % 360.0


def sqrt_controller(error_m: float, gain_1_s: float, accel_m_s2: float) -> float:
    """Speed (m/s) that closes a position error ``error_m`` >= 0: ``gain * error`` near
    zero, ``sqrt(2 a (error - a / 2 gain^2))`` beyond ``a / gain^2`` (so it can stop
    in time), continuous in value and slope, as ArduCopter's ``sqrt_controller``."""
    if gain_1_s <= 0:
        return math.sqrt(2.0 * accel_m_s2 * error_m)
    linear_m = accel_m_s2 / (gain_1_s * gain_1_s)
    if error_m <= linear_m:
        return gain_1_s * error_m
    return math.sqrt(2.0 * accel_m_s2 * (error_m - 0.5 * linear_m))


def _fit_along(v: float, u: tuple[float, float, float], x: tuple[float, float, float],
               speed_m_s: float, climb_m_s: float, descent_m_s: float) -> float:
    """The largest along-line speed in [0, v] such that ``u v + x`` keeps its horizontal
    component within ``speed_m_s`` and its vertical one within [-descent, climb]; 0 if
    the correction ``x`` alone exceeds a limit."""
    if v <= 0.0:
        return 0.0
    ux, uy, uz = u
    xx, xy, xz = x
    s_max = speed_m_s + _LIMIT_TOL_M_S
    # horizontal: |u_h k v + x_h|^2 <= S^2, a quadratic in k in [0, 1]
    a = (ux * ux + uy * uy) * v * v
    b = 2.0 * v * (ux * xx + uy * xy)
    c = xx * xx + xy * xy - s_max * s_max
    if c > 0.0:
        return 0.0
    k = 1.0
    if a > 1e-12:
        k = min(k, (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a))
    # vertical: -D <= u_z k v + x_z <= C
    if not (-descent_m_s - _LIMIT_TOL_M_S <= xz <= climb_m_s + _LIMIT_TOL_M_S):
        return 0.0
    w = uz * v
    if w > 1e-12:
        k = min(k, (climb_m_s + _LIMIT_TOL_M_S - xz) / w)
    elif w < -1e-12:
        k = min(k, (-descent_m_s - _LIMIT_TOL_M_S - xz) / w)
    return v * max(0.0, k)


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
    # the leg being flown: straight from leg_origin to leg_target (ENU, m); None: none
    leg_origin: tuple[float, float, float] | None = field(default=None, repr=False)
    leg_target: tuple[float, float, float] | None = field(default=None, repr=False)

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

        ``target`` of ``None`` means brake to a stop (hover in place); any other target
        is flown along the straight line from the leg origin (see the module docstring).
        ``speed_m_s`` bounds the horizontal ground speed, ``climb_m_s`` / ``descent_m_s``
        the vertical one, ``accel_m_s2`` the change of the air-relative velocity,
        ``max_speed_m_s`` the horizontal airspeed. ``airborne=False`` pins the vehicle
        to the ground (disarmed or landed).
        """
        if not airborne:
            self.ve_m_s = self.vn_m_s = self.vu_m_s = 0.0
            self.ae_m_s2 = self.an_m_s2 = 0.0
            self.u_m = max(self.u_m, 0.0)
            self.leg_origin = self.leg_target = None
            return 0.0
        we, wn = wind_en_m_s
        if target is None:
            self.leg_origin = self.leg_target = None
            vde = vdn = vdu = 0.0
        else:
            vde, vdn, vdu = self._line_velocity(
                (float(target[0]), float(target[1]), float(target[2])),
                speed_m_s=max(0.0, speed_m_s), climb_m_s=max(0.0, climb_m_s),
                descent_m_s=max(0.0, descent_m_s), accel_m_s2=accel_m_s2)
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

    # --- straight-line guidance ------------------------------------------------
    def _set_leg(self, target: tuple[float, float, float]) -> None:
        """Start a new leg toward ``target`` if it is not the current one."""
        prev = self.leg_target
        if prev is not None and math.dist(prev, target) <= LEG_CHANGE_M:
            return
        here = (self.e_m, self.n_m, self.u_m)
        if (prev is not None and math.dist(here, prev) <= LEG_JOIN_RADIUS_M
                and math.dist(prev, target) >= MIN_LEG_M):
            origin = prev
        else:
            origin = here
        if target[2] < 0.0:
            # a target below the ground is a descent to touchdown (LAND, RTL's last
            # phase aim below it): straight down through the target's horizontal
            # position, not along a slant from a hold point a metre away
            origin = (target[0], target[1], origin[2])
        self.leg_origin = origin
        self.leg_target = target

    def _line_velocity(self, target: tuple[float, float, float], *, speed_m_s: float,
                       climb_m_s: float, descent_m_s: float,
                       accel_m_s2: float) -> tuple[float, float, float]:
        """Desired ground velocity (east, north, up) in m/s on the leg to ``target``."""
        self._set_leg(target)
        p = (self.e_m, self.n_m, self.u_m)
        o = self.leg_origin
        seg = (target[0] - o[0], target[1] - o[1], target[2] - o[2])
        length = math.sqrt(seg[0] ** 2 + seg[1] ** 2 + seg[2] ** 2)
        if length < MIN_LEG_M:  # degenerate leg: fly straight at the target
            o = p
            seg = (target[0] - p[0], target[1] - p[1], target[2] - p[2])
            length = math.sqrt(seg[0] ** 2 + seg[1] ** 2 + seg[2] ** 2)
        if length < 1e-9:
            return 0.0, 0.0, 0.0
        ux, uy, uz = seg[0] / length, seg[1] / length, seg[2] / length
        along = (p[0] - o[0]) * ux + (p[1] - o[1]) * uy + (p[2] - o[2]) * uz
        along = min(max(along, 0.0), length)
        # cross-track correction toward the closest point of the segment
        ex = o[0] + along * ux - p[0]
        ey = o[1] + along * uy - p[1]
        ez = o[2] + along * uz - p[2]
        err = math.sqrt(ex * ex + ey * ey + ez * ez)
        if err > 1e-9:
            k = sqrt_controller(err, CROSS_TRACK_GAIN_1_S, accel_m_s2) / err
            xx, xy, xz = ex * k, ey * k, ez * k
            # the correction takes at most CROSS_TRACK_SHARE of each limit
            xh = math.hypot(xx, xy)
            cap = CROSS_TRACK_SHARE * speed_m_s
            if xh > cap:
                xx, xy = xx * cap / xh, xy * cap / xh
            xz = min(CROSS_TRACK_SHARE * climb_m_s, max(-CROSS_TRACK_SHARE * descent_m_s, xz))
        else:
            xx = xy = xz = 0.0
        # along the line: the components' limits, and braking to stop at the target
        uh = math.hypot(ux, uy)
        v_line = math.inf
        if uh > 1e-9:
            v_line = speed_m_s / uh
        if uz > 1e-9:
            v_line = min(v_line, climb_m_s / uz)
        elif uz < -1e-9:
            v_line = min(v_line, descent_m_s / -uz)
        v = min(v_line, sqrt_controller(length - along, POSITION_GAIN_1_S, accel_m_s2))
        v = _fit_along(v, (ux, uy, uz), (xx, xy, xz), speed_m_s, climb_m_s, descent_m_s)
        vx, vy, vz = ux * v + xx, uy * v + xy, uz * v + xz
        vh = math.hypot(vx, vy)
        if vh > speed_m_s:
            vx, vy = vx * speed_m_s / vh, vy * speed_m_s / vh
        vz = min(climb_m_s, max(-descent_m_s, vz))
        return vx, vy, vz

    def tilt_deg(self) -> tuple[float, float]:
        """(roll, pitch) in degrees from the horizontal acceleration, body frame."""
        h = math.radians(self.heading_deg)
        fwd = self.ae_m_s2 * math.sin(h) + self.an_m_s2 * math.cos(h)
        right = self.ae_m_s2 * math.cos(h) - self.an_m_s2 * math.sin(h)
        pitch = -math.degrees(math.atan2(fwd, GRAVITY_M_S2))
        roll = math.degrees(math.atan2(right, GRAVITY_M_S2))
        return roll, pitch
