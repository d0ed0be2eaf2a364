"""Wind in the simulator: the meteorological direction, the gusts (a seeded first-order
Gauss-Markov process per vehicle, Dryden intensity), what wind does to the ground
speed of the point mass, and the ``--wind`` option of sim-fleet."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from sim.config import GUST_LENGTH_M, GUST_SIGMA_PER_WIND, VehicleConfig, wind_config
from sim.errors import ConfigError
from sim.pointmass import PointMass, Wind, wind_components
from sim.vehicle import SimVehicle
from sim_testkit import next_base_port

pytestmark = pytest.mark.timeout(30)
DT = 0.05


@pytest.mark.parametrize("from_deg, north, east", [
    (0.0, -6.0, 0.0),      # from the north: blows south
    (90.0, 0.0, -6.0),     # from the east: blows west
    (180.0, 6.0, 0.0),
    (45.0, -6.0 / math.sqrt(2), -6.0 / math.sqrt(2)),  # from the north-east: to the south-west
])
def test_wind_direction_is_where_it_blows_from(from_deg, north, east):
    n, e = wind_components(6.0, from_deg)
    assert (n, e) == pytest.approx((north, east), abs=1e-9)


def test_wind_config_gives_dryden_gusts_by_default():
    c = wind_config(6.0, 45.0)
    assert (c["wind_n_m_s"], c["wind_e_m_s"]) == pytest.approx((-4.242641, -4.242641), abs=1e-6)
    assert c["gust_sigma_m_s"] == pytest.approx(GUST_SIGMA_PER_WIND * 6.0)
    assert c["gust_tau_s"] == pytest.approx(GUST_LENGTH_M / 6.0)
    assert wind_config(6.0, 45.0, gust_sigma_m_s=0.0)["gust_sigma_m_s"] == 0.0
    VehicleConfig(**c)  # valid settings


@pytest.mark.parametrize("args, message", [
    ((40.0, 0.0), "wind speed must be in [0, 30], got 40.0"),
    ((6.0, 360.0), "wind direction must be in [0, 360), got 360.0"),
    ((6.0, float("nan")), "wind direction must be a finite number in [0, 360), got nan"),
])
def test_wind_config_rejects_out_of_range_values(args, message):
    with pytest.raises(ConfigError) as ei:
        wind_config(*args)
    assert str(ei.value) == message


def test_vehicle_config_checks_the_gust_fields():
    with pytest.raises(ConfigError, match=r"gust_sigma_m_s must be in \[0, 15\], got -1"):
        VehicleConfig(gust_sigma_m_s=-1.0)
    with pytest.raises(ConfigError, match=r"gust_tau_s must be in \[0.1, 3600\], got 0.0"):
        VehicleConfig(gust_tau_s=0.0)


def test_gusts_have_the_set_intensity_and_correlation_time():
    sigma, tau = 1.0, 5.0
    w = Wind(-4.0, 3.0, gust_sigma_m_s=sigma, gust_tau_s=tau, rng=np.random.default_rng(7))
    steps = int(4000 / DT)  # 800 correlation times
    g = np.empty((steps, 2))
    for k in range(steps):
        e, n = w.step(DT)
        g[k] = (e - 3.0, n + 4.0)
    assert g.mean(axis=0) == pytest.approx((0.0, 0.0), abs=0.15)
    assert g.std(axis=0) == pytest.approx((sigma, sigma), rel=0.1)
    lag = int(tau / DT)
    rho = [np.corrcoef(g[:-lag, c], g[lag:, c])[0, 1] for c in range(2)]
    assert rho == pytest.approx([math.exp(-1.0)] * 2, abs=0.08)
    # the two axes are independent
    assert abs(np.corrcoef(g[:, 0], g[:, 1])[0, 1]) < 0.1


def test_gusts_are_seeded_per_vehicle_and_independent_of_the_link():
    cfg = VehicleConfig(**wind_config(6.0, 45.0))
    port = next_base_port(3)

    def gusts(i: int, seed: int, drop: float) -> np.ndarray:
        v = SimVehicle(i + 1, home=(47.4, 8.5, 488.0), gcs_port=port + i, config=cfg,
                       rng=np.random.default_rng([seed, i]))
        try:
            if drop:
                v.set_drop(up=drop, down=drop)
            return np.array([v.wind.step(DT) for _ in range(200)])
        finally:
            v.stop()

    a = gusts(0, 0, 0.0)
    assert np.array_equal(a, gusts(0, 0, 0.5))  # the same seed, whatever the link does
    assert not np.allclose(a, gusts(1, 0, 0.0), atol=0.05)  # another vehicle, other gusts


def _fly_leg(heading_deg: float, wind_en, *, gust_sigma: float = 0.0, max_air: float = 10.0, length: float = 150.0):
    """Fly a level leg from rest; (ground speed at mid-leg, largest distance off the line)."""
    h = math.radians(heading_deg)
    target = (length * math.sin(h), length * math.cos(h), 20.0)
    pm = PointMass(u_m=20.0)
    wind = Wind(wind_en[1], wind_en[0], gust_sigma_m_s=gust_sigma, gust_tau_s=10.0, rng=np.random.default_rng(1))
    # hover in the wind first (the air velocity settles against it)
    for _ in range(200):
        pm.step(DT, (0.0, 0.0, 20.0), speed_m_s=5.0, climb_m_s=2.5, descent_m_s=1.5, accel_m_s2=2.5,
                max_speed_m_s=max_air, wind_en_m_s=wind.step(DT))
    speeds, off = [], 0.0
    for _ in range(int(60 / DT)):
        pm.step(DT, target, speed_m_s=5.0, climb_m_s=2.5, descent_m_s=1.5, accel_m_s2=2.5, max_speed_m_s=max_air,
                wind_en_m_s=wind.step(DT))
        along = pm.e_m * math.sin(h) + pm.n_m * math.cos(h)
        off = max(off, abs(pm.e_m * math.cos(h) - pm.n_m * math.sin(h)))
        if 0.3 * length < along < 0.6 * length:
            speeds.append(pm.ground_speed_m_s())
    return float(np.mean(speeds)), off


@pytest.mark.parametrize("heading_deg, expect_m_s", [
    (225.0, 5.0),  # down wind: the commanded ground speed
    (135.0, 5.0),  # cross wind: the ground track and speed are held
    (45.0, 4.0),   # into the wind: air speed capped at 10 m/s, 10 - 6 over the ground
])
def test_steady_wind_changes_ground_speed_only_at_the_airspeed_limit(heading_deg, expect_m_s):
    east, north = wind_components(6.0, 45.0)[::-1]
    v, off = _fly_leg(heading_deg, (east, north))
    assert v == pytest.approx(expect_m_s, abs=0.02)
    assert off < 0.05


def test_gusts_disturb_the_ground_speed_but_not_the_track():
    east, north = wind_components(6.0, 45.0)[::-1]
    v, off = _fly_leg(135.0, (east, north), gust_sigma=1.0)
    assert v == pytest.approx(5.0, abs=0.3)
    assert 0.01 < off < 1.5


@pytest.mark.parametrize("args, field", [(["--wind", "6@x"], "--wind"), (["--wind", "40"], "wind speed"),
                                         (["--wind", "6@400"], "wind direction")])
def test_sim_fleet_wind_option_errors_are_one_line(args, field):
    r = subprocess.run([sys.executable, "-m", "sim.cli", *args], capture_output=True, text=True, timeout=20)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert lines[-1].startswith("sim-fleet: error: ") and field in lines[-1] and "Traceback" not in r.stderr
