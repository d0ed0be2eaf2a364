"""Where the drones take off: the home (the launch layout's centre) and one point per drone.

The home is ``mission.home_m`` if the scenario gives one, else the plan's home, else
:func:`default_home`. The drones stand in a row (``launch_layout: line``) or a grid
around it, ``launch_spacing_m`` apart, facing the model and sorted along the row by
where they go first, so that their transit legs do not cross; ``launch_points_m``
overrides the layout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.errors import MissionError


@dataclass(frozen=True)
class Home:
    """The launch layout's centre and where it came from.

    position_m : (3,) float, planning frame.
    source : 'mission.home_m', 'plan.home_m' or 'default beside the model' (missions.json
        ``home.source``).
    """

    position_m: np.ndarray
    source: str


def default_home(mesh_vertices: np.ndarray, first_point_m: np.ndarray, clearance_m: float) -> np.ndarray:
    """A launch point beside the model, on the side of the first viewpoint.

    ``mesh_vertices`` : (k, 3) float; ``first_point_m`` : (3,) float. The point lies
    ``clearance_m`` outside the model's horizontal extent along the direction from the
    model's centre to the first viewpoint, at the model's lowest z.
    """
    v = np.asarray(mesh_vertices, dtype=np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    c = (lo[:2] + hi[:2]) / 2
    d = np.asarray(first_point_m, dtype=np.float64)[:2] - c
    if np.linalg.norm(d) < 1e-9:
        d = np.array([0.0, -1.0])
    d = d / np.linalg.norm(d)
    reach = float(((v[:, :2] - c) @ d).max())
    xy = c + d * (reach + clearance_m)
    return np.array([xy[0], xy[1], lo[2]])


def plan_home(plan, params, first_point_m: np.ndarray) -> Home:
    """The home of a plan: ``params.home_m``, else ``plan.home_m``, else :func:`default_home`.

    ``plan`` : planner.pipeline.PlanResult (``mesh``, ``home_m``); ``params`` :
    MissionParams; ``first_point_m`` : (3,) float, the leader's first viewpoint.
    """
    if params.home_m is not None:
        return Home(np.asarray(params.home_m, dtype=np.float64), "mission.home_m")
    if getattr(plan, "home_m", None) is not None:
        return Home(np.asarray(plan.home_m, dtype=np.float64).reshape(3), "plan.home_m")
    verts = np.asarray(plan.mesh.vertices, dtype=np.float64)
    return Home(default_home(verts, first_point_m, params.launch_clearance_m), "default beside the model")


def launch_points(
    home_m: np.ndarray,
    first_points_m: np.ndarray,
    toward_xy: np.ndarray,
    params,
    n_uav: int,
) -> np.ndarray:
    """Each drone's launch point around ``home_m``.

    Parameters
    ----------
    home_m : (3,) float
        Centre of the layout.
    first_points_m : (n_uav, 3) float
        Each drone's first inspection waypoint (drones are sorted along the launch row
        by where they go, so that transit legs do not cross).
    toward_xy : (2,) float
        A point the row faces (the model's centre).
    params : MissionParams
    n_uav : int

    Returns
    -------
    (n_uav, 3) float
    """
    home = np.asarray(home_m, dtype=np.float64)
    if params.launch_points_m is not None:
        pts = np.asarray(params.launch_points_m, dtype=np.float64)
        if pts.shape != (n_uav, 3):
            raise MissionError(
                f"mission.launch_points_m: must give {n_uav} points [x, y, z] (one per drone), got {len(pts)}"
            )
        return pts
    fwd = np.asarray(toward_xy, dtype=np.float64) - home[:2]
    if np.linalg.norm(fwd) < 1e-9:
        fwd = np.array([0.0, 1.0])
    fwd = fwd / np.linalg.norm(fwd)
    left = np.array([-fwd[1], fwd[0]])
    s = params.launch_spacing_m
    first = np.asarray(first_points_m, dtype=np.float64)
    rank_left = np.argsort(np.argsort((first[:, :2] - home[:2]) @ left, kind="stable"), kind="stable")
    out = np.empty((n_uav, 3))
    if params.launch_layout == "line":
        for i in range(n_uav):
            xy = home[:2] + left * (rank_left[i] - (n_uav - 1) / 2) * s
            out[i] = [xy[0], xy[1], home[2]]
        return out
    cols = int(math.ceil(math.sqrt(n_uav)))
    rows = int(math.ceil(n_uav / cols))
    order = np.argsort((first[:, :2] - home[:2]) @ left, kind="stable")
    for r_pos, i in enumerate(order):
        col, row = r_pos // rows, r_pos % rows
        xy = home[:2] + left * (col - (cols - 1) / 2) * s - fwd * (row - (rows - 1) / 2) * s
        out[i] = [xy[0], xy[1], home[2]]
    return out


__all__ = ["Home", "default_home", "launch_points", "plan_home"]
