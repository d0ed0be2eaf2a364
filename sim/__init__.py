"""Colony's lightweight point-mass MAVLink vehicle simulator (pymavlink, MAVLink 2 over UDP).

Public names: :class:`SimFleet`, :class:`SimVehicle`, :class:`VehicleConfig`,
:class:`Photo`, :class:`SimError`, :class:`ConfigError`, :func:`wind_config`. See ``sim.vehicle`` for the protocol, clocks and
where the simulator differs from real autopilots, ``sim.executor`` for the mission
item semantics of each personality.
"""

from sim.camera import Photo
from sim.config import VehicleConfig, wind_config
from sim.errors import ConfigError, LinkError, SimError
from sim.fleet import SimFleet
from sim.vehicle import SimVehicle

__all__ = ["ConfigError", "LinkError", "Photo", "SimError", "SimFleet", "SimVehicle", "VehicleConfig", "wind_config"]
