"""A fleet of simulated vehicles, usable from Python (tests) and from ``sim-fleet``.

Example
-------
::

    from sim.fleet import SimFleet

    with SimFleet(n=4, autopilot="ardupilot", speedup=10.0, base_port=14540) as fleet:
        url = fleet.connection_url(0)          # "udpin://0.0.0.0:14540" for MAVSDK
        v = fleet.vehicles[0]                  # SimVehicle: sysid 1, sends to 127.0.0.1:14540
        ...                                    # fly it with MAVSDK
        v.photos, v.position, v.mode_name      # what really happened

Vehicle ``i`` has system id ``i + 1`` (unique: two vehicles with one system id on
different ports would merge silently into one in MAVSDK) and sends to
``gcs_host:base_port + i``. Homes: ``homes`` (one per vehicle) or ``home`` for the first
vehicle with the others placed ``spacing_m`` apart to the east. Each vehicle draws its
randomness from ``numpy.random.default_rng([seed, i])``.
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

from sim.config import VehicleConfig
from sim.errors import ConfigError
from sim.personality import AUTOPILOTS
from sim.validation import check_choice, check_number
from sim.vehicle import SimVehicle

log = logging.getLogger(__name__)

DEFAULT_HOME = (47.397742, 8.545594, 488.0)


class SimFleet:
    """``n`` vehicles, each in its own thread; a context manager that starts and stops them.

    Parameters
    ----------
    n : int
        Number of vehicles (1..250).
    autopilot : {"ardupilot", "px4"}
        Personality of every vehicle (ArduCopter is the default: the 3DR Solo).
    speedup : float
        Simulated seconds per wall second.
    homes : sequence of (lat_deg, lon_deg, alt_amsl_m), optional
        One home per vehicle.
    home : (lat_deg, lon_deg, alt_amsl_m), optional
        Home of vehicle 0 when ``homes`` is not given; vehicle i stands ``i * spacing_m``
        east of it.
    base_port : int
        Vehicle i sends to ``gcs_host:base_port + i``.
    bind : str
        Local address the vehicles bind to (loopback unless told otherwise).
    drop : float
        Packet-loss probability applied to both directions of every vehicle.
    seed : int
        Seed of the vehicles' random generators.
    config : VehicleConfig, optional
        Settings shared by all vehicles (``autopilot`` and ``speedup`` override it).
    vehicle_configs : sequence of VehicleConfig, optional
        One per vehicle instead of ``config`` (e.g. one slower vehicle; ``autopilot``
        and ``speedup`` override each).
    """

    def __init__(self, n: int = 4, *, autopilot: str = "ardupilot", speedup: float = 1.0,
                 homes=None, home=None, base_port: int = 14540, bind: str = "127.0.0.1",
                 gcs_host: str = "127.0.0.1", drop: float = 0.0, seed: int = 0,
                 spacing_m: float = 5.0, config: VehicleConfig | None = None,
                 vehicle_configs=None) -> None:
        check_number("n", n, lo=1, hi=250, integer=True)
        check_choice("autopilot", autopilot, AUTOPILOTS)
        check_number("base_port", base_port, lo=1024, hi=65535 - n, integer=True)
        check_number("drop", drop, lo=0, hi=1)
        check_number("spacing_m", spacing_m, lo=0)
        cfg = dataclasses.replace(config or VehicleConfig(), autopilot=autopilot,
                                  speedup=float(speedup))
        if vehicle_configs is not None and len(vehicle_configs) != n:
            raise ConfigError("vehicle_configs", f"must have {n} entries, got {len(vehicle_configs)}")
        cfgs = [cfg] * n if vehicle_configs is None else [
            dataclasses.replace(c, autopilot=autopilot, speedup=float(speedup)) for c in vehicle_configs]
        if homes is None:
            lat0, lon0, alt0 = home if home is not None else DEFAULT_HOME
            dlon = spacing_m / (111_320.0 * math.cos(math.radians(lat0)))
            homes = [(lat0, lon0 + i * dlon, alt0) for i in range(n)]
        if len(homes) != n:
            raise ConfigError("homes", f"must have {n} entries, got {len(homes)}")
        for i, h in enumerate(homes):
            check_number(f"homes[{i}].lat", h[0], lo=-90, hi=90)
            check_number(f"homes[{i}].lon", h[1], lo=-180, hi=180)
            check_number(f"homes[{i}].alt", h[2], lo=-500, hi=9000)
        self.base_port = base_port
        self.config = cfg
        self.vehicles: list[SimVehicle] = []
        try:
            for i in range(n):
                v = SimVehicle(i + 1, home=tuple(homes[i]), gcs_port=base_port + i,
                               gcs_host=gcs_host, bind=bind, config=cfgs[i],
                               rng=np.random.default_rng([seed, i]))
                if drop:
                    v.set_drop(up=drop, down=drop)
                self.vehicles.append(v)
        except Exception:
            for v in self.vehicles:
                v.stop()
            raise
        self._started = False

    def connection_url(self, i: int) -> str:
        """MAVSDK connection URL of vehicle ``i`` (``udpin://0.0.0.0:PORT``)."""
        return f"udpin://0.0.0.0:{self.vehicles[i].port}"

    def start(self) -> "SimFleet":
        if not self._started:
            for v in self.vehicles:
                v.start()
            self._started = True
        return self

    def stop(self) -> None:
        for v in self.vehicles:
            v.stop()
        self._started = False

    def __enter__(self) -> "SimFleet":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def __len__(self) -> int:
        return len(self.vehicles)
