"""Synchronised speeds: all drones arrive together, none above the maximum speed."""

from __future__ import annotations

import numpy as np
import pytest

from mission.paths.sync import speed_for_time, sync_legs, trapezoid_time_s

KW = dict(cruise_speed_m_s=5.0, max_speed_m_s=8.0, min_speed_m_s=0.2, accel_m_s2=2.5, climb_rate_m_s=2.5, descent_rate_m_s=1.5)


def _formation_path(rng, n_uav=4, m=12):
    lead = np.cumsum(rng.uniform(-30, 30, size=(m, 3)) * [1, 1, 0.3], axis=0) + [0, 0, 40]
    spread = rng.uniform(-12, 12, size=(n_uav, m, 3))
    return lead[None] + spread


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_all_four_arrive_together(seed):
    p = _formation_path(np.random.default_rng(seed))
    t = sync_legs(p, **KW)
    # every leg where each drone moves horizontally by more than the speed floor allows
    legs = (t.speed_m_s > KW["min_speed_m_s"]).all(axis=0)
    assert legs.sum() >= 8
    assert t.spread_s[legs].max() < 1e-6
    np.testing.assert_allclose(t.arrival_s[:, legs], np.broadcast_to(t.leg_time_s[legs], t.arrival_s[:, legs].shape), atol=1e-6)
    # without synchronisation they would not
    assert t.unsynced_spread_s[legs].max() > 1.0


@pytest.mark.parametrize("seed", [3, 4])
def test_no_drone_above_max_speed_and_slowest_at_cruise(seed):
    p = _formation_path(np.random.default_rng(seed))
    t = sync_legs(p, **KW)
    assert t.speed_m_s.max() <= KW["cruise_speed_m_s"] + 1e-12 <= KW["max_speed_m_s"]
    longest = np.argmax(t.horiz_m, axis=0)
    for j, i in enumerate(longest):
        if t.horiz_m[i, j] > KW["cruise_speed_m_s"] ** 2 / KW["accel_m_s2"] and abs(t.dz_m[i, j]) < 1:
            assert t.speed_m_s[i, j] == pytest.approx(KW["cruise_speed_m_s"])


def test_speed_floor_shows_as_spread():
    # drone 2 barely moves while drone 1 flies 100 m: it is held at min speed and arrives early
    p = np.array([[[0, 0, 10], [100, 0, 10]], [[0, 5, 10], [0.3, 5, 10]]], dtype=float)
    t = sync_legs(p, **KW)
    assert t.speed_m_s[1, 0] == pytest.approx(KW["min_speed_m_s"])
    assert t.spread_s[0] > 10.0


def test_vertical_legs_are_limited_by_climb_rate():
    p = np.array([[[0, 0, 0], [0, 0, 25]], [[5, 0, 0], [5, 0, 10]]], dtype=float)
    t = sync_legs(p, **KW)
    # 25 m at 2.5 m/s, plus the 1 s of acceleration to the climb rate and back
    assert t.leg_time_s[0] == pytest.approx(11.0)
    assert t.spread_s[0] == pytest.approx(6.0)


@pytest.mark.parametrize("dist, time", [(100.0, 30.0), (3.0, 4.0), (40.0, 9.0)])
def test_speed_for_time_inverts_trapezoid(dist, time):
    v = speed_for_time(dist, time, 2.5)
    assert trapezoid_time_s(dist, v, 2.5) == pytest.approx(time)
