"""The ``--sim`` switch: the built-in simulator's fleet for a loaded plan
(:class:`SimulatedFleet`). The only mission module that imports :mod:`sim`.

Vehicle ``i`` (drone ``mission.drones[i]``, MAVLink system id ``i + 1``) stands at its
planned launch point and talks to ``base_port + i``; every vehicle flies the envelope of
the plan's vehicle profile (:class:`mission.config.vehicle_profile.VehicleProfile`, read
from missions.json), the one the planner's checks used. :func:`sim_vehicle_config`
maps it onto :class:`sim.VehicleConfig`:

=========================================  ==================================================
VehicleProfile                             sim.VehicleConfig
=========================================  ==================================================
``autopilot``                              ``autopilot`` (the simulator's personality)
``cruise_speed_m_s``                       ``cruise_speed_m_s`` (a leg without DO_CHANGE_SPEED)
``max_speed_m_s`` (10)                     ``max_speed_m_s`` (sim default 12): the cap of every
                                           commanded speed and of the airspeed
``climb_rate_m_s``, ``descent_rate_m_s``,  the same fields (the defaults agree: 2.5, 1.5,
``land_speed_m_s``, ``accel_m_s2``         0.5 m/s, 2.5 m/s^2)
``gimbal_pitch_min_deg`` / ``_max_deg``    the same fields (Solo: -90..0; sim default -90..30)
``gimbal_yaw`` False (pitch-only gimbal)   ``gimbal_yaw_min_deg = gimbal_yaw_max_deg = 0``;
                                           True keeps the simulator's -180..180
``yaw_rate_deg_s`` (30)                    ``yaw_rate_deg_s``: the vehicle's ATC_SLEW_YAW /
                                           MPC_YAWRAUTO_MAX, the rate the plan's settle holds
                                           assume (sim default 90)
``gimbal_rate_deg_s`` (60)                 ``gimbal_rate_deg_s`` (sim default 90)
``has_mount``                              ``mount``
=========================================  ==================================================

The simulated vehicles turn exactly as fast as the plan assumes, so the settle holds
(:mod:`mission.paths.settle`) are flown at their tightest. The profile's mission-side
fields (``min_speed_m_s``, ``hold_s``, ``photo_command``, ``aim``) reach the vehicle
through the items. The battery is the plan's (``hover_current_a``,
``current_per_speed_a``, and a capacity that flies ``endurance_s`` at
``cruise_speed_m_s`` in calm air, :attr:`VehicleProfile.capacity_mah`; the simulator's
failsafe stays at its 20 %, below the plan's 25 % reserve): a sortie the planner
budgets fits the simulated battery in the wind it was budgeted for.

Fence: a vehicle set up for the plan, as an operator would (:func:`plan_fence_fields`):
the simulator's default fence (120 m altitude, 500 m radius) is raised to what each
drone's plan needs plus twice :data:`mission.flight.fence.FENCE_MARGIN_M` where too low
(the Turtle Tower climbs to 251 m, the twin tower to 690 m), so ``fly-mission --sim``
flies every shipped scenario, and the pre-flight fence check
(:mod:`mission.flight.fence`) sees a vehicle that fits.

The simulator may override the envelope: ``overrides`` are :class:`sim.VehicleConfig`
fields applied last, to every vehicle; ``drone_overrides`` to one drone each (e.g. one
slower vehicle in a test). ``wind`` is (speed_m_s, from_deg), meteorological, with the
simulator's per-vehicle gusts (``gust_sigma_m_s``; default the Dryden intensity,
:func:`sim.config.wind_config`). Errors of the simulator are
wrapped: a setting out of range is a :class:`mission.flight.params.FlightParamError`, a
fleet that cannot start (a port in use) a :class:`mission.errors.FlightError`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any, Mapping

from mission.config.vehicle_profile import VehicleProfile
from mission.errors import FlightError
from mission.flight.fence import FENCE_MARGIN_M, fence_needs
from mission.flight.fleet_mission import FleetMission
from mission.flight.params import FlightParamError
from sim import ConfigError, SimError, SimFleet, SimVehicle, VehicleConfig, wind_config

log = logging.getLogger(__name__)

#: VehicleProfile fields copied to the VehicleConfig field of the same name.
SAME_NAME_FIELDS = ("cruise_speed_m_s", "max_speed_m_s", "climb_rate_m_s", "descent_rate_m_s",
                    "land_speed_m_s", "accel_m_s2", "gimbal_pitch_min_deg", "gimbal_pitch_max_deg",
                    "yaw_rate_deg_s", "gimbal_rate_deg_s")
_CONFIG_FIELDS = frozenset(f.name for f in dataclasses.fields(VehicleConfig))


def envelope_fields(profile: VehicleProfile) -> dict[str, Any]:
    """The :class:`sim.VehicleConfig` fields the profile sets (see the module docstring)."""
    out: dict[str, Any] = {name: getattr(profile, name) for name in SAME_NAME_FIELDS}
    out["autopilot"] = profile.autopilot
    out["mount"] = profile.has_mount
    # the plan's battery (VehicleProfile: endurance_s at cruise_speed_m_s in calm air)
    out["hover_current_a"] = profile.hover_current_a
    out["current_per_speed_a"] = profile.current_per_speed_a
    out["capacity_mah"] = profile.capacity_mah
    if not profile.gimbal_yaw:
        out["gimbal_yaw_min_deg"] = out["gimbal_yaw_max_deg"] = 0.0
    return out


def plan_fence_fields(mission: FleetMission) -> dict[str, Any]:
    """The :class:`sim.VehicleConfig` fence fields that fit every drone's plan: the
    simulator's defaults, raised to the plan's needs plus the margin where too low."""
    default = VehicleConfig()
    alt = max((fence_needs(d).alt_m for d in mission.drones), default=0.0)
    radius = max((fence_needs(d).radius_m for d in mission.drones), default=0.0)
    return {"fence_alt_max_m": max(default.fence_alt_max_m, float(math.ceil(alt + 2 * FENCE_MARGIN_M))),
            "fence_radius_m": max(default.fence_radius_m, float(math.ceil(radius + 2 * FENCE_MARGIN_M)))}


def sim_vehicle_config(profile: VehicleProfile, *, speedup: float = 1.0,
                       overrides: Mapping[str, Any] | None = None,
                       fence: Mapping[str, Any] | None = None) -> VehicleConfig:
    """The simulated vehicle flying ``profile``, at ``speedup``, with its fence set to
    ``fence`` (:func:`plan_fence_fields`) and ``overrides`` (VehicleConfig fields)
    applied last. Raises :class:`FlightParamError`."""
    fields = envelope_fields(profile)
    fields.update(fence or {})
    fields["speedup"] = speedup
    unknown = sorted(set(overrides or {}) - _CONFIG_FIELDS)
    if unknown:
        raise FlightParamError("overrides", f"must be sim.VehicleConfig fields, got {', '.join(unknown)}")
    fields.update(overrides or {})
    try:
        return VehicleConfig(**fields)
    except ConfigError as e:
        raise FlightParamError(f"simulated vehicle {e.field}", e.reason) from e


class SimulatedFleet:
    """One simulated vehicle per drone of ``mission``; a context manager that starts and
    stops them.

    speedup : simulated seconds per wall second.
    base_port : vehicle i sends to 127.0.0.1:``base_port + i`` (MAVSDK listens there).
    drop : packet-loss probability, both directions of every vehicle.
    seed : seed of the vehicles' random generators.
    overrides : :class:`sim.VehicleConfig` fields over the plan's envelope.
    drone_overrides : {drone_id: fields} over that, for single drones.
    wind : (speed_m_s, from_deg) or None; gust_sigma_m_s : the gusts' (None: default).

    Raises :class:`FlightParamError` (a setting out of range) or :class:`FlightError`
    (the vehicles cannot start).
    """

    def __init__(self, mission: FleetMission, *, speedup: float = 1.0, base_port: int = 14540,
                 drop: float = 0.0, seed: int = 0, overrides: Mapping[str, Any] | None = None,
                 drone_overrides: Mapping[int, Mapping[str, Any]] | None = None,
                 wind: tuple[float, float] | None = None, gust_sigma_m_s: float | None = None) -> None:
        self.mission = mission
        fields: dict[str, Any] = dict(overrides or {})
        if wind is not None or gust_sigma_m_s is not None:
            try:
                fields.update(wind_config(*(wind or (0.0, 0.0)), gust_sigma_m_s=gust_sigma_m_s))
            except ConfigError as e:
                raise FlightParamError(e.field, e.reason) from e
        fence = plan_fence_fields(mission)
        self.config = sim_vehicle_config(mission.vehicle, speedup=speedup, overrides=fields, fence=fence)
        self._index = {d.drone_id: i for i, d in enumerate(mission.drones)}
        unknown = sorted(set(drone_overrides or {}) - set(self._index))
        if unknown:
            raise FlightParamError("drone_overrides", f"must name planned drones, got {unknown}")
        self.configs = [sim_vehicle_config(mission.vehicle, speedup=speedup, fence=fence,
                                           overrides={**fields, **(drone_overrides or {}).get(d.drone_id, {})})
                        for d in mission.drones]
        try:
            self.fleet = SimFleet(n=len(mission.drones), autopilot=self.config.autopilot, speedup=speedup,
                                  homes=[d.launch for d in mission.drones], base_port=base_port, drop=drop,
                                  seed=seed, config=self.config, vehicle_configs=self.configs)
        except ConfigError as e:
            raise FlightParamError(e.field, e.reason) from e
        except (SimError, OSError) as e:
            raise FlightError(f"the simulated fleet cannot start: {e}") from e
        c = self.config
        log.info("simulated fleet: %d %s vehicles at speedup %g; envelope: cruise %g m/s, max %g m/s, "
                 "climb %g m/s, descent %g m/s, yaw %g deg/s, gimbal pitch %g..%g deg; fence %g m up, %g m out",
                 len(mission.drones), c.autopilot, c.speedup, c.cruise_speed_m_s, c.max_speed_m_s,
                 c.climb_rate_m_s, c.descent_rate_m_s, c.yaw_rate_deg_s, c.gimbal_pitch_min_deg,
                 c.gimbal_pitch_max_deg, c.fence_alt_max_m, c.fence_radius_m)

    @property
    def vehicles(self) -> list[SimVehicle]:
        """The simulated vehicles, in drone order (their ground truth, for tests)."""
        return self.fleet.vehicles

    @property
    def urls(self) -> list[str]:
        """One MAVSDK connection URL per drone, in drone order."""
        return [self.fleet.connection_url(i) for i in range(len(self.fleet))]

    def battery_swap(self, drone_id: int) -> None:
        """A full battery in drone ``drone_id`` (between sorties)."""
        self.fleet.vehicles[self._index[drone_id]].reset_battery()

    def __enter__(self) -> "SimulatedFleet":
        self.fleet.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.fleet.stop()
