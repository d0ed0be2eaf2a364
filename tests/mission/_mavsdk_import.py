"""MAVSDK's own mission importers, run without a real vehicle.

``MissionRaw`` needs a ``System``: we give MAVSDK one by sending it MAVLink heartbeats
(pymavlink, UDP loopback) of a quadrotor with the chosen autopilot, then call
``MissionRaw.import_qgroundcontrol_mission`` / ``import_mission_planner_mission`` of
``mavsdk.asyncio`` on files. With an ArduPilot heartbeat the importers insert home at
seq 0, as they do for a real ArduCopter.
"""

from __future__ import annotations

import asyncio
import socket
import threading
import time

from pymavlink import mavutil


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class MavsdkImporter:
    """Run MAVSDK's importers on files, blocking. Close with :meth:`close`."""

    def __init__(self, autopilot: str = "ardupilot"):
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync

        self.autopilot = autopilot
        self.loop = asyncio.new_event_loop()
        self._stop = threading.Event()
        port = _free_udp_port()
        ap = mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA if autopilot == "ardupilot" else mavutil.mavlink.MAV_AUTOPILOT_PX4

        def beat():
            conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
            while not self._stop.is_set():
                conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR, ap, 0, 0, 0)
                time.sleep(0.05)
            conn.close()

        async def setup():
            cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
            sdk = Mavsdk(cfg)
            await sdk.__aenter__()
            await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await sdk.first_autopilot(timeout_s=10.0)
            if system is None:
                raise RuntimeError("MAVSDK did not see the heartbeat")
            return sdk, MissionRawAsync(system)

        self._thread = threading.Thread(target=beat, daemon=True)
        self._thread.start()
        self.sdk, self.mission_raw = self.loop.run_until_complete(setup())

    def import_plan(self, path) -> list:
        data = self.loop.run_until_complete(self.mission_raw.import_qgroundcontrol_mission(str(path)))
        return list(data.mission_items), list(data.geofence_items)

    def import_waypoints(self, path) -> list:
        data = self.loop.run_until_complete(self.mission_raw.import_mission_planner_mission(str(path)))
        return list(data.mission_items)

    def close(self) -> None:
        self._stop.set()
        try:
            self.loop.run_until_complete(self.sdk.__aexit__(None, None, None))
        finally:
            self.loop.close()
            self._thread.join(timeout=2)
