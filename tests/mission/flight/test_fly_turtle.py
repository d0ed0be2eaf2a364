"""The paper's Turtle Tower on four simulated ArduCopters (real MAVSDK, real simulator),
time-warped: every photo aimed as planned, from the simulator's photo records.

The scenario is ``scenarios/turtle_tower.yaml`` planned with one solver run; it climbs far
above the simulator's default 120 m fence, so the simulated vehicles' fences come from the plan (``fly-mission --sim``'s
:func:`mission.flight.simulated.plan_fence_fields`) and the pre-flight fence check reads
them back. To keep CI short only sortie 2 of the plan's sorties is flown: the second
contiguous part of the viewpoints in visiting order (walls and roofs, with the approach
and return around the structure), which climbs well above that default fence (about
190 m above the launch points); ``bench/aim_heading.py turtle`` flies them all.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import time
from pathlib import Path

import pytest
from _camera_aim import check_camera_aim

from mission.cli.plan import main as plan_main
from mission.flight.fleet_flight import FleetFlight
from mission.flight.fleet_mission import load_fleet_mission
from mission.flight.params import FlightParams
from mission.flight.simulated import SimulatedFleet
from sim.config import VehicleConfig

REPO = Path(__file__).resolve().parents[3]
SPEEDUP = 40.0
#: The sortie flown (1-based; see the module docstring).
SORTIE = 2


@pytest.fixture(scope="module")
def turtle_out(shared_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("turtle") / "out"
    assert plan_main([str(REPO / "scenarios" / "turtle_tower.yaml"), "-o", str(out), "--runs", "1"]) == 0
    return out


@pytest.mark.timeout(300)
def test_turtle_tower_sortie_on_four_arducopters(turtle_out, capsys, udp_base_port):
    full = load_fleet_mission(turtle_out)
    assert full.autopilot == "ardupilot" and max(len(d.sorties) for d in full.drones) >= SORTIE
    mission = dataclasses.replace(full, drones=tuple(dataclasses.replace(d, sorties=d.sorties[SORTIE - 1:SORTIE])
                                                     for d in full.drones))
    mj = json.loads((turtle_out / "missions.json").read_text())
    n_sorties = max(len(d["sorties"]) for d in mj["drones"])
    for d in mj["drones"]:
        d["sorties"] = d["sorties"][SORTIE - 1:SORTIE]
    highest = max(w["rel_alt_m"] for d in mj["drones"] for s in d["sorties"] for w in s["waypoints"])
    t0 = time.monotonic()
    with SimulatedFleet(mission, speedup=SPEEDUP, base_port=udp_base_port(4), seed=0) as fleet:
        flight = FleetFlight(mission, fleet.urls,
                             params=FlightParams(time_scale=SPEEDUP, sortie_timeout_s=240, land_timeout_s=60),
                             expect_sysids=True, battery_swap=fleet.battery_swap)
        asyncio.run(flight.run())
        photos = [list(v.photos) for v in fleet.vehicles]
        landed = [v.landed and not v.armed for v in fleet.vehicles]
    wall_s = time.monotonic() - t0
    assert flight.outcome == "completed" and all(landed)
    # far above the simulator's default fence: the plan's fence was flown
    assert highest > VehicleConfig().fence_alt_max_m + 30.0
    aim = check_camera_aim(mj, photos)
    with capsys.disabled():
        print(f"\n[turtle ardupilot] sortie {SORTIE} of {n_sorties}, up to {highest:.0f} m: fly wall time "
              f"{wall_s:.1f} s at speedup {SPEEDUP:g}\n{aim}")
