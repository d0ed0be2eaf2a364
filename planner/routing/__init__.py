"""Obstacle-aware legs: a distance field of the structure and detours around it.

The paper joins consecutive viewpoints with straight legs; a straight leg between two
faces of a building can cut through it (or graze it). ``routing: mode: detour`` (the
default) keeps the solver's order but replaces every blocked leg by the cheapest clear
polyline through a roadmap; ``mode: straight`` is the paper's, faithful: no detours.

Method (choices where the paper says nothing), one module per step:

* :mod:`planner.routing.params`: the ``routing:`` section and the leader's clearance
  that keeps the whole formation clear (margin + the largest follower offset).
* :mod:`planner.routing.field`: the voxel distance field of the structure (-1 inside,
  decided by the closed occupancy of :mod:`planner.occupancy`, which needs no
  watertight mesh; the ground closes the bottom; a point cloud's raw points count) and
  the clear-segment tests (sphere tracing).
* :mod:`planner.routing.roadmap`: viewpoints plus a shell of transit nodes, joined by
  clear edges weighted by the paper's F (eq. 8), the nodes inside the drones' band of
  heights (the mission's ``min_alt_m`` .. ``max_alt_m``).
* :mod:`planner.routing.polyline`: string pulling and smoothing of a roadmap route.
* :mod:`planner.routing.legs`: the detours of the legs between consecutive viewpoints
  (relaxed or unroutable legs in pockets narrower than the clearance) and the path as
  flown.
* :mod:`planner.routing.transit`: take-off, transit and return legs, with a cache of
  searches per end point.
* :mod:`planner.routing.costs`: the solver's cost matrix of the legs as flown.

Every public name is re-exported here: ``from planner.routing import X``.
"""

from __future__ import annotations

from planner.routing.costs import (
    ROUTED_ROWS_BYTES,
    RoutedCosts,
    blocked_matrix,
    routed_cost_matrix,
    routed_costs,
)
from planner.routing.field import (
    DistanceField,
    build_field,
    field_distance,
    leg_required_m,
    segments_clear,
    segments_min_distance,
    surface_samples,
)
from planner.routing.legs import flown_path, route_legs
from planner.routing.params import (
    ROUTING_MODES,
    RoutingParams,
    formation_clearance_m,
    leader_z_range_m,
    vertical_reach_m,
)
from planner.routing.roadmap import Router, build_router, transit_nodes
from planner.routing.transit import RouteCache, route_segment, route_segments

__all__ = [
    "ROUTED_ROWS_BYTES", "ROUTING_MODES", "DistanceField", "RouteCache", "RoutedCosts", "Router", "RoutingParams",
    "blocked_matrix", "build_field", "build_router", "field_distance", "flown_path", "formation_clearance_m",
    "leader_z_range_m", "leg_required_m", "route_legs", "route_segment", "route_segments", "routed_cost_matrix",
    "routed_costs", "segments_clear", "segments_min_distance", "surface_samples", "transit_nodes",
    "vertical_reach_m",
]
