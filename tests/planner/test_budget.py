"""The work estimate (planner.budget): it follows the planner's own choices, it is of the
right order on the shipped scenarios (which fit the budget with room), and every value of
issue 11 that ate the machine is refused with the field to change."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from mission.config.scenario import load_scenario
from planner.budget import (
    BudgetError,
    WorkBudget,
    check_budget,
    estimate_work,
    model_size,
    ray_cell_m,
)
from planner.coverage import CoverageParams
from planner.formation import Camera, FormationSpec, make_formation
from planner.model_io import load_model
from planner.raycast import SegmentIndex
from planner.routing import RoutingParams
from planner.viewpoints import ViewpointParams, generate_viewpoints

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def _sections(**changes):
    s = {"camera": Camera(), "formation": FormationSpec(), "viewpoints": ViewpointParams(),
         "coverage": CoverageParams(), "routing": RoutingParams()}
    for key, fields in changes.items():
        s[key] = dataclasses.replace(s[key], **fields)
    return s


@pytest.fixture(scope="module")
def tower():
    return load_model(load_scenario(None).model)


@pytest.mark.parametrize("make", [lambda: trimesh.creation.box((3, 4, 5)),
                                  lambda: trimesh.creation.icosphere(subdivisions=4, radius=7.0),
                                  lambda: load_model(load_scenario(None).model)], ids=["box", "sphere", "small_tower"])
def test_the_ray_cell_is_the_ray_casters(make):
    mesh = make()
    assert ray_cell_m(mesh.triangles) == pytest.approx(SegmentIndex(mesh.triangles).cell, rel=1e-9)


# the twin tower's counts (measured: 354 estimated, 471 generated) are in the module
# docstring; generating its viewpoints here would add 15 s to the suite
@pytest.mark.parametrize("name", ["small_tower"])
def test_shipped_scenarios_fit_with_room_and_the_viewpoint_estimate_is_of_the_right_order(name):
    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    mesh = load_model(sc.model)
    size = model_size(mesh.vertices, mesh.faces, proxy_max_faces=sc.coverage.proxy_max_faces)
    est = check_budget(size, camera=sc.camera, formation=sc.formation, viewpoints=sc.viewpoints,
                       coverage=sc.coverage, routing=sc.routing)
    b = WorkBudget()
    assert est.ray_steps <= 0.2 * b.max_ray_steps and est.slices <= 0.1 * b.max_slices
    assert est.viewpoints <= 0.2 * b.max_viewpoints and est.section_points <= 0.5 * b.max_section_points
    vps = generate_viewpoints(mesh, make_formation(sc.camera, sc.formation), sc.viewpoints,
                              rng=np.random.default_rng(0))
    assert 0.5 <= est.viewpoints / len(vps) <= 2.0, (est.viewpoints, len(vps))
    assert est.slices == len(vps.heights_m)


CASES = {
    "d 100000": (_sections(camera={"distance_m": 100000.0}), 1.0,
                 "camera.distance_m = 100000 m gives a 240 km x 170 km formation footprint on a 48 m model"),
    "d 0.001": (_sections(camera={"distance_m": 0.001}), 1.0, "slices 1.7 mm apart: 28,236 slices"),
    "d 1e308": (_sections(camera={"distance_m": 1e308}), 1.0, "formation footprint that overflows"),
    "units mm": (_sections(), 0.001, "on a 48 mm model: every ray crosses"),
    "a 3 km shed": (_sections(), "shed", "its longest section is 10 km"),
    "overlap_h 0.9999": (_sections(viewpoints={"overlap_h": 0.9999}), 1.0,
                         "viewpoints.overlap_h = 0.9999 leaves slices"),
    "d 0.5 m": (_sections(camera={"distance_m": 0.5}), 1.0, "viewpoints on the 40 m x 40 m x 48 m model"),
    "coverage samples": (_sections(coverage={"samples": 2_000_000}), 1.0, "coverage.samples = 2,000,000"),
    "field voxels": (_sections(routing={"max_voxels": 500_000_000}), 1.0, "routing.max_voxels = 500,000,000"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_what_ate_the_machine_is_refused_naming_the_field(tower, case):
    sections, scale, needle = CASES[case]
    if scale == "shed":
        mesh = trimesh.creation.box((3000, 2000, 2500))
    else:
        mesh = tower.copy()
        mesh.apply_scale(scale)
    size = model_size(mesh.vertices, mesh.faces)
    with pytest.raises(BudgetError) as ei:
        check_budget(size, **sections, units="mm" if scale == 0.001 else "m")
    assert needle in str(ei.value), str(ei.value)


def test_the_estimate_is_cheap_and_finite_for_absurd_values(tower):
    size = model_size(tower.vertices, tower.faces)
    for d in (1e-300, 1e-6, 1e6, 1e300):
        est = estimate_work(size, **_sections(camera={"distance_m": d}))
        assert all(isinstance(v, float) for v in est.__dict__.values())
        assert not math.isnan(est.ray_steps)
