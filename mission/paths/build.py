"""Every drone's whole flight from a plan, in named stages (no file is written here).

:func:`build_paths` runs the stages in order, each taking the previous one's result:

1. :func:`inspection_stage`: the inspection sequence (the viewpoints in visiting order
   with the planner's detour points, ``PlanResult.leader_detours``, between them, flown
   without photo in the frame of the viewpoint they leave), the formation's slots along
   it (:func:`mission.paths.formation_paths.follower_waypoints`, paper eqs. 2-3), and
   each slot's camera: with the planner's per-drone aim (``PlanResult.aim``) its
   position, direction and photo flag at each viewpoint, else the leader's look from the
   formation slot; split into vehicle heading and gimbal angles by
   :func:`mission.paths.gimbal.split_aim`;
2. :func:`launch_stage`: the home and each drone's launch point
   (:mod:`mission.paths.launch`);
3. :func:`slot_stage`: which drone takes which slot at each point
   (:func:`mission.paths.formation_paths.assign_slots`, so legs do not cross when the
   formation turns);
4. :func:`leg_routing_stage`: with ``mission.route_over`` and the planner's router, each
   drone's inspection leg that passes closer than the margin (pockets narrower than the
   formation clearance, where the planner leaves the leader's leg straight) is routed
   for that drone alone (:func:`mission.paths.drone_legs.route_drone_legs`);
5. :func:`sortie_stage`: take-off, transit (:mod:`mission.paths.transit`: around the
   structure with the planner's router, over it without one), inspection, return,
   landing, synchronised speeds, split into sorties that fit the battery
   (:func:`mission.paths.sorties.split_sorties`);
6. :func:`mission.paths.check_report.check_mission`: clearance, separation, altitude,
   geofence, endurance, sync, gimbal; a failure named in ``mission.fail_on`` stops here.

The dialects, files and missions.json are :mod:`mission.formats`'s.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import numpy as np

from mission.errors import MissionError
from mission.paths.check_report import MissionChecks, check_mission
from mission.paths.checks import ObstacleTops, SurfaceIndex
from mission.paths.drone_legs import DroneLegRoutes, route_drone_legs
from mission.paths.formation_paths import apply_slots, assign_slots, follower_waypoints
from mission.paths.gimbal import camera_axis, look_pitch_deg, split_aim
from mission.paths.launch import Home, launch_points, plan_home
from mission.paths.sorties import SortiePath, split_sorties
from mission.paths.transit import TransitRouter

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Inspection:
    """The formation along the inspection sequence (stage 1).

    viewpoints_m : (n, 3) float, the leader's viewpoints in visiting order.
    order : (n,) int, the viewpoint index at each visiting-order position.
    offsets_m : (n_uav, 3) float, the formation's offsets (leader body frame).
    leader_m : (s, 3) float, the virtual leader along the sequence (viewpoints and detours).
    vp : (s,) int, visiting-order position of each point, -1 for detour points.
    slots_m : (n_uav, s, 3) float, slot i at each point: where its camera takes its photo
        at a viewpoint (the planner's per-drone aim may have moved it along its axis),
        the formation slot (leader + offset i) at a detour point.
    yaw_rad : (n_uav, s) float, the heading of the drone in slot i; pitch_deg : (n_uav, s)
        float, its gimbal pitch (clamped); gimbal_yaw_deg : (n_uav, s) float, its gimbal
        yaw (clockwise from the nose; 0 without a gimbal yaw axis). A detour point keeps
        the aim of the viewpoint it leaves.
    photo : (n_uav, s) bool, slot i takes a photo there (viewpoints only; none where its
        footprint holds no structure).
    camera_axis : (n_uav, s, 3) float, the optical axis those angles give.
    clamped_viewpoints : int, viewpoints where some camera's wanted pitch is outside the
        gimbal's range.
    aim : 'per_drone' (the planner's per-drone aim) or 'parallel' (every camera along the
        leader's look: the paper's mode, a hand-made plan, or ``mission.formation_tilt: false``).
    """

    viewpoints_m: np.ndarray
    order: np.ndarray
    offsets_m: np.ndarray
    leader_m: np.ndarray
    vp: np.ndarray
    slots_m: np.ndarray
    yaw_rad: np.ndarray
    pitch_deg: np.ndarray
    clamped_viewpoints: int
    gimbal_yaw_deg: np.ndarray | None = None
    photo: np.ndarray | None = None
    camera_axis: np.ndarray | None = None
    aim: str = "parallel"

    @property
    def n_uav(self) -> int:
        return int(self.slots_m.shape[0])


@dataclass(frozen=True)
class Launch:
    """The home and every drone's launch point (stage 2). launch_m : (n_uav, 3) float."""

    home: Home
    launch_m: np.ndarray


@dataclass(frozen=True)
class DroneSequence:
    """Every drone's inspection waypoints (stages 3 and 4).

    points_m : (n_uav, s, 3) float, each drone's waypoints (its slot's, plus the points
        of its legs routed alone).
    leader_m : (s, 3) float; vp : (s,) int (-1: detour or inserted point);
    yaw_rad, pitch_deg, gimbal_yaw_deg : (n_uav, s) float, each drone's heading and gimbal
        angles; photo : (n_uav, s) bool (as in :class:`Inspection`, for the slot it is in).
    slot : (s, n_uav) int, the slot each drone occupies at each point.
    leg_routes : the per-drone routes (None: not tried).
    """

    points_m: np.ndarray
    leader_m: np.ndarray
    vp: np.ndarray
    yaw_rad: np.ndarray
    pitch_deg: np.ndarray
    slot: np.ndarray
    leg_routes: DroneLegRoutes | None = None
    gimbal_yaw_deg: np.ndarray | None = None
    photo: np.ndarray | None = None


@dataclass(frozen=True)
class Sorties:
    """The whole flights (stage 5): sorties, the endurance report, the surface samples."""

    sorties: list[SortiePath]
    endurance: dict
    surface: SurfaceIndex


@dataclass(frozen=True)
class MissionPaths:
    """Everything :mod:`mission.formats` writes, computed and checked (all stages)."""

    inspection: Inspection
    launch: Launch
    sequence: DroneSequence
    sorties: list[SortiePath]
    checks: MissionChecks


def _arr(plan, name: str, shape_tail: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(getattr(plan, name), dtype=np.float64)
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail or len(a) == 0:
        raise MissionError(f"plan.{name}: expected shape (n, {', '.join(map(str, shape_tail))}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise MissionError(f"plan.{name}: contains NaN or infinite values")
    return a


def _plan_aim(plan, n: int, n_uav: int, tilt: bool):
    """The planner's per-drone aim of ``plan`` if it can be flown as given, else None."""
    aim = getattr(plan, "aim", None)
    if aim is None or aim.mode != "per_drone":
        return None
    want = (n, n_uav)
    for name in ("yaw_rad", "pitch_deg", "photo"):
        a = np.asarray(getattr(aim, name))
        if a.shape != want:
            raise MissionError(f"plan.aim.{name}: expected shape {want} (viewpoints, drones), got {a.shape}")
    pos = np.asarray(aim.positions_m, dtype=np.float64)
    if pos.shape != (n, n_uav, 3) or not np.all(np.isfinite(pos)):
        raise MissionError(f"plan.aim.positions_m: expected finite values of shape {(n, n_uav, 3)}, got {pos.shape}")
    if not tilt:
        log.warning("aim: the planner's per-drone aim assumes mission.formation_tilt: true; "
                    "flying the paper's parallel cameras instead")
        return None
    return aim


def _detours_above_floor(plan, lead: np.ndarray, slots: np.ndarray, at_vp: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """The planner's detour points lifted so that no drone flies below the viewpoints'
    floor (``viewpoints.min_drone_height_m`` above the model's base, the floor every
    viewpoint was lifted to): a detour routed for the leader near the ground would take
    the formation's lower drones under it. lead : (s, 3); slots : (n_uav, s, 3)."""
    floor = (getattr(getattr(plan, "viewpoints", None), "height_report", None) or {}).get("floor_z_m")
    if floor is None or at_vp.all():
        return lead, slots
    lift = np.where(at_vp, 0.0, np.maximum(float(floor) - slots[:, :, 2].min(axis=0), 0.0))
    if not lift.any():
        return lead, slots
    log.info("detours: %d detour point(s) lifted over the %.1f m floor (up to %.1f m)",
             int((lift > 0).sum()), float(floor), float(lift.max()))
    lead, slots = lead.copy(), slots.copy()
    lead[:, 2] += lift
    slots[:, :, 2] += lift[None, :]
    return lead, slots


def inspection_stage(plan, scenario) -> Inspection:
    """Stage 1: the slots, each drone's heading and gimbal angles, and its photos, along the
    inspection sequence.

    ``plan`` : planner.pipeline.PlanResult; ``scenario`` : its ``mission.formation_tilt``
    and the vehicle's gimbal are used. With the planner's per-drone aim (``plan.aim``,
    ``aim.mode: per_drone``) every camera is where and how the planner aimed it at each
    viewpoint (its coverage estimate assumed exactly that); else every camera looks along
    the leader's look from its formation slot, with a photo at every viewpoint.

    Raises
    ------
    MissionError
        The plan is unusable (empty, NaN, mismatched shapes).
    """
    mp, prof = scenario.mission, scenario.vehicle
    lead = _arr(plan, "leader_points_m", (3,))
    look = _arr(plan, "leader_look", (3,))
    if len(look) != len(lead):
        raise MissionError(f"plan.leader_look has {len(look)} rows, plan.leader_points_m {len(lead)}")
    offsets = np.asarray(plan.formation.offsets_m, dtype=np.float64).reshape(-1, 3)
    if len(offsets) == 0 or not np.all(np.isfinite(offsets)):
        raise MissionError("plan.formation.offsets_m: needs one finite (x, y, z) offset per drone")
    n, n_uav = len(lead), len(offsets)
    order = np.asarray(plan.order, dtype=np.int64).reshape(-1) if plan.order is not None else np.arange(n)
    if len(order) != n:
        order = np.arange(n)
    seq_lead, seq_frame, seq_vp = inspection_sequence(lead, getattr(plan, "leader_detours", ()) or ())
    # a detour point keeps the frame of the viewpoint it leaves (the formation turns on
    # the last leg into the next one); the heading is the formation frame's
    # (planner.formation.formation_headings: over a roof the previous heading snapped to
    # the roof tiles' axis), so that camera footprints are those the coverage assumed
    formation = dataclasses.replace(plan.formation, offsets_m=offsets)
    fw = follower_waypoints(seq_lead, look[seq_frame], formation, tilt=mp.formation_tilt)
    slots = fw.points_m.copy()
    aim = _plan_aim(plan, n, n_uav, mp.formation_tilt)
    at_vp = seq_vp >= 0
    seq_lead, slots = _detours_above_floor(plan, seq_lead, slots, at_vp)
    if aim is not None:
        cam_yaw = np.asarray(aim.yaw_rad, dtype=np.float64).T[:, seq_frame]
        cam_pitch = np.asarray(aim.pitch_deg, dtype=np.float64).T[:, seq_frame]
        photo = np.asarray(aim.photo, dtype=bool).T[:, seq_frame] & at_vp[None, :]
        slots[:, at_vp] = np.asarray(aim.positions_m, dtype=np.float64).transpose(1, 0, 2)[:, seq_vp[at_vp]]
    else:
        cam_yaw = np.broadcast_to(fw.yaw_rad, (n_uav, len(seq_vp))).copy()
        cam_pitch = np.broadcast_to(look_pitch_deg(look)[seq_frame], (n_uav, len(seq_vp))).copy()
        photo = np.broadcast_to(at_vp, (n_uav, len(seq_vp))).copy()
    da = split_aim(cam_yaw, cam_pitch, fw.yaw_rad, pitch_min_deg=prof.gimbal_pitch_min_deg,
                   pitch_max_deg=prof.gimbal_pitch_max_deg, gimbal_yaw=prof.gimbal_yaw,
                   yaw_min_deg=prof.gimbal_yaw_min_deg, yaw_max_deg=prof.gimbal_yaw_max_deg)
    n_clamped = int(da.clamped[:, at_vp].any(axis=0).sum())
    if n_clamped:
        log.warning(
            "gimbal: %d viewpoint(s) need a pitch outside [%g, %g] deg (e.g. %.1f deg); clamped",
            n_clamped,
            prof.gimbal_pitch_min_deg,
            prof.gimbal_pitch_max_deg,
            float(da.wanted_pitch_deg[da.clamped][0]),
        )
    return Inspection(
        viewpoints_m=lead, order=order, offsets_m=offsets, leader_m=seq_lead, vp=seq_vp, slots_m=slots,
        yaw_rad=da.yaw_rad, pitch_deg=da.gimbal_pitch_deg, clamped_viewpoints=n_clamped,
        gimbal_yaw_deg=da.gimbal_yaw_deg, photo=photo,
        camera_axis=camera_axis(da.yaw_rad, da.gimbal_pitch_deg, da.gimbal_yaw_deg),
        aim="parallel" if aim is None else "per_drone",
    )


def inspection_sequence(lead: np.ndarray, detours) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Viewpoints with the planner's detour points between them.

    ``lead`` : (n, 3) float; ``detours`` : n - 1 arrays (k_j, 3) (or empty: none).
    Returns ``points`` (s, 3), ``frame`` (s,) int (the viewpoint whose formation frame
    each point uses) and ``vp`` (s,) int (visiting-order position, -1 for detours).
    """
    n = len(lead)
    if len(detours) != n - 1 or not any(len(np.asarray(d).reshape(-1, 3)) for d in detours):
        return lead, np.arange(n), np.arange(n)
    pts, frame, vp = [], [], []
    for k in range(n):
        pts.append(lead[k])
        frame.append(k)
        vp.append(k)
        if k < n - 1:
            d = np.asarray(detours[k], dtype=np.float64).reshape(-1, 3)
            if not np.all(np.isfinite(d)):
                raise MissionError(f"plan.leader_detours[{k}]: contains NaN or infinite values")
            for q in d:
                pts.append(q)
                frame.append(k)
                vp.append(-1)
    return np.asarray(pts), np.asarray(frame), np.asarray(vp)


def launch_stage(plan, scenario, inspection: Inspection) -> Launch:
    """Stage 2: the home (:func:`mission.paths.launch.plan_home`) and the launch points,
    the row facing the model's centre and sorted by each drone's first slot."""
    mp = scenario.mission
    home = plan_home(plan, mp)
    verts = np.asarray(plan.mesh.vertices, dtype=np.float64)
    centre = (verts.min(axis=0)[:2] + verts.max(axis=0)[:2]) / 2
    launch = launch_points(home.position_m, inspection.slots_m[:, 0], centre, mp, inspection.n_uav)
    return Launch(home=home, launch_m=launch)


def slot_stage(inspection: Inspection, scenario) -> DroneSequence:
    """Stage 3: each drone's slot at each point (``mission.reassign_slots``; else drone i
    keeps slot i) and so each drone's waypoints."""
    ins = inspection
    if scenario.mission.reassign_slots:
        slot = assign_slots(ins.slots_m)
        points = apply_slots(ins.slots_m, slot)
    else:
        slot = np.broadcast_to(np.arange(ins.n_uav), (len(ins.vp), ins.n_uav))
        points = ins.slots_m
    per_slot = {name: _per_slot(ins, name) for name in ("yaw_rad", "pitch_deg", "gimbal_yaw_deg", "photo")}
    k = np.arange(len(ins.vp))[None, :]
    drone = {name: a[np.asarray(slot).T, k] for name, a in per_slot.items()}
    return DroneSequence(points_m=points, leader_m=ins.leader_m, vp=ins.vp, slot=slot, **drone)


def _per_slot(ins: Inspection, name: str) -> np.ndarray:
    """(n_uav, s) array of ``ins.<name>`` (a hand-built Inspection may give (s,) or None)."""
    a = getattr(ins, name)
    s = len(ins.vp)
    if a is None:
        a = np.zeros(s) if name != "photo" else ins.vp >= 0
    a = np.asarray(a)
    return np.broadcast_to(a, (ins.n_uav, s)).copy() if a.ndim == 1 else a


def leg_routing_stage(seq: DroneSequence, plan, scenario, surface: SurfaceIndex | None = None) -> DroneSequence:
    """Stage 4: each drone's leg closer than ``safety_margin_m`` routed at the margin
    (``mission.route_over`` with the planner's router and more than one point), then
    split away from the structure where its exact distance (``surface``) is still under
    the margin; the inserted points fly the heading, pitch and slot of the leg's start,
    without photo."""
    mp = scenario.mission
    router = getattr(plan, "router", None)
    if not (mp.route_over and (router is not None or surface is not None) and seq.points_m.shape[1] > 1):
        return seq
    routes = route_drone_legs(seq.points_m, router, mp.safety_margin_m, min_separation_m=mp.min_separation_m,
                              surface=surface, step_m=mp.clearance_step_m, movable=seq.vp < 0)
    if not routes.report["points_inserted"]:
        return dataclasses.replace(seq, leg_routes=routes)
    src = routes.source
    lead_shift = (seq.leader_m - seq.points_m.mean(axis=0))[src]
    points = routes.points_m
    log.info(
        "drone legs: %d leg(s) routed at the %.1f m margin (%d drone legs, %d points added)",
        routes.report["legs_routed"], mp.safety_margin_m, routes.report["drone_legs_routed"],
        routes.report["points_inserted"],
    )
    ins = routes.inserted
    return DroneSequence(
        points_m=points, leader_m=points.mean(axis=0) + lead_shift, vp=np.where(ins, -1, seq.vp[src]),
        yaw_rad=seq.yaw_rad[:, src], pitch_deg=seq.pitch_deg[:, src], slot=np.asarray(seq.slot)[src],
        leg_routes=routes, gimbal_yaw_deg=seq.gimbal_yaw_deg[:, src], photo=seq.photo[:, src] & ~ins[None, :],
    )


def sortie_stage(seq: DroneSequence, launch: Launch, plan, scenario, surface: SurfaceIndex | None = None) -> Sorties:
    """Stage 5: whole flights split into sorties that fit the battery.

    ``mission.route_over``: around the structure with the planner's router when the plan
    has one (:class:`mission.paths.transit.TransitRouter`), else over it (level legs
    raised, :class:`mission.paths.checks.ObstacleTops`); without it, direct legs. The
    surface samples (seeded by ``solver.seed``) are kept for the checks.
    """
    mp, prof = scenario.mission, scenario.vehicle
    router = getattr(plan, "router", None)
    rng = np.random.default_rng(int(getattr(scenario.solver, "seed", 0)))
    surface = SurfaceIndex(plan.mesh, mp.clearance_step_m, rng=rng) if surface is None else surface
    transit = (TransitRouter(router, mp.safety_margin_m, surface=surface, step_m=mp.clearance_step_m,
                             min_separation_m=mp.min_separation_m)
               if mp.route_over and router is not None else None)
    obstacles = ObstacleTops(surface.points, mp.safety_margin_m) if mp.route_over and transit is None else None
    camera = getattr(plan.formation, "camera", None)
    sorties, endurance = split_sorties(
        seq.points_m, seq.yaw_rad, seq.pitch_deg, launch.launch_m, mp, prof, obstacles=obstacles, seq_vp=seq.vp,
        transit=transit, leader_m=seq.leader_m, gimbal_yaw_deg=seq.gimbal_yaw_deg, photo=seq.photo,
        aim_distance_m=None if camera is None else camera.distance_m,
    )
    if len(sorties) > 1:
        log.warning("endurance: the mission needs %d sorties (budget %.0f s each)", len(sorties), endurance["budget_s"])
    return Sorties(sorties=sorties, endurance=endurance, surface=surface)


def build_paths(plan, scenario) -> MissionPaths:
    """Compute and check every drone's flight of a plan (stages 1-6 of the module docstring).

    Parameters
    ----------
    plan : planner.pipeline.PlanResult
    scenario : mission.config.scenario.Scenario

    Returns
    -------
    MissionPaths

    Raises
    ------
    CheckError
        A check named in ``scenario.mission.fail_on`` failed.
    MissionError
        The plan is unusable (empty, NaN, mismatched shapes).
    """
    inspection = inspection_stage(plan, scenario)
    launch = launch_stage(plan, scenario, inspection)
    surface = SurfaceIndex(plan.mesh, scenario.mission.clearance_step_m,
                           rng=np.random.default_rng(int(getattr(scenario.solver, "seed", 0))))
    seq = leg_routing_stage(slot_stage(inspection, scenario), plan, scenario, surface)
    flights = sortie_stage(seq, launch, plan, scenario, surface)
    checks = check_mission(flights.sorties, launch.launch_m, flights.surface, flights.endurance, scenario,
                           clamped_viewpoints=inspection.clamped_viewpoints)
    return MissionPaths(inspection=inspection, launch=launch, sequence=seq, sorties=flights.sorties, checks=checks)


__all__ = [
    "DroneSequence",
    "Inspection",
    "Launch",
    "MissionPaths",
    "Sorties",
    "build_paths",
    "inspection_sequence",
    "inspection_stage",
    "launch_stage",
    "leg_routing_stage",
    "slot_stage",
    "sortie_stage",
]
