"""Dropping viewpoints from a plan (what the safe export does with a viewpoint it cannot
fly safely): the path, the detours and every drone's aimed camera go together."""

from __future__ import annotations

import numpy as np
import pytest

from _launch import west_home
from planner.coverage import CoverageParams
from planner.errors import PlannerError
from planner.formation import Camera
from planner.pipeline import PlanSettings, plan
from planner.pipeline.aim_stage import photo_cameras
from planner.pipeline.prune import coverage_lost, drop_viewpoints
from planner.procedural import small_tower
from planner.solve import SolverParams

CAMERA = Camera(distance_m=18.0)


@pytest.fixture(scope="module")
def planned():
    mesh = small_tower()
    settings = PlanSettings(camera=CAMERA, coverage=CoverageParams(samples=3000),
                            solver=SolverParams(name="aco", aco_iterations=60, runs=1))
    return plan(mesh, settings, home_m=west_home(mesh, CAMERA.distance_m), rng=np.random.default_rng(4),
                solvers=["aco"], compare_modes=False)


def test_dropping_a_viewpoint_drops_its_cameras(planned):
    r = planned
    n = len(r.order)
    assert r.aim is not None and r.aim.positions_m.shape[0] == n
    drop = [1, n - 2]
    d = drop_viewpoints(r, drop)
    keep = [p for p in range(n) if p not in drop]
    assert len(d.order) == n - 2 and len(d.leader_detours) == n - 3
    np.testing.assert_array_equal(d.leader_points_m, r.leader_points_m[keep])
    np.testing.assert_array_equal(d.viewpoints.positions_m[d.order], r.leader_points_m[keep])
    # every drone's camera at the kept viewpoints, unchanged; the dropped ones gone
    np.testing.assert_array_equal(d.aim.positions_m, r.aim.positions_m[keep])
    np.testing.assert_array_equal(d.aim.yaw_rad, r.aim.yaw_rad[keep])
    np.testing.assert_array_equal(d.aim.photo, r.aim.photo[keep])
    assert {k: v.shape[0] for k, v in d.aim.parallel.items()} == {k: n - 2 for k in r.aim.parallel}
    assert d.aim_report["viewpoints"] == n - 2
    assert d.aim_report["photos"] == int(r.aim.photo[keep].sum())


def test_coverage_lost_counts_the_aimed_photo_cameras(planned):
    r = planned
    same = coverage_lost(r, r)
    assert same["overall_lost"] == 0.0 and same["exposed_lost"] == 0.0
    # the aimed photo cameras, as the plan's own estimate counts them (same samples count)
    assert same["before"]["overall"] == pytest.approx(r.coverage["overall"], abs=0.03)
    d = drop_viewpoints(r, list(range(0, len(r.order), 2)))
    lost = coverage_lost(r, d)
    assert lost["after"]["viewpoints"] == len(d.order)
    assert lost["overall_lost"] > 0.0
    assert len(photo_cameras(d.aim)[0]) < len(photo_cameras(r.aim)[0])


def test_dropping_everything_is_refused(planned):
    with pytest.raises(PlannerError, match="leaves none"):
        drop_viewpoints(planned, range(len(planned.order)))
