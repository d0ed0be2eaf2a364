"""End to end: the default scenario planned (plan-mission), flown on four simulated
vehicles with time warp (real MAVSDK, real simulator, UDP loopback), logged to MCAP and
replayed. Once on ArduCopter through the Python API (to compare with the simulator's
ground truth), once on PX4 through the ``fly-mission`` and ``replay-flight`` CLIs.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from pathlib import Path

import numpy as np
import pymap3d
import pytest

from mission.cli_fly import main as fly_main
from mission.cli_plan import main as plan_main
from mission.cli_replay import main as replay_main
from mission.fleet_flight import FleetFlight, FlightParams, load_fleet_mission
from mission.replay import analyse_flight
from mission.telemetry_log import read_flight_log, validate_flight_log
from sim.fleet import SimFleet
from test_fly_faults import free_base_port

SPEEDUP = 20.0
GIMBAL_TOL_DEG = 2.0
PHOTO_POS_TOL_M = 3.0
HORIZONTAL_TOL_M = 3.0
# The simulator flies the horizontal and vertical channels independently, so a leg that
# climbs or descends is flown as a dog-leg, up to ~7.5 m off the straight 3D line in this
# scenario (ArduCopter's AC_WPNav keeps the straight line). Horizontally it is within
# HORIZONTAL_TOL_M; the 3D bound below is what the simulator gives today.
DEVIATION_3D_TOL_M = 8.0
# The same dog-legs bring drones closer than planned on climbing/descending legs, and at a
# 20x time warp the vehicles' 20 ms simulation tick is 0.4 simulated seconds of start skew:
# flown separations of 4.2-6 m were seen against 5 m required (5.6 m planned).
SEPARATION_TRACKING_TOL_M = 1.5


@pytest.fixture(scope="module")
def ardupilot_out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("plan_ardupilot") / "out"
    assert plan_main(["-o", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def px4_out(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("plan_px4")
    scenario = d / "small_tower_px4.yaml"
    scenario.write_text("name: small_tower_px4\nmodel:\n  procedural: small_tower\nvehicle:\n  autopilot: px4\n")
    out = d / "out"
    assert plan_main([str(scenario), "-o", str(out)]) == 0
    return out


def _horizontal_deviation(extra, drone_id: int) -> float:
    """Largest horizontal distance of the in-air samples flown towards a waypoint from the
    planned legs (top view)."""
    from mission.replay import point_polyline_distance

    tr = extra["tracks"][drone_id]
    p = next(p for p in extra["planned"] if p.drone_id == drone_id)
    poly = np.vstack([p.launch_enu] + [s.enu for s in p.sorties])
    pts = tr["enu"][tr["in_air"]]
    flat = lambda a: np.column_stack([a[:, 0], a[:, 1], np.zeros(len(a))])  # noqa: E731
    return float(point_polyline_distance(flat(pts), flat(poly)).max())


def _check_report(rep, extra, mj: dict) -> None:
    assert not rep.truncated
    by = {r.drone_id: r for r in rep.drones}
    assert sorted(by) == [d["id"] for d in mj["drones"]]
    for d in mj["drones"]:
        r = by[d["id"]]
        n_wp = sum(len(s["waypoints"]) for s in d["sorties"])
        n_photo = sum(1 for s in d["sorties"] for w in s["waypoints"] if w["photo"])
        assert r.waypoints_planned == n_wp and r.waypoints_reached == n_wp, (d["id"], r.missed_waypoints)
        assert r.photos_planned == n_photo and r.photos_taken == n_photo
        assert r.max_gimbal_error_deg is not None and r.max_gimbal_error_deg <= GIMBAL_TOL_DEG
        assert r.max_deviation_m is not None and r.max_deviation_m <= DEVIATION_3D_TOL_M
        assert _horizontal_deviation(extra, d["id"]) <= HORIZONTAL_TOL_M
        assert r.flight_time_s > 0.5 * d["sorties"][0]["flight_time_s"]
        assert r.battery_used_percent is not None and r.battery_used_percent > 0
    required = mj["checks"]["separation"]["required_m"]
    assert rep.min_separation_m >= required - SEPARATION_TRACKING_TOL_M


@pytest.mark.timeout(120)
def test_default_scenario_on_four_arducopters(ardupilot_out, tmp_path, capsys):
    mission = load_fleet_mission(ardupilot_out)
    mj = json.loads((ardupilot_out / "missions.json").read_text())
    log_path = tmp_path / "flight.mcap"
    t0 = time.monotonic()
    with SimFleet(n=len(mission.drones), autopilot="ardupilot", speedup=SPEEDUP,
                  homes=[d.launch for d in mission.drones], base_port=free_base_port(4), seed=0) as fleet:
        flight = FleetFlight(mission, [fleet.connection_url(i) for i in range(len(fleet))],
                             params=FlightParams(time_scale=SPEEDUP, sortie_timeout_s=90, land_timeout_s=30),
                             log_path=log_path, expect_sysids=True,
                             battery_swap=lambda i: fleet.vehicles[i - 1].reset_battery())
        asyncio.run(flight.run())
        sim_photos = [list(v.photos) for v in fleet.vehicles]
        landed = [v.landed for v in fleet.vehicles]
    wall_s = time.monotonic() - t0
    assert flight.outcome == "completed"
    assert all(landed)

    # the simulator's ground truth: a photo at every photo waypoint, gimbal as planned
    lat0, lon0, alt0, _ = mission.origin
    for d, photos in zip(mj["drones"], sim_photos):
        planned = [w for s in d["sorties"] for w in s["waypoints"] if w["photo"]]
        assert len(photos) == len(planned)
        for ph, w in zip(photos, planned):
            assert abs(ph.gimbal_pitch_deg - w["gimbal_pitch_deg"]) <= GIMBAL_TOL_DEG
            assert abs((ph.gimbal_yaw_deg - w["gimbal_yaw_deg"] + 180) % 360 - 180) <= GIMBAL_TOL_DEG
            e, n, u = pymap3d.geodetic2enu(ph.lat, ph.lon, ph.alt, w["lat_deg"], w["lon_deg"], w["alt_amsl_m"])
            assert math.dist((e, n, u), (0, 0, 0)) <= PHOTO_POS_TOL_M

    # the log: every schema valid JSON Schema, every message valid against it
    flog = read_flight_log(log_path)
    assert validate_flight_log(flog) == []
    assert {"missions.json", "uav1.plan", "model.ply"} <= set(flog.attachments)

    rep, extra = analyse_flight(flog, plan_dir=ardupilot_out)
    _check_report(rep, extra, mj)
    assert replay_main([str(log_path), "--plan", str(ardupilot_out)]) == 0
    table = capsys.readouterr().out
    with capsys.disabled():
        print(f"\n[e2e ardupilot] fly (connect to landed, logged) wall time: {wall_s:.1f} s at speedup {SPEEDUP:g}\n{table}")


@pytest.mark.timeout(120)
def test_default_scenario_on_four_px4_through_the_clis(px4_out, tmp_path, capsys):
    log_path = tmp_path / "px4.mcap"
    png = tmp_path / "px4.png"
    t0 = time.monotonic()
    rc = fly_main([str(px4_out), "--sim", "--speedup", f"{SPEEDUP:g}", "--base-port", str(free_base_port(4)),
                   "--log", str(log_path), "--no-live"])
    wall_s = time.monotonic() - t0
    assert rc == 0
    assert "flight completed" in capsys.readouterr().out
    assert replay_main([str(log_path), "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert png.stat().st_size > 10_000
    mj = json.loads((px4_out / "missions.json").read_text())
    assert mj["autopilot"] == "px4"
    flog = read_flight_log(log_path)
    assert validate_flight_log(flog) == []
    rep, extra = analyse_flight(flog)  # the plan attached to the log
    assert rep.to_dict() == out
    _check_report(rep, extra, mj)
    with capsys.disabled():
        print(f"\n[e2e px4] fly-mission wall time: {wall_s:.1f} s at speedup {SPEEDUP:g}")
