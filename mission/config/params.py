"""Mission-level settings: launch points, transit altitude, safety margins (scenario ``mission:``)."""

from __future__ import annotations

from dataclasses import dataclass

from mission.config.validation import (
    check_bool,
    check_choice,
    check_names,
    check_number,
    check_points,
    check_vector,
)

LAUNCH_LAYOUTS = ("line", "grid")
CHECK_NAMES = ("clearance", "separation", "altitude", "geofence", "endurance")


@dataclass(frozen=True)
class MissionParams:
    """How the drones take off, transit, and how strictly the plan is checked.

    All positions are in the planning frame (metres, the frame of ``model.ply``);
    altitudes ``*_alt_m`` are above each drone's own launch point (MAVLink frame 3).

    home_m : the launch point (centre of the launch layout), chosen before planning
        (with ``solver.endpoints: home`` the path starts and ends there). None: the
        default home (:func:`mission.paths.launch.default_home`) beside the model on
        its -x side, at the y of its footprint's centre, ``launch_clearance_m`` outside
        the bounding box of its horizontal footprint, at the model's lowest z (the
        ground when ``model.ground`` is true). The side is fixed (it needs no path).
        missions.json ``home.source`` says which was used.
    launch_layout : 'line' (drones in a row across the direction to the model, sorted by
        their formation offset so that transit legs do not cross) | 'grid' (rows x cols).
    launch_spacing_m : distance between neighbouring launch points.
    launch_points_m : explicit launch points, one (x, y, z) per drone (overrides layout).
    launch_clearance_m : the default home's distance outside the model's horizontal footprint
        (its bounding box), on the -x side.
    takeoff_alt_m : NAV_TAKEOFF altitude.
    transit_alt_m : altitude of the lowest transit layer. Each drone climbs above its
        launch point to its own layer, flies level to above (or below) its first slot
        and climbs or descends onto it; coming home it is the reverse (see
        :func:`mission.paths.transit.transit_layers`). None: the lowest layer is at the
        lowest first (last) inspection waypoint.
    transit_layer_spacing_m : height between the drones' transit layers (None:
        ``min_separation_m + 2``).
    safety_margin_m : least distance allowed between a drone's path and the structure.
    min_separation_m : least distance allowed between two drones at any time.
    max_alt_m : highest altitude above home (default 120 m, the usual legal limit in the
        EU and US). A taller structure needs an explicit, higher ``mission.max_alt_m``
        in its scenario: that is the operator's override.
    min_alt_m : lowest altitude above home away from the take-off and landing legs.
    geofence_margin_m : the .plan geofence is the convex hull of all paths and launch
        points grown by this margin.
    geofence_m : an operator's inclusion polygon ((x, y), ...) in the planning frame; if
        given, it is the fence written and every path must stay inside it.
    clearance_step_m : spacing of the samples along each path segment and on the surface.
    formation_tilt : tilt the formation plane with the look vector's elevation (sloped
        surfaces, roofs), see :mod:`mission.paths.formation_paths`; False keeps offsets' z up.
    reassign_slots : let drones change formation slots between viewpoints so that their
        legs do not cross when the formation turns (see
        :func:`mission.paths.formation_paths.assign_slots`); False keeps drone i in slot i.
    route_over : keep the take-off / transit / return legs clear of the structure by
        ``safety_margin_m`` (see :mod:`mission.paths.transit`). With the planner's router
        (``PlanResult.router``) the direct legs are kept where every drone clears the
        margin, otherwise the formation flies around the structure along the router's
        route (:class:`mission.paths.transit.TransitRouter`); a plan without a router
        (hand-made plans) has its level legs raised over the structure instead (within
        ``max_alt_m``, :class:`mission.paths.checks.ObstacleTops`). False: direct legs, only
        checked. The inspection legs are the planner's either way and are only checked.
    fail_on : checks whose failure stops the export with CheckError (an operator's
        stop); every other failed check is reported in missions.json and the log.
        Names: clearance, separation, altitude, geofence, endurance. Clearance is
        enforced whatever this says: the written ``.plan`` legs are measured against the
        structure and a plan with a leg closer than ``safety_margin_m`` is not exported
        (:mod:`mission.formats.safe_export`; ``plan-mission --allow-clearance-violations``
        writes it anyway).
    max_dropped_fraction : the export drops at most this fraction of the plan's
        viewpoints because no safe way to fly them was found (each dropped viewpoint and
        the coverage lost are reported); 0: never drop, refuse instead.
    """

    home_m: tuple[float, float, float] | None = None
    launch_layout: str = "line"
    launch_spacing_m: float = 6.0
    launch_points_m: tuple[tuple[float, float, float], ...] | None = None
    launch_clearance_m: float = 15.0
    takeoff_alt_m: float = 10.0
    transit_alt_m: float | None = None
    transit_layer_spacing_m: float | None = None
    safety_margin_m: float = 5.0
    min_separation_m: float = 5.0
    max_alt_m: float = 120.0
    min_alt_m: float = 2.0
    geofence_margin_m: float = 10.0
    geofence_m: tuple[tuple[float, float], ...] | None = None
    clearance_step_m: float = 0.5
    formation_tilt: bool = True
    reassign_slots: bool = True
    route_over: bool = True
    fail_on: tuple[str, ...] = ("altitude", "geofence", "endurance")
    max_dropped_fraction: float = 0.15

    def __post_init__(self) -> None:
        if self.home_m is not None:
            check_vector("home_m", self.home_m, 3)
        check_choice("launch_layout", self.launch_layout, LAUNCH_LAYOUTS)
        check_number("launch_spacing_m", self.launch_spacing_m, lo=0, hi=1000, lo_open=True)
        if self.launch_points_m is not None:
            check_points("launch_points_m", self.launch_points_m, 3)
        check_number("launch_clearance_m", self.launch_clearance_m, lo=0, hi=10_000)
        check_number("takeoff_alt_m", self.takeoff_alt_m, lo=1, hi=1000)
        if self.transit_alt_m is not None:
            check_number("transit_alt_m", self.transit_alt_m, lo=1, hi=10_000)
        if self.transit_layer_spacing_m is not None:
            check_number("transit_layer_spacing_m", self.transit_layer_spacing_m, lo=0, hi=1000)
        check_number("safety_margin_m", self.safety_margin_m, lo=0)
        check_number("min_separation_m", self.min_separation_m, lo=0)
        check_number("max_alt_m", self.max_alt_m, lo=0, lo_open=True)
        check_number("min_alt_m", self.min_alt_m, lo=0, hi=self.max_alt_m)
        check_number("geofence_margin_m", self.geofence_margin_m, lo=0, hi=10_000)
        if self.geofence_m is not None:
            check_points("geofence_m", self.geofence_m, 2, min_count=3)
        check_number("clearance_step_m", self.clearance_step_m, lo=0.01, hi=100)
        check_bool("route_over", self.route_over)
        check_bool("reassign_slots", self.reassign_slots)
        check_bool("formation_tilt", self.formation_tilt)
        check_names("fail_on", self.fail_on, CHECK_NAMES, what="check names")
        check_number("max_dropped_fraction", self.max_dropped_fraction, lo=0, hi=1)
