"""The --sim switch (mission.flight.simulated): the simulated vehicles fly the plan's
vehicle envelope.

The flight tests use the real fly-mission CLI, real MAVSDK and the real simulator over
UDP loopback on free ports. The simulator's own state (simulated time, true position)
is sampled from a thread while it flies: that ground truth does not depend on when
telemetry reached the ground station.
"""

from __future__ import annotations

import json
import logging
import math
import threading
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pymap3d
import pytest
from _synthetic_flight import SHIFT, _missions_doc, _plan_doc

import mission.flight.simulated as simulated
from mission.cli.fly import main as fly_main
from mission.formats.manifest import seal_plan_set
from mission.config.vehicle_profile import VehicleProfile
from mission.flight.fleet_mission import load_fleet_mission
from mission.flight.params import FlightParamError
from mission.flight.simulated import SimulatedFleet, sim_vehicle_config
from sim import SimFleet, VehicleConfig

SPEEDUP = 20.0
ALT = 10.0
#: long legs, so that most of the flight is at the commanded speed
WPS = np.array([[0.0, 10.0, ALT], [100.0, 10.0, ALT], [100.0, 60.0, ALT]])
#: the speed every leg asks for (DO_CHANGE_SPEED), above the slow profile's maximum
COMMANDED_M_S = 8.0
SLOW = VehicleProfile(max_speed_m_s=3.0, cruise_speed_m_s=2.0)
#: window of simulated time over which the flown speed is measured
WINDOW_S = 4.0


# ---------------------------------------------------------------------------------
# The mapping
# ---------------------------------------------------------------------------------
def test_the_default_profile_sets_the_simulated_envelope():
    cfg = sim_vehicle_config(VehicleProfile(), speedup=7.0)
    p = VehicleProfile()
    assert (cfg.autopilot, cfg.speedup) == ("ardupilot", 7.0)
    assert (cfg.cruise_speed_m_s, cfg.max_speed_m_s) == (p.cruise_speed_m_s, p.max_speed_m_s) == (5.0, 10.0)
    assert cfg.max_speed_m_s != VehicleConfig().max_speed_m_s  # 10 m/s, not sim's own 12
    assert (cfg.climb_rate_m_s, cfg.descent_rate_m_s, cfg.land_speed_m_s, cfg.accel_m_s2) == (
        p.climb_rate_m_s, p.descent_rate_m_s, p.land_speed_m_s, p.accel_m_s2)
    # the Solo gimbal: -90..0 pitch, no yaw
    assert (cfg.gimbal_pitch_min_deg, cfg.gimbal_pitch_max_deg) == (-90.0, 0.0)
    assert (cfg.gimbal_yaw_min_deg, cfg.gimbal_yaw_max_deg) == (0.0, 0.0)
    # the vehicle turns (ATC_SLEW_YAW) and slews its gimbal as fast as the plan's settle
    # holds assume, not at the simulator's own 90 deg/s
    assert (cfg.yaw_rate_deg_s, cfg.gimbal_rate_deg_s) == (p.yaw_rate_deg_s, p.gimbal_rate_deg_s) == (30.0, 60.0)
    assert cfg.yaw_rate_deg_s != VehicleConfig().yaw_rate_deg_s
    assert cfg.mount is p.has_mount is True


def test_the_simulated_battery_is_the_plans_and_fits_its_budget():
    """The simulator's battery is the plan's energy model with the capacity that flies
    endurance_s at cruise in calm air; a sortie budgeted for a wind leaves the plan's
    reserve at the current of cruising into that wind (the budget shrinks with it)."""
    from sim.battery import Battery
    p = VehicleProfile()
    cfg = sim_vehicle_config(p)
    assert (cfg.hover_current_a, cfg.current_per_speed_a) == (p.hover_current_a, p.current_per_speed_a) == (14.0, 0.6)
    assert cfg.capacity_mah == pytest.approx((14.0 + 0.6 * 5.0) * 1200.0 / 3.6)
    for wind in (0.0, 6.0):
        q = VehicleProfile(design_wind_m_s=wind)
        b = Battery(capacity_mah=sim_vehicle_config(q).capacity_mah, hover_current_a=14.0, current_per_speed_a=0.6)
        # the whole budget flown at cruise into the design wind (the worst case it is for)
        for _ in range(int(q.sortie_budget_s)):
            b.step(1.0, airborne=True, armed=True, airspeed_m_s=q.cruise_speed_m_s + wind)
        assert b.percent == pytest.approx(100 * q.reserve_fraction, abs=0.2)
    assert VehicleProfile(design_wind_m_s=6.0).sortie_budget_s == pytest.approx(900.0 * 17.0 / 20.6)
    assert VehicleProfile().sortie_budget_s == pytest.approx(900.0)


def test_a_profile_with_a_yawing_gimbal_keeps_the_simulators_yaw_range():
    cfg = sim_vehicle_config(VehicleProfile(autopilot="px4", gimbal_yaw=True, gimbal_pitch_max_deg=20.0))
    assert cfg.autopilot == "px4"
    assert (cfg.gimbal_yaw_min_deg, cfg.gimbal_yaw_max_deg) == (VehicleConfig().gimbal_yaw_min_deg,
                                                                VehicleConfig().gimbal_yaw_max_deg)
    assert cfg.gimbal_pitch_max_deg == 20.0


def test_overrides_are_applied_over_the_profile():
    cfg = sim_vehicle_config(SLOW, overrides={"max_speed_m_s": 2.5, "yaw_rate_deg_s": 45.0})
    assert (cfg.max_speed_m_s, cfg.cruise_speed_m_s, cfg.yaw_rate_deg_s) == (2.5, 2.0, 45.0)


@pytest.mark.parametrize(
    "overrides, message",
    [({"max_speed": 3.0}, "overrides must be sim.VehicleConfig fields, got max_speed"),
     ({"max_speed_m_s": 1.0}, "simulated vehicle cruise_speed_m_s must be in (0, 1], got 2.0")],
    ids=["unknown-field", "cruise-above-max"],
)
def test_bad_overrides_raise_a_mission_error(overrides, message):
    with pytest.raises(FlightParamError) as ei:
        sim_vehicle_config(SLOW, overrides=overrides)
    assert str(ei.value) == message


def test_a_bad_simulator_option_is_a_flight_param_error(tmp_path):
    out = _write_out(tmp_path / "out", SLOW)
    with pytest.raises(FlightParamError, match=r"^drop must be in \[0, 1\], got 2"):
        SimulatedFleet(load_fleet_mission(out), drop=2.0)


# ---------------------------------------------------------------------------------
# Flown
# ---------------------------------------------------------------------------------
def _write_out(out: Path, profile: VehicleProfile | None) -> Path:
    """Two drones, legs of 10, 100 and 50 m, each leg asking COMMANDED_M_S; missions.json
    carries ``profile`` (None: an output written before missions.json had one)."""
    out.mkdir(parents=True, exist_ok=True)
    launches = {1: np.zeros(3), 2: SHIFT}
    doc = _missions_doc([(d, launches[d], WPS + launches[d], set()) for d in (1, 2)])
    change_speed = {"type": "SimpleItem", "command": 178, "frame": 2, "autoContinue": True,
                    "params": [1, COMMANDED_M_S, -1, 0, 0, 0, 0]}
    for d, drone in zip((1, 2), doc["drones"]):
        plan = _plan_doc(launches[d], WPS + launches[d], set())
        plan["mission"]["items"].insert(1, change_speed)  # right after the take-off
        for w in drone["sorties"][0]["waypoints"]:
            w["plan_seq"] += 1
        (out / f"uav{d}.plan").write_text(json.dumps(plan))
    if profile is not None:
        doc["vehicle"] = asdict(profile)
    (out / "missions.json").write_text(json.dumps(doc))
    seal_plan_set(out)  # a plan set as plan-mission seals it (fly-mission checks it)
    return out


class _RecordingFleet(SimFleet):
    """The real SimFleet, with a thread sampling each vehicle's simulated time and true
    position while it runs (a sample is kept only if no simulation step came between
    reading the time and the position)."""

    made: list["_RecordingFleet"] = []

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.samples: list[list[tuple[float, float, float]]] = [[] for _ in self.vehicles]
        self._stop_sampling = threading.Event()
        self._sampler: threading.Thread | None = None
        _RecordingFleet.made.append(self)

    def _sample(self) -> None:
        while not self._stop_sampling.wait(0.01):
            for v, out in zip(self.vehicles, self.samples):
                t = v.sim_time_s
                lat, lon, _ = v.position
                if v.sim_time_s == t:
                    out.append((t, lat, lon))

    def start(self):
        super().start()
        self._sampler = threading.Thread(target=self._sample, name="sample-sim", daemon=True)
        self._sampler.start()
        return self

    def stop(self) -> None:
        self._stop_sampling.set()
        if self._sampler is not None:
            self._sampler.join(2.0)
        super().stop()


def _max_speed_m_s(samples: list[tuple[float, float, float]], home: tuple[float, float, float]) -> float:
    """Largest horizontal speed over any WINDOW_S of simulated time."""
    a = np.array(samples)
    t = a[:, 0]
    e, n, _ = pymap3d.geodetic2enu(a[:, 1], a[:, 2], 0.0, home[0], home[1], 0.0)
    best = 0.0
    j = 0
    for i in range(len(t)):
        while j < len(t) and t[j] < t[i] + WINDOW_S:
            j += 1
        if j == len(t):
            break
        best = max(best, math.hypot(e[j] - e[i], n[j] - n[i]) / (t[j] - t[i]))
    return best


def _fly(out: Path, tmp_path: Path, monkeypatch, base_port: int) -> _RecordingFleet:
    _RecordingFleet.made.clear()
    monkeypatch.setattr(simulated, "SimFleet", _RecordingFleet)
    rc = fly_main([str(out), "--sim", "--speedup", f"{SPEEDUP:g}", "--base-port", str(base_port),
                   "--log", str(tmp_path / "flight.mcap"), "--no-live"])
    assert rc == 0
    (fleet,) = _RecordingFleet.made
    return fleet


def _fly_api(out: Path, monkeypatch, base_port: int) -> _RecordingFleet:
    """Fly OUT through the Python API (FleetFlight: no plan checks of fly-mission)."""
    import asyncio

    from mission.flight.fleet_flight import FleetFlight
    from mission.flight.params import FlightParams

    _RecordingFleet.made.clear()
    monkeypatch.setattr(simulated, "SimFleet", _RecordingFleet)
    mission = load_fleet_mission(out)
    with simulated.SimulatedFleet(mission, speedup=SPEEDUP, base_port=base_port, seed=0) as fleet:
        flight = FleetFlight(mission, fleet.urls, params=FlightParams(time_scale=SPEEDUP), expect_sysids=True)
        asyncio.run(flight.run())
    assert flight.outcome == "completed"
    (rec,) = _RecordingFleet.made
    return rec


@pytest.mark.timeout(120)
def test_fly_mission_sim_flies_the_plans_envelope(tmp_path, monkeypatch, capsys, udp_base_port):
    out = _write_out(tmp_path / "out", SLOW)
    mission = load_fleet_mission(out)
    assert mission.vehicle == SLOW
    # fly-mission refuses legs that ask for more than the plan's envelope (8 > 3 m/s) ...
    assert fly_main([str(out), "--sim", "--no-live"]) == 2
    assert "speed 8 m/s outside (0, 3] (vehicle.max_speed_m_s of the plan)" in capsys.readouterr().err
    # ... and the simulator, given them anyway, flies the envelope
    fleet = _fly_api(out, monkeypatch, udp_base_port(2))
    for v in fleet.vehicles:  # every simulated vehicle got the plan's envelope
        assert (v.config.max_speed_m_s, v.config.cruise_speed_m_s) == (SLOW.max_speed_m_s, SLOW.cruise_speed_m_s)
    for d, samples in zip(mission.drones, fleet.samples):
        flown = _max_speed_m_s(samples, d.launch)
        # each leg asked for 8 m/s: the vehicle flew at the profile's maximum, not above
        assert 0.9 * SLOW.max_speed_m_s < flown <= 1.05 * SLOW.max_speed_m_s, (d.drone_id, flown)


@pytest.mark.timeout(120)
def test_an_output_without_a_vehicle_profile_flies_the_defaults(tmp_path, monkeypatch, caplog, udp_base_port):
    out = _write_out(tmp_path / "out", None)
    with caplog.at_level(logging.INFO, logger="mission.flight.fleet_mission"):
        fleet = _fly(out, tmp_path, monkeypatch, udp_base_port(2))
    assert any("no vehicle profile" in r.getMessage() and "default ardupilot profile" in r.getMessage()
               for r in caplog.records)
    default = VehicleProfile()
    for v in fleet.vehicles:
        assert v.config.max_speed_m_s == default.max_speed_m_s
    mission = load_fleet_mission(out)
    for d, samples in zip(mission.drones, fleet.samples):
        flown = _max_speed_m_s(samples, d.launch)
        # the commanded 8 m/s is within the default 10 m/s maximum: flown as asked
        assert 0.9 * COMMANDED_M_S < flown <= 1.05 * COMMANDED_M_S, (d.drone_id, flown)
