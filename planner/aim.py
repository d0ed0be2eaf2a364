"""Per-drone aim: every camera perpendicular to its own patch of surface (issue 13).

The paper's formation copies the virtual leader's look vector to every follower: only
the formation's centre looks perpendicularly at the surface, and on a structure small
or curved next to the 48 m x 34 m formation footprint most follower cameras look past
it or hit it at a slant. ``mode: per_drone`` (the default) aims each camera at what it
sees; ``mode: parallel`` keeps the paper's parallel cameras (the ``*_paper`` scenarios).

For every viewpoint (in visiting order) and every formation slot:

1. The camera starts at its formation slot (leader + R Delta_i, the frames of
   :func:`planner.formation.formation_frames` that the mission flies), along the
   leader's look: the paper's camera.
2. Its patch is found (:func:`planner.footprint.visible_patches`): the surface samples
   inside its alpha x beta footprint, within ``range_factor * d``, on faces turned
   towards it and not hidden behind anything else. A footprint with no such sample holds
   no structure: that camera takes **no photo** there (it still flies its slot, along
   the leader's look) and the report says how many and where.
3. The new optical axis: the inward normal averaged (by area) over the head-on part of
   the patch, where that axis meets the structure square (within ``head_on_tol_deg``);
   else the direction to the patch's head-on point, the least incidence a camera that
   does not leave its slot can have (a follower beyond a building's corner looks at the
   face near the corner instead of past it). The axis turns at most ``max_turn_deg``
   per iteration and is pointed by a camera frame without roll
   (:func:`planner.footprint.axis_frames`): an axis within ``nadir_tol_deg`` of vertical
   is flown vertical at the formation's heading (no turn for a tilt that small), and the
   elevation stays in the camera's pitch range (:class:`AimLimits`; the 3DR Solo's
   gimbal: -90..0, it cannot look up).
4. Once its axis has settled (it turned less than :data:`MOVE_BELOW_TURN_DEG`), the
   camera moves: a camera square to its patch moves along its axis so that its head-on
   point is d away (``keep_distance``); one that is not (its patch's normal does not
   meet the structure square from where it is: a camera of the upper row above a
   house's eave, one at a corner past the end of a wall) **slides** to where it would
   be: d out along the normal of the head-on part of its patch from its head-on point,
   brought within ``slide_factor`` of the footprint (w across, h up) of its slot in the
   slot plane (the plane across the leader's look) and no lower than the floor or the
   viewpoint's lowest slot (the formation's bottom row, which the viewpoints lifted clear). Where
   the move would put it closer than ``AimLimits.clearance_m`` to the structure (the
   caller's distance function), below the floor, more than d from its slot, or closer
   than ``AimLimits.min_separation_m`` + :data:`SEPARATION_MARGIN_M` to another camera
   of its viewpoint, a shorter move (3/4, 1/2, 1/4 of it, or none) is taken.
5. Steps 2-4 are repeated (``iterations``) from the new position along the new axis,
   until the axes turn less than 0.2 deg and the moves are under 0.1 m. A camera whose
   last footprint holds nothing (it turned away from a sliver it saw at first) goes back
   to the paper's slot and axis and keeps its photo.
6. **The slide guard** (:func:`guard_slides`): the aim is also made without slides
   (moves along the axes only); a viewpoint keeps its slides unless they leave unseen
   more than ``slide_max_loss`` (2 %) of the surface its cameras see without them, seen
   by no photo of the plan (the coverage estimate's rule, with occlusion). A slide faces
   a patch head-on but gives up what the camera saw obliquely from its slot; where no
   other photo sees that, the slide is not worth it.

Choices where the issue is silent, and why (measured on the built-in L-shaped tower,
56 cameras): the issue asks for the inward normal averaged over the whole footprint. A
footprint that spans an edge (a wall and the roof above it, two walls at a corner)
averages to the edge's bisector, and its axis then meets both faces at 30-45 deg:
median incidence 30 deg, against 0 deg for the rule above (the axes meet the structure
100 % of the time either way; the paper's parallel cameras 57 %). On a curved surface
(a column, a dome) the head-on part is the patch around the foot of the perpendicular
from the camera, and both rules agree. A head-on point farther than d counts as seen
30 deg more obliquely per d beyond it, so a camera over the edge of a roof keeps that
roof rather than the lower one 40 m below it (which cost 11 points of roof coverage).

The slide (issue 13 follow-up), measured on the bench's pitched-roof house (20 m x 30 m,
8 m eaves, 20 deg roof; ``bench/aim_figures.py``, the plan's figures, 32 photos at the
paper's spacing): with moves along the axis only (``slide_factor: 0``) the upper row,
7.8 m above the leader and 10 m above the eaves, can only look down at the walls
(median incidence 26.0 deg, p90 39.6). With slides and the 2 m separation margin of the
axis moves: at most 1/4 of the footprint 13.7 / 24.0, 1/2 0.0 / 9.4 (every axis on the
structure either way), 3/4 0.0 / 11.6 (the corner cameras crowd each other). Flown on
PX4 (the simulator's records), a slid pair 7 m apart came within 3.3 m as the lower
drone climbed past the upper one towards the roof viewpoint (the drones do not leave a
viewpoint at the same instant), so a pair with a slid camera keeps
:data:`SLIDE_SEPARATION_MARGIN_M` (5 m) more than the minimum separation: house 0.0 /
20.2 deg (flown: the same, smallest separation 6.0 m, the formation's own at launch);
margins of 3, 4, 6 m gave p90 12.4, 15.7, 22.5. With ``formation.spacing: auto`` (the
rows already at the minimum separation, 8 m) most slides are refused: 9.1 / 24.2. The
house meets the issue's target with the paper's spacing, and barely with ``auto``.
Elsewhere the slide straightens the cameras past a corner: p90 incidence on the
built-in tower 32.1 -> 0.0 deg, the 10 m column 26.2 -> 14.0, the dome 7.6 -> 4.9.

Without the guard, on the Turtle Tower (808 photos) the slides cost coverage: 51.4 % ->
45.5 % (20000 samples; the paper's parallel cameras 51.5 %), the oblique views of the
cameras past a facade's edge lost; a guard per viewpoint (its own cameras' view only)
undid the house's slides too (their roof views are the roof viewpoint's anyway), hence
the plan-wide count. With it (2 %, counted on 20000 of the 100000 samples): Turtle
51.5 %, median 0.0, p90 27.1 deg (30.9 without slides), 70 of its 157 viewpoints with
slides keep them; the house keeps all
(coverage 100 %); the built-in tower 95.7 % (96.1 % without slides; report.json). It
costs a second pass of the aim and the visibility count (the Turtle's aim 5.7 s ->
12.8 s: two passes of 6 s, the count 1.3 s). Two other ideas were not needed: a more robust patch normal at an edge (the
head-on part already keeps the larger square face of a footprint that straddles an
eave) and a spacing rule on height (:mod:`planner.spacing` already scales the rows by
the structure's height).

The figures (:meth:`CameraAim.report`) are those of the issue: per camera whether its
optical axis meets the structure within the cast range, the incidence there, and, for
the cameras that take photos, the median and 90th percentile incidence, next to the
same figures for the paper's parallel cameras.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from planner.coverage import CoverageParams, visible_pairs
from planner.footprint import (
    SurfaceSamples,
    axis_frames,
    axis_hits,
    visible_patches,
)
from planner.formation import Formation, body_frames, formation_frames
from planner.raycast import SegmentIndex
from planner.validation import check_bool, check_choice, check_number

AIM_MODES = ("per_drone", "parallel")

#: Two cameras of a viewpoint are kept this much farther apart than the minimum separation.
SEPARATION_MARGIN_M = 2.0
#: ... and this much where one of them slid: the drones do not leave a viewpoint at the
#: same instant, and on the house a slid pair 7 m apart came within 3.3 m as one climbed
#: past the other towards the roof viewpoint (PX4 simulator, ``bench/aim_figures.py --fly``).
SLIDE_SEPARATION_MARGIN_M = 5.0
#: A camera moves along its axis only once the axis turned less than this in an iteration.
MOVE_BELOW_TURN_DEG = 5.0
#: Shorter moves tried when a full move breaks the clearance (fractions of the move).
MOVE_FRACTIONS = (1.0, 0.75, 0.5, 0.25)
#: The coverage rule the slide guard counts what a camera sees with (range, incidence).
GUARD_COVERAGE = CoverageParams()
#: The slide guard counts on at most this many of the surface samples (every k-th).
GUARD_MAX_SAMPLES = 20_000


@dataclass(frozen=True)
class AimParams:
    """Scenario section ``aim:``: how each camera is aimed (see the module docstring).

    mode : 'per_drone' (default: each camera perpendicular to its own patch, no photo
        where its footprint holds no structure) | 'parallel' (the paper's: every camera
        along the leader's look, a photo everywhere).
    iterations : at most this many re-aims (each from the new position along the new axis).
    range_factor : a camera's patch is the surface within this times d (the issue
        measures axis hits within 2 d).
    keep_distance : move each camera along its axis to keep its head-on point at d.
    max_distance_factor : a camera whose patch stays farther than this times d (its move
        blocked by the clearance) is counted ``far`` in the report.
    nadir_tol_deg : an axis this close to vertical is flown vertical, at the formation's heading.
    max_turn_deg : an axis turns at most this much per iteration (a patch seen at the edge
        of the image stays in view while the axis swings onto it).
    head_on_tol_deg : the head-on part of a patch: its samples seen within this of its
        least incidence; an axis within this of square to the surface it meets is square.
    slide_factor : a camera that cannot face its patch square may slide within its slot
        plane at most this fraction of the footprint across (w) and up (h) from its slot
        (0: it only moves along its axis).
    slide_max_loss : a viewpoint's slides are undone where they leave unseen more than this
        fraction of what its cameras see without them (:func:`guard_slides`).
    """

    mode: str = "per_drone"
    iterations: int = 8
    range_factor: float = 2.0
    keep_distance: bool = True
    max_distance_factor: float = 1.5
    nadir_tol_deg: float = 3.0
    max_turn_deg: float = 15.0
    head_on_tol_deg: float = 5.0
    slide_factor: float = 0.5
    slide_max_loss: float = 0.02

    def __post_init__(self) -> None:
        check_choice("mode", self.mode, AIM_MODES)
        check_number("iterations", self.iterations, lo=1, hi=50, integer=True)
        check_number("range_factor", self.range_factor, lo=1, hi=10)
        check_bool("keep_distance", self.keep_distance)
        check_number("max_distance_factor", self.max_distance_factor, lo=1, hi=10)
        check_number("nadir_tol_deg", self.nadir_tol_deg, lo=0, hi=45)
        check_number("max_turn_deg", self.max_turn_deg, lo=0.5, hi=180)
        check_number("head_on_tol_deg", self.head_on_tol_deg, lo=0.1, hi=45)
        check_number("slide_factor", self.slide_factor, lo=0, hi=1)
        check_number("slide_max_loss", self.slide_max_loss, lo=0, hi=1)


@dataclass(frozen=True)
class AimLimits:
    """What the drones allow the aim (the caller's: the mission's vehicle and margins).

    pitch_min_deg, pitch_max_deg : the camera's elevation range (the gimbal's pitch range;
        the 3DR Solo's -90..0). clearance_m : no camera moved closer than this to the
        structure. min_separation_m : no two cameras of a viewpoint moved closer than this
        (+ :data:`SEPARATION_MARGIN_M`).
    """

    pitch_min_deg: float = -90.0
    pitch_max_deg: float = 0.0
    clearance_m: float = 5.0
    min_separation_m: float = 5.0

    def __post_init__(self) -> None:
        check_number("pitch_min_deg", self.pitch_min_deg, lo=-180, hi=90)
        check_number("pitch_max_deg", self.pitch_max_deg, lo=self.pitch_min_deg, hi=90)
        check_number("clearance_m", self.clearance_m, lo=0)
        check_number("min_separation_m", self.min_separation_m, lo=0)


@dataclass(frozen=True)
class CameraAim:
    """Every drone's camera at every viewpoint, in visiting order (n viewpoints, u slots).

    mode : the :class:`AimParams` mode it was made with.
    look : (n, 3) float, the leader's look vectors (the formation's frames).
    slots_m : (n, u, 3) float, the formation slots (paper eqs. 2-3, before any move).
    positions_m : (n, u, 3) float, where each camera takes its photo.
    yaw_rad : (n, u) float, the camera's azimuth (CCW from +x; the formation's heading
        for a vertical axis); pitch_deg : (n, u) float, its elevation.
    photo : (n, u) bool, the camera takes a photo (its footprint holds structure).
    axis_hit : (n, u) bool, its optical axis meets the structure within the cast range;
    incidence_deg : (n, u) float, the angle between the axis and the surface normal
        there (NaN without a hit); distance_m : (n, u) float, the hit's distance (inf).
    moved_m : (n, u) float, distance from the slot; clearance_limited,
        separation_limited : (n, u) bool, a move was shortened or refused.
    patch_distance_m : (n, u) float, the patch's mean depth along the axis (NaN: empty).
    parallel : dict of (n, u) arrays ``axis_hit``, ``incidence_deg``, ``distance_m``,
        ``sees``: the paper's parallel cameras, for comparison.
    range_m : the cast range; distance_target_m : d.
    slide_state : (n,) int8, per viewpoint: 0 no camera slid, 1 its slides kept, 2 undone
        by the guard (:func:`guard_slides`); None: no slide tried.
    """

    mode: str
    look: np.ndarray
    slots_m: np.ndarray
    positions_m: np.ndarray
    yaw_rad: np.ndarray
    pitch_deg: np.ndarray
    photo: np.ndarray
    axis_hit: np.ndarray
    incidence_deg: np.ndarray
    distance_m: np.ndarray
    moved_m: np.ndarray
    clearance_limited: np.ndarray
    separation_limited: np.ndarray
    patch_distance_m: np.ndarray
    parallel: dict[str, np.ndarray] = field(repr=False)
    range_m: float = 0.0
    distance_target_m: float = 0.0
    max_distance_factor: float = 1.5
    slide_state: np.ndarray | None = None

    @property
    def frames(self) -> np.ndarray:
        """(n, u, 3, 3) float, each camera's frame (columns axis, image left, image up)."""
        n, u = self.yaw_rad.shape
        return body_frames(self.yaw_rad.ravel(), self.pitch_deg.ravel()).reshape(n, u, 3, 3)

    def parallel_cameras(self) -> tuple[np.ndarray, np.ndarray]:
        """The paper's cameras at the same viewpoints: the slots (n*u, 3) and the formation's
        frames (n*u, 3, 3), every camera along the leader's look."""
        u = self.slots_m.shape[1]
        return self.slots_m.reshape(-1, 3), np.repeat(formation_frames(self.look, tilt=True).frames, u, axis=0)

    def subset(self, positions: np.ndarray) -> "CameraAim":
        """The aim at the visiting-order ``positions`` ((k,) int) only (a viewpoint dropped
        from the path takes its cameras with it)."""
        k = np.asarray(positions, dtype=np.int64)
        per_vp = {name: getattr(self, name)[k] for name in (
            "look", "slots_m", "positions_m", "yaw_rad", "pitch_deg", "photo", "axis_hit", "incidence_deg",
            "distance_m", "moved_m", "clearance_limited", "separation_limited", "patch_distance_m")}
        state = None if self.slide_state is None else self.slide_state[k]
        return dataclasses.replace(self, **per_vp, parallel={key: v[k] for key, v in self.parallel.items()},
                                   slide_state=state)

    @property
    def axes(self) -> np.ndarray:
        """(n, u, 3) float, each camera's optical axis (unit)."""
        return self.frames[..., 0]

    def report(self) -> dict[str, Any]:
        """JSON-able figures: photos, cameras without structure (and where), axis hits and
        incidence of the photos, moves, next to the same figures of the parallel cameras."""
        n, u = self.photo.shape
        none = np.argwhere(~self.photo)
        d = self.distance_target_m
        far = self.photo & (self.patch_distance_m > self.max_distance_factor * d + 1e-6)
        moved = self.moved_m > 0.1
        par_sees = self.parallel["sees"]
        return {
            "mode": self.mode,
            "viewpoints": int(n),
            "cameras": int(n * u),
            "photos": int(self.photo.sum()),
            "no_structure": int((~self.photo).sum()),
            "no_structure_by_slot": [int(x) for x in (~self.photo).sum(axis=0)],
            "no_structure_at": [{"order_pos": int(k), "slot": int(i)} for k, i in none],
            "range_m": _r(self.range_m),
            "photos_axis_on_structure": _frac(self.axis_hit[self.photo]),
            "photos_incidence_median_deg": _pct(self.incidence_deg[self.photo & self.axis_hit], 50),
            "photos_incidence_p90_deg": _pct(self.incidence_deg[self.photo & self.axis_hit], 90),
            "photos_within_15_deg": _frac((self.incidence_deg <= 15.0)[self.photo]),
            "photos_axis_distance_median_m": _pct(self.distance_m[self.photo & self.axis_hit], 50),
            "moved": int(moved.sum()),
            "moved_max_m": _r(float(self.moved_m.max())) if self.moved_m.size else 0.0,
            "clearance_limited": int(self.clearance_limited.sum()),
            "separation_limited": int(self.separation_limited.sum()),
            "far": int(far.sum()),
            "slide_viewpoints": {"kept": int((self.slide_state == 1).sum()), "undone": int((self.slide_state == 2).sum())}
            if self.slide_state is not None else None,
            "parallel": {
                "cameras_seeing_structure": int(par_sees.sum()),
                "axis_on_structure": _frac(self.parallel["axis_hit"]),
                "incidence_median_deg": _pct(self.parallel["incidence_deg"][self.parallel["axis_hit"]], 50),
                "incidence_p90_deg": _pct(self.parallel["incidence_deg"][self.parallel["axis_hit"]], 90),
                "within_15_deg": _frac(self.parallel["incidence_deg"] <= 15.0),
            },
        }


def _r(x: float, nd: int = 3) -> float:
    return round(float(x), nd)


def _frac(mask: np.ndarray) -> float | None:
    m = np.asarray(mask, dtype=bool)
    return _r(float(m.mean()), 4) if m.size else None


def _pct(x: np.ndarray, q: float) -> float | None:
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    return _r(float(np.percentile(x, q)), 2) if len(x) else None


def aim_cameras(
    index: SegmentIndex,
    face_normals: np.ndarray,
    samples: SurfaceSamples,
    leader_m: np.ndarray,
    look: np.ndarray,
    formation: Formation,
    params: AimParams,
    *,
    limits: AimLimits = AimLimits(),
    distance_m: Callable[[np.ndarray], np.ndarray] | None = None,
    floor_z_m: float = -math.inf,
    tolerance_m: float = 0.05,
) -> CameraAim:
    """Aim every camera of the formation at every viewpoint (see the module docstring).

    index, face_normals : the ray caster and its triangles' outward normals
        (:func:`planner.footprint.triangle_normals`); samples : the surface samples the
        patches are made of (:func:`planner.footprint.surface_samples`).
    leader_m, look : (n, 3) float, the viewpoints and look vectors in visiting order (the
        formation's heading over a roof depends on the previous viewpoint).
    formation : the offsets and the camera (field of view, d).
    limits : pitch range, clearance and separation (:class:`AimLimits`).
    distance_m : points (m, 3) -> (m,) float, a lower bound of their distance to the
        structure (negative inside), for the clearance of the moves; None: moves are not
        checked against the structure (only the patch distance).
    floor_z_m : no camera moved below this height.
    tolerance_m : the caster's deviation (a proxy's): hits closer to a sample do not hide it.
    """
    one = _aim_once(index, face_normals, samples, leader_m, look, formation, params, limits=limits,
                    distance_m=distance_m, floor_z_m=floor_z_m, tolerance_m=tolerance_m)
    if params.mode != "per_drone" or not params.keep_distance or params.slide_factor <= 0 or not len(one.photo):
        return one
    still = _aim_once(index, face_normals, samples, leader_m, look, formation,
                      dataclasses.replace(params, slide_factor=0.0), limits=limits, distance_m=distance_m,
                      floor_z_m=floor_z_m, tolerance_m=tolerance_m)
    return guard_slides(one, still, samples, index, formation.require_camera(), max_loss=params.slide_max_loss,
                        tolerance_m=tolerance_m)


def guard_slides(slid: CameraAim, still: CameraAim, samples: SurfaceSamples, index: SegmentIndex, camera: Any, *,
                 max_loss: float, tolerance_m: float = 0.05) -> CameraAim:
    """``slid`` (the aim with slides) where its slides cost no coverage, else ``still`` (the
    aim moving along the axes only), viewpoint by viewpoint.

    A viewpoint whose cameras differ keeps ``slid``'s unless more than ``max_loss`` of
    the samples its cameras see in ``still`` are seen by no photo of ``slid`` anywhere
    (what it sees is counted by the coverage estimate's rule, :data:`GUARD_COVERAGE`,
    with occlusion: :func:`planner.coverage.visible_pairs`, on at most
    :data:`GUARD_MAX_SAMPLES` of ``samples``). Returns the merged aim, with
    ``slide_state`` (n,) int8: 0 no slide, 1 kept, 2 undone.
    """
    n, u = slid.photo.shape
    differ = (np.abs(slid.positions_m - still.positions_m).max(axis=(1, 2)) > 1e-6) \
        | (np.abs(slid.axes - still.axes).max(axis=(1, 2)) > 1e-6) | (slid.photo != still.photo).any(axis=1)

    step = max(1, -(-len(samples.points_m) // GUARD_MAX_SAMPLES))
    pts, nrm = samples.points_m[::step], samples.normals[::step]

    def seen(aim: CameraAim, vps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx = np.flatnonzero((aim.photo & vps[:, None]).reshape(-1))
        cam, smp = visible_pairs(pts, nrm, aim.positions_m.reshape(-1, 3)[idx],
                                 aim.frames.reshape(-1, 3, 3)[idx], camera, GUARD_COVERAGE, index=index,
                                 tolerance_m=tolerance_m)
        return idx[cam] // u, smp

    state = np.zeros(n, dtype=np.int8)
    if differ.any():
        _, s1 = seen(slid, np.ones(n, dtype=bool))
        covered = np.zeros(len(pts), dtype=bool)
        covered[s1] = True
        v0, s0 = seen(still, differ)
        lost = np.bincount(v0[~covered[s0]], minlength=n)
        undo = differ & (lost > max_loss * np.maximum(np.bincount(v0, minlength=n), 1))
        state[differ] = np.where(undo[differ], 2, 1)
    else:
        undo = differ
    merged = {}
    for f in dataclasses.fields(CameraAim):
        a, b = getattr(slid, f.name), getattr(still, f.name)
        if isinstance(a, np.ndarray) and a.shape[:1] == (n,) and f.name not in ("look", "slide_state"):
            w = undo.reshape((n,) + (1,) * (a.ndim - 1))
            merged[f.name] = np.where(w, b, a)
    return dataclasses.replace(slid, **merged, slide_state=state)


def _aim_once(
    index: SegmentIndex,
    face_normals: np.ndarray,
    samples: SurfaceSamples,
    leader_m: np.ndarray,
    look: np.ndarray,
    formation: Formation,
    params: AimParams,
    *,
    limits: AimLimits = AimLimits(),
    distance_m: Callable[[np.ndarray], np.ndarray] | None = None,
    floor_z_m: float = -math.inf,
    tolerance_m: float = 0.05,
) -> CameraAim:
    """One pass of the aim (:func:`aim_cameras` without the slide guard)."""
    camera = formation.require_camera()
    d = camera.distance_m
    lead = np.asarray(leader_m, dtype=np.float64).reshape(-1, 3)
    lk = np.asarray(look, dtype=np.float64).reshape(-1, 3)
    n, u = len(lead), formation.n_uav
    ff = formation_frames(lk, tilt=True)
    slots = lead[:, None, :] + np.einsum("nij,kj->nki", ff.frames, formation.offsets_m)
    pos0 = slots.reshape(-1, 3)
    heading = np.repeat(ff.yaw_rad, u)
    frames0 = np.repeat(ff.frames, u, axis=0)
    yaw0, pitch0 = heading.copy(), np.repeat(ff.pitch_deg, u)
    range_m = params.range_factor * d
    half_w = params.slide_factor * formation.footprint_w_m
    half_h = params.slide_factor * formation.footprint_h_m
    low = np.repeat(slots[:, :, 2].min(axis=1), u)  # a slide stays above the formation's lowest slot

    def patches(p, fr):
        return visible_patches(samples, index, p, fr, camera, range_m=range_m, tolerance_m=tolerance_m,
                               head_on_tol_deg=params.head_on_tol_deg, distance_m=d,
                               elevation_deg=(limits.pitch_min_deg, limits.pitch_max_deg))

    def axis(p, fr):
        return axis_hits(index, face_normals, p, fr[:, :, 0], range_m=range_m)

    k_all = n * u
    patch0 = patches(pos0, frames0)
    hit0, inc0, dist0 = axis(pos0, frames0)
    par = {"axis_hit": hit0, "incidence_deg": inc0, "distance_m": dist0,
           "sees": patch0.sees}
    par = {k: v.reshape(n, u) for k, v in par.items()}
    clear_lim = np.zeros(k_all, dtype=bool)
    sep_lim = np.zeros(k_all, dtype=bool)
    slid = np.zeros(k_all, dtype=bool)
    pos, yaw, pitch = pos0.copy(), yaw0.copy(), pitch0.copy()
    if params.mode == "parallel":
        photo, final = np.ones(k_all, dtype=bool), patch0
    else:
        photo = patch0.sees.copy()
        frames = frames0.copy()
        act = np.flatnonzero(photo)
        pt = patch0.subset(act)
        for _ in range(params.iterations):
            if not len(act):
                break
            p, ax = pos[act], frames[act, :, 0]
            has = np.isfinite(pt.target_m[:, 0])
            to = np.where(has[:, None], pt.target_m - p, ax)
            # perpendicular to the head-on part of the patch where that axis meets the
            # structure square (within head_on_tol_deg); else at the head-on point, the
            # least incidence a camera that only turns can have
            perp = np.where(has[:, None], np.nan_to_num(pt.target_normal), ax)
            p_hit, p_inc, _ = axis_hits(index, face_normals, p, perp, range_m=range_m)
            square = has & p_hit & (np.nan_to_num(p_inc, nan=90.0) <= params.head_on_tol_deg)
            want = np.where(square[:, None], perp, to / np.linalg.norm(to, axis=1, keepdims=True))
            y, pi, fr = axis_frames(_turn_towards(ax, want, params.max_turn_deg), heading[act],
                                    nadir_tol_deg=params.nadir_tol_deg,
                                    pitch_min_deg=limits.pitch_min_deg, pitch_max_deg=limits.pitch_max_deg)
            new_ax = fr[:, :, 0]
            turn = np.degrees(np.arccos(np.clip(np.einsum("ki,ki->k", new_ax, ax), -1.0, 1.0)))
            full = pos.copy()
            settled = (turn < MOVE_BELOW_TURN_DEG) & has
            delta = np.zeros_like(p)
            if params.keep_distance:
                # move once the axis has nearly settled (a camera still turning would
                # move along an axis it is about to leave): along it to keep its head-on point at d
                delta += np.where(settled, np.einsum("ki,ki->k", to, new_ax) - d, 0.0)[:, None] * new_ax
            if params.keep_distance and params.slide_factor > 0:
                # a camera that cannot face its patch square from where it is slides within
                # its slot plane to where it would (d out along the patch's normal), bounded
                slide = settled & ~square
                goal = _in_slot_box(np.nan_to_num(pt.target_m) - d * np.nan_to_num(pt.target_normal), pos0[act],
                                    frames0[act], half_w, half_h)
                goal[:, 2] = np.maximum(goal[:, 2], np.maximum(floor_z_m, low[act]))
                delta = np.where(slide[:, None], goal - p, delta)
            if params.keep_distance:
                sliding = slid.copy()  # slid before, or sliding now
                if params.slide_factor > 0:
                    sliding[act] |= slide & (np.linalg.norm(delta, axis=1) > 1e-3)
                need = limits.min_separation_m + np.where(sliding, SLIDE_SEPARATION_MARGIN_M, SEPARATION_MARGIN_M)
                full[act], limited, apart = _moved(pos, act, delta, pos0[act], d, limits, distance_m, floor_z_m, u,
                                                   need)
                slid[act] |= sliding[act] & (np.linalg.norm(full[act] - p, axis=1) > 1e-3)
                clear_lim[act] |= limited
                sep_lim[act] |= apart
            step = np.linalg.norm(full[act] - p, axis=1)
            pos[act], yaw[act], pitch[act], frames[act] = full[act], y, pi, fr
            pt = patches(pos[act], frames[act])
            if turn.max(initial=0.0) < 0.2 and step.max(initial=0.0) < 0.1:
                break
        # a camera that lost its patch on the way goes back to the paper's slot and axis
        lost = act[~pt.sees]
        pos[lost], yaw[lost], pitch[lost] = pos0[lost], yaw0[lost], pitch0[lost]
        clear_lim[lost] = sep_lim[lost] = False
        final = patches(pos, body_frames(yaw, pitch))
    frames_f = body_frames(yaw, pitch)
    hit, inc, dist = axis(pos, frames_f)
    return CameraAim(
        mode=params.mode, look=lk, slots_m=slots, positions_m=pos.reshape(n, u, 3), yaw_rad=yaw.reshape(n, u),
        pitch_deg=pitch.reshape(n, u), photo=photo.reshape(n, u), axis_hit=hit.reshape(n, u),
        incidence_deg=inc.reshape(n, u), distance_m=dist.reshape(n, u),
        moved_m=np.linalg.norm(pos - pos0, axis=1).reshape(n, u), clearance_limited=clear_lim.reshape(n, u),
        separation_limited=sep_lim.reshape(n, u),
        patch_distance_m=np.where(final.sees, np.linalg.norm(np.nan_to_num(final.target_m) - pos, axis=1),
                                  np.nan).reshape(n, u), parallel=par,
        range_m=range_m, distance_target_m=d, max_distance_factor=params.max_distance_factor,
    )


def _separate(new: np.ndarray, old: np.ndarray, u: int, min_m: np.ndarray) -> np.ndarray:
    """Cameras ((n*u, 3), viewpoint-major) that must keep ``old``: repeatedly, both
    cameras of every pair of a viewpoint closer than the larger of their ``min_m`` ((n*u,) float)."""
    keep_old = np.zeros(len(new), dtype=bool)
    moved = np.abs(new - old).sum(axis=1) > 0
    for _ in range(u * u):
        p = np.where(keep_old[:, None], old, new)
        bad = _crowded(p, u, min_m) & ~keep_old & moved
        if not bad.any():
            break
        keep_old |= bad
    return keep_old


def _turn_towards(axis: np.ndarray, target: np.ndarray, max_deg: float) -> np.ndarray:
    """Unit vectors (k, 3): ``axis`` turned towards ``target`` by at most ``max_deg``."""
    cos = np.clip(np.einsum("ki,ki->k", axis, target), -1.0, 1.0)
    ang = np.arccos(cos)
    step = np.minimum(ang, math.radians(max_deg))
    s = np.sin(ang)
    ok = s > 1e-9
    a = np.where(ok, np.sin(ang - step) / np.where(ok, s, 1.0), 1.0)
    b = np.where(ok, np.sin(step) / np.where(ok, s, 1.0), 0.0)
    out = a[:, None] * axis + b[:, None] * target
    out = np.where((~ok & (cos > 0))[:, None], target, out)  # already aligned
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _in_slot_box(q: np.ndarray, slot: np.ndarray, frame: np.ndarray, half_w: float, half_h: float) -> np.ndarray:
    """Points ``q`` (k, 3) brought within +-half_w across (the frame's left) and +-half_h
    up (its up) of their ``slot`` (k, 3), in the slot plane of ``frame`` (k, 3, 3); the
    component along the frame's look is kept."""
    off = q - slot
    a = np.clip(np.einsum("ki,ki->k", off, frame[:, :, 1]), -half_w, half_w)
    b = np.clip(np.einsum("ki,ki->k", off, frame[:, :, 2]), -half_h, half_h)
    c = np.einsum("ki,ki->k", off, frame[:, :, 0])
    return slot + c[:, None] * frame[:, :, 0] + a[:, None] * frame[:, :, 1] + b[:, None] * frame[:, :, 2]


def _moved(pos: np.ndarray, act: np.ndarray, delta: np.ndarray, slot: np.ndarray, d: float, limits: AimLimits,
           distance_m: Callable[[np.ndarray], np.ndarray] | None, floor_z_m: float, u: int,
           min_sep_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cameras ``act`` of ``pos`` ((n*u, 3), viewpoint-major) moved by ``delta`` (k, 3),
    or by the longest of :data:`MOVE_FRACTIONS` of it that keeps the clearance, the floor
    and ``min_sep_m`` ((n*u,) float, each camera's; a pair keeps the larger of its two) to
    every other camera of the viewpoint, never more than d from its ``slot`` (k, 3); returns the positions (k, 3), which moves were shortened or refused
    by the clearance, and which by the separation."""
    p = pos[act]
    todo = np.linalg.norm(delta, axis=1) > 1e-3
    out = p.copy()
    clear_lim = np.zeros(len(p), dtype=bool)
    sep_lim = np.zeros(len(p), dtype=bool)
    done = pos.copy()
    for f in MOVE_FRACTIONS:
        if not todo.any():
            break
        q = p + f * delta
        ok = todo & (q[:, 2] >= floor_z_m) & (np.linalg.norm(q - slot, axis=1) <= d + 1e-9)
        if distance_m is not None and ok.any():
            ok[ok] = np.asarray(distance_m(q[ok]), dtype=np.float64) >= limits.clearance_m
        clear_lim |= todo & ~ok
        trial = done.copy()
        trial[act[ok]] = q[ok]
        crowded = _crowded(trial, u, min_sep_m)[act]
        sep_lim |= ok & crowded
        ok &= ~crowded
        out[ok] = q[ok]
        done[act[ok]] = q[ok]
        todo &= ~ok
    # a camera that moved next to one that could not: both back (none ever closer than min_sep_m)
    back = _separate(done, pos, u, min_sep_m)[act]
    out[back] = p[back]
    sep_lim |= back
    return out, clear_lim & ~sep_lim, sep_lim


def _crowded(p: np.ndarray, u: int, min_m: np.ndarray) -> np.ndarray:
    """(n*u,) bool, cameras of ``p`` ((n*u, 3), viewpoint-major) closer to another of their
    viewpoint than the larger of the two's ``min_m`` ((n*u,) float)."""
    q = p.reshape(-1, u, 3)
    need = np.asarray(min_m, dtype=np.float64).reshape(-1, u)
    dist = np.linalg.norm(q[:, :, None, :] - q[:, None, :, :], axis=3)
    dist[:, np.arange(u), np.arange(u)] = np.inf
    return (dist < np.maximum(need[:, :, None], need[:, None, :])).any(axis=2).reshape(-1)


__all__ = ["AIM_MODES", "GUARD_COVERAGE", "AimLimits", "AimParams", "CameraAim", "aim_cameras", "guard_slides"]
