"""Where the drones take off: the home (the launch layout's centre) and one point per drone.

The home is ``mission.home_m`` if the scenario gives one, else :func:`default_home`:
beside the model on its -x side, ``mission.launch_clearance_m`` outside its horizontal
footprint, at its lowest z. ``plan-mission`` chooses it before planning
(:func:`resolve_home`: the planner's order may start and end there with
``solver.endpoints: home``) and the exporter flies the plan's (:func:`plan_home`). The
drones stand in a row (``launch_layout: line``) or a grid around it,
``launch_spacing_m`` apart, facing the model and sorted along the row by where they go
first, so that their transit legs do not cross; ``launch_points_m`` overrides the
layout.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from mission.errors import MissionError

log = logging.getLogger(__name__)


#: missions.json ``home.source`` of each way the home is chosen.
HOME_SOURCES = ("mission.home_m", "default beside the model", "plan.home_m")


@dataclass(frozen=True)
class Home:
    """The launch layout's centre and where it came from.

    position_m : (3,) float, planning frame.
    source : one of :data:`HOME_SOURCES` (missions.json ``home.source``):
        'mission.home_m' (the scenario's), 'default beside the model'
        (:func:`default_home`) or 'plan.home_m' (a plan's own home, neither of those).
    """

    position_m: np.ndarray
    source: str

    def __post_init__(self) -> None:
        if self.source not in HOME_SOURCES:
            raise MissionError(f"home source must be one of {', '.join(HOME_SOURCES)}, got {self.source!r}")
        p = np.asarray(self.position_m, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise MissionError(f"home: must be one finite point [x, y, z], got {self.position_m!r}")
        object.__setattr__(self, "position_m", p)


def default_home(mesh, params) -> np.ndarray:
    """The default launch point: beside the model, needing only the model and the settings.

    ``mesh`` : anything with ``vertices`` ((k, 3) float: a trimesh mesh or point cloud),
    in the planning frame; ``params`` : MissionParams (``launch_clearance_m``).

    The point lies on the model's -x side, ``launch_clearance_m`` outside the
    axis-aligned bounding box of its horizontal footprint (so at least that far from
    every point of the model), at the y of the footprint's centre and the model's lowest
    z (the ground when ``model.ground`` is true). The side is fixed rather than chosen
    from the path, so the home is known before planning.

    Returns
    -------
    (3,) float
    """
    v = np.asarray(mesh.vertices, dtype=np.float64).reshape(-1, 3)
    if len(v) == 0 or not np.all(np.isfinite(v)):
        raise MissionError("default home: the model has no finite vertices")
    lo, hi = v.min(axis=0), v.max(axis=0)
    return np.array([lo[0] - float(params.launch_clearance_m), 0.5 * (lo[1] + hi[1]), lo[2]])


def resolve_home(mesh, params) -> Home:
    """The home to plan and fly with: ``params.home_m`` if given, else :func:`default_home`.

    ``mesh`` : the model in the planning frame; ``params`` : MissionParams.
    """
    if params.home_m is not None:
        return Home(np.asarray(params.home_m, dtype=np.float64), "mission.home_m")
    return Home(default_home(mesh, params), "default beside the model")


def plan_home(plan, params) -> Home:
    """The home a plan is flown from: ``plan.home_m`` (the one it was planned with), named
    by where it came from; a plan without one gets :func:`resolve_home`'s.

    ``params.home_m`` takes precedence over a different ``plan.home_m`` (with a warning).
    ``plan`` : planner.pipeline.PlanResult (``mesh``, ``home_m``); ``params`` : MissionParams.
    """
    chosen = resolve_home(plan.mesh, params)
    if getattr(plan, "home_m", None) is None:
        return chosen
    planned = np.asarray(plan.home_m, dtype=np.float64).reshape(3)
    if np.allclose(planned, chosen.position_m, rtol=0.0, atol=1e-9):
        return Home(planned, chosen.source)
    if params.home_m is not None:
        log.warning("home: mission.home_m %s differs from the plan's home %s; flying from mission.home_m",
                    np.round(chosen.position_m, 3).tolist(), np.round(planned, 3).tolist())
        return chosen
    return Home(planned, "plan.home_m")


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


__all__ = ["HOME_SOURCES", "Home", "default_home", "launch_points", "plan_home", "resolve_home"]
