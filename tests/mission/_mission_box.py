"""A small hand-built PlanResult (a box and a ring of viewpoints) for the mission tests.

Independent of the planner pipeline: the box is trimesh's, the viewpoints a ring at a
known distance from its walls plus one roof viewpoint, the formation a 2 x 2 grid.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import trimesh

from mission.config.scenario import scenario_from_dict
from planner.formation import Formation
from planner.pipeline import PlanResult
from planner.viewpoints import Viewpoints

BOX_EXTENTS = (20.0, 20.0, 30.0)  # centred on x, y; standing on z = 0
RING_RADIUS_M = 30.0
OFFSETS = np.array([[0.0, 6.0, 4.0], [0.0, -6.0, 4.0], [0.0, 6.0, -4.0], [0.0, -6.0, -4.0]])


def box_mesh() -> trimesh.Trimesh:
    mesh = trimesh.creation.box(extents=BOX_EXTENTS)
    mesh.apply_translation((0.0, 0.0, BOX_EXTENTS[2] / 2))
    return mesh


def box_plan(*, n_ring: int = 8, levels=(8.0, 22.0), roof: bool = True, offsets=OFFSETS) -> PlanResult:
    pts, look, layer = [], [], []
    for li, z in enumerate(levels):
        for a in np.linspace(0.0, 2 * math.pi, n_ring, endpoint=False):
            d = np.array([math.cos(a), math.sin(a), 0.0])
            pts.append(d * RING_RADIUS_M + [0.0, 0.0, z])
            look.append(-d)
            layer.append(li)
    if roof:
        pts.append([0.0, 0.0, BOX_EXTENTS[2] + 20.0])
        look.append([0.0, 0.0, -1.0])
        layer.append(len(levels))
    pts, look = np.array(pts), np.array(look)
    form = Formation(footprint_h_m=9.0, footprint_w_m=13.0, h_f_m=17.0, w_f_m=25.0, offsets_m=np.asarray(offsets, float))
    vp = Viewpoints(positions_m=pts, look=look, layer=np.array(layer), cluster=np.zeros(len(pts), dtype=int))
    return PlanResult(
        mesh=box_mesh(), formation=form, viewpoints=vp, order=np.arange(len(pts)),
        leader_points_m=pts, leader_look=look,
    )


def box_scenario(**sections):
    data = {"name": "box", "model": {"procedural": "small_tower"}}
    data.update(sections)
    return scenario_from_dict(data, source="test-box")


def with_mission(scenario, **changes):
    return dataclasses.replace(scenario, mission=dataclasses.replace(scenario.mission, **changes))
