"""Departures from the logged tracks (mission.replay.formation.departures): a synthetic
track on a planned polyline, sampled as telemetry is at a time warp (every 0.4 s of
flight), that overshoots its viewpoint on arrival, holds, and leaves; the departure is
the moment it left, not the overshoot, whatever the sample phase."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mission.replay.formation import DEPART_MIN_M, departures
from mission.replay.planned import PlannedDrone, PlannedSortie
from mission.replay.tracks import DroneTrack

A = 2.5  # m/s^2, the envelope's acceleration


def _track(times_s: np.ndarray, pos: np.ndarray) -> DroneTrack:
    m = len(times_s)
    z = np.zeros(m, dtype=np.int64)
    return DroneTrack(t=(times_s * 1e9).astype(np.int64), enu=pos, lat=np.zeros(m), lon=np.zeros(m),
                      alt=np.zeros(m), in_air=np.ones(m, bool), mode=["MISSION"] * m, current=z, sortie=z + 1,
                      armed_t=np.zeros(0), armed_in_air=[], progress_t=np.zeros(0), progress_current=[],
                      progress_sortie=[])


def _x(t: np.ndarray, depart_s: float) -> np.ndarray:
    """Along x: arrive at x=20 at t=10 overshooting 0.4 m (settling back by t=11),
    hold, leave at ``depart_s`` accelerating at A to 5 m/s."""
    x = np.where(t < 10.0, 20.0 - 2.0 * (10.0 - t), 20.0)
    x = np.where((t >= 10.0) & (t < 11.0), 20.0 + 0.4 * np.sin(math.pi * (t - 10.0)), x)
    tau = np.clip(t - depart_s, 0.0, None)
    go = np.where(tau < 5.0 / A, 0.5 * A * tau ** 2, 5.0 ** 2 / (2 * A) + 5.0 * (tau - 5.0 / A))
    return np.where(t >= depart_s, 20.0 + go, x)


@pytest.mark.parametrize("phase_s", [0.0, 0.13, 0.27])
def test_the_departure_is_the_leaving_not_the_overshoot(phase_s):
    depart = 15.0
    t = np.arange(0.0, 25.0, 0.4) + phase_s
    pos = np.stack([_x(t, depart), np.zeros_like(t), np.full_like(t, 10.0)], 1)
    plan = PlannedSortie(index=1, enu=np.array([[20.0, 0.0, 10.0], [60.0, 0.0, 10.0]]), photos_planned=1,
                         photo_gimbal=[], takeoff_alt_m=10.0, photo=[True, False], depart_s=[depart, math.nan],
                         speed_m_s=[5.0, 5.0])
    drone = PlannedDrone(drone_id=1, launch_enu=np.array([0.0, 0.0, 0.0]), sorties=[plan], accel_m_s2=A)
    out = departures(_track(t, pos), drone)
    # the overshoot (0.4 m past, above DEPART_MIN_M) is 5 s before the departure; the
    # estimate is within one sample's share of the braking-free start of the truth
    assert 0.4 > DEPART_MIN_M
    assert out[(1, 0)] == pytest.approx(0.0, abs=0.15)
