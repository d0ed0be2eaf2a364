"""Coverage estimate with occlusion, and the uniform surface samples the planner shares.

The paper claims its viewpoints "cover all surfaces" without measuring it; this
measures it:

1. Sample the surface uniformly by area (``samples`` points, the given
   ``numpy.random.Generator``), each with its face normal.
2. The cameras (:func:`camera_coverage`): each a position and a frame (optical axis,
   image left, image up), with the vertical field of view alpha (along the frame's up
   axis) and the horizontal beta (along its left axis), the angles of eq. 1. The plan's
   are each drone's own camera at each viewpoint where it takes a photo, as flown
   (:class:`planner.aim.CameraAim`: per-drone aim, each along its own axis from its own
   position; or the paper's parallel cameras). :func:`estimate_coverage` places the
   paper's parallel cameras itself: every follower at every viewpoint in the layout
   the mission flies (leader + offset in :func:`planner.formation.formation_frames`:
   turned to the heading of the look vector and tilted with it, so over a roof the
   formation lies flat at d), looking along the leader's look vector. The same
   function measures a flown camera (a photo's position and attitude from a flight
   log), so a flown coverage and the plan's estimate are counted alike.
3. A sample is covered when for some camera it is in front of it, inside both angles,
   at most ``max_range_factor * d`` away, facing the camera (incidence below
   ``max_incidence_deg``) and the segment camera -> sample hits no triangle (ray cast
   against the mesh, or against a vertex-clustered proxy for huge meshes).
4. Fractions are of the sampled area: overall, vertical faces (|n_z| < 0.3), upward
   (n_z >= 0.3) and downward (n_z <= -0.3) faces. Downward faces on the ground (the
   footprint of the structure, within 0.5 m of its lowest point) cannot be seen and are
   left out of every fraction.

The cost is set by the sample and camera counts, not by the face count: only the ray
caster's grid (:class:`planner.raycast.SegmentIndex`) grows with the faces (one sort),
which keeps a 10^6-face mesh fast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from planner.formation import Camera, Formation, formation_frames
from planner.raycast import SegmentIndex
from planner.validation import check_number

#: |n_z| below this: a vertical (wall) surface.
VERTICAL_NZ = 0.3


@dataclass(frozen=True)
class CoverageParams:
    """Settings of the coverage estimate (see the module docstring)."""

    enabled: bool = True
    samples: int = 30000
    max_range_factor: float = 1.5
    max_incidence_deg: float = 80.0
    proxy_max_faces: int = 200000

    def __post_init__(self) -> None:
        check_number("samples", self.samples, lo=100, hi=2_000_000, integer=True)
        check_number("max_range_factor", self.max_range_factor, lo=1, hi=10)
        check_number("max_incidence_deg", self.max_incidence_deg, lo=0, hi=90, lo_open=True)
        check_number("proxy_max_faces", self.proxy_max_faces, lo=1000, integer=True)


def sample_surface(mesh: Any, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Uniform area-weighted samples on a mesh.

    Returns
    -------
    points : (n, 3) float, normals : (n, 3) float, face : (n,) int.
    """
    area = mesh.area_faces
    face = rng.choice(len(area), size=n, p=area / area.sum())
    r = rng.random((n, 2))
    flip = r.sum(axis=1) > 1
    r[flip] = 1 - r[flip]
    tri = mesh.triangles[face]
    pts = tri[:, 0] + r[:, :1] * (tri[:, 1] - tri[:, 0]) + r[:, 1:] * (tri[:, 2] - tri[:, 0])
    return pts, mesh.face_normals[face], face


def _in_view(pts: np.ndarray, nrm: np.ndarray, cams: np.ndarray, forward: np.ndarray, left: np.ndarray,
             up: np.ndarray, cam: np.ndarray, smp: np.ndarray, *, alpha_deg: float, beta_deg: float,
             max_incidence_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Of the (camera ``cam``, sample ``smp``) pairs, those where the sample is in front of
    the camera, inside alpha (about ``up``) x beta (about ``left``) and faces it (ray to
    normal within ``max_incidence_deg``): ``(cam, smp, dist)``, dist the range (p,)."""
    tan_a = math.tan(math.radians(alpha_deg) / 2)
    tan_b = math.tan(math.radians(beta_deg) / 2)
    cos_inc = math.cos(math.radians(max_incidence_deg))
    v = pts[smp] - cams[cam]
    depth = np.einsum("ij,ij->i", v, forward[cam])
    dist = np.linalg.norm(v, axis=1)
    ok = (
        (depth > 1e-3)
        & (np.abs(np.einsum("ij,ij->i", v, left[cam])) <= depth * tan_b)
        & (np.abs(np.einsum("ij,ij->i", v, up[cam])) <= depth * tan_a)
        & (-np.einsum("ij,ij->i", v, nrm[smp]) >= cos_inc * dist)
    )
    return cam[ok], smp[ok], dist[ok]


def seen_samples(
    points: np.ndarray,
    normals: np.ndarray,
    cam_pos: np.ndarray,
    forward: np.ndarray,
    left: np.ndarray,
    up: np.ndarray,
    *,
    alpha_deg: float,
    beta_deg: float,
    max_range_m: float,
    max_incidence_deg: float,
    index: SegmentIndex,
    tolerance_m: float = 0.05,
    skip: np.ndarray | None = None,
    batch: int = 64,
) -> np.ndarray:
    """Which samples (n,) some camera sees: in view (:func:`_in_view`), at most
    ``max_range_m`` away, and the segment camera -> sample crosses no triangle of
    ``index`` (hits closer than ``tolerance_m`` to the sample do not occlude it).

    points, normals : (n, 3) float; cam_pos, forward, left, up : (m, 3) float, one row
    per camera. ``skip`` : (n,) bool, samples not to test (e.g. ground faces).
    Returns (n,) bool.
    """
    pts = np.asarray(points, float).reshape(-1, 3)
    nrm = np.asarray(normals, float).reshape(-1, 3)
    cams = np.asarray(cam_pos, float).reshape(-1, 3)
    f, lf, uu = (np.asarray(a, float).reshape(-1, 3) for a in (forward, left, up))
    covered = np.zeros(len(pts), dtype=bool)
    if not len(cams) or not len(pts):
        return covered
    skip = np.zeros(len(pts), dtype=bool) if skip is None else np.asarray(skip, bool)
    tree = cKDTree(pts)
    for s in range(0, len(cams), batch):
        sl = slice(s, min(s + batch, len(cams)))
        lists = tree.query_ball_point(cams[sl], max_range_m, return_sorted=False)
        lens = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(lists))
        if lens.sum() == 0:
            continue
        cam = np.repeat(np.arange(sl.start, sl.stop), lens)
        smp = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists])
        keep = ~covered[smp] & ~skip[smp]
        cam, smp, dist = _in_view(pts, nrm, cams, f, lf, uu, cam[keep], smp[keep], alpha_deg=alpha_deg,
                                  beta_deg=beta_deg, max_incidence_deg=max_incidence_deg)
        # one unoccluded ray per sample is enough: try the nearest camera first
        order = np.lexsort((dist, smp))
        cam, smp, dist = cam[order], smp[order], dist[order]
        while len(smp):
            first = np.ones(len(smp), dtype=bool)
            first[1:] = smp[1:] != smp[:-1]
            c1, s1, d1 = cam[first], smp[first], dist[first]
            blocked = index.segment_hits(
                cams[c1], pts[s1], t_hi=np.maximum(1.0 - tolerance_m / np.maximum(d1, 1e-9), 1e-6)
            )
            covered[s1[~blocked]] = True
            rest = ~first & ~covered[smp]
            cam, smp, dist = cam[rest], smp[rest], dist[rest]
    return covered


def estimate_coverage(
    mesh: Any,
    leader_m: np.ndarray,
    look: np.ndarray,
    formation: Formation,
    params: CoverageParams,
    *,
    rng: np.random.Generator,
    index: SegmentIndex | None = None,
    tolerance_m: float = 0.05,
    clearance_frac: float | None = None,
) -> dict[str, Any]:
    """Coverage of the paper's parallel cameras: every follower along the leader's look.

    mesh : trimesh.Trimesh in the planning frame. leader_m, look : (n, 3) float.
    formation : the offsets of the cameras and, through its camera, the field of view
        (alpha, beta) and the working distance d. The other arguments and the result are
        :func:`camera_coverage`'s.
    """
    leader_m = np.asarray(leader_m, float).reshape(-1, 3)
    look = np.asarray(look, float).reshape(-1, 3)
    # the flown layout: the mission's frames (tilted with the camera, roofs at the
    # snapped previous heading), every follower's camera along the leader's look
    frames = formation_frames(look, tilt=True).frames
    cams = (leader_m[:, None, :] + np.einsum("nij,kj->nki", frames, formation.offsets_m)).reshape(-1, 3)
    axes = np.repeat(frames, formation.n_uav, axis=0)
    return camera_coverage(mesh, cams, axes, formation.require_camera(), params, rng=rng, index=index,
                           tolerance_m=tolerance_m, clearance_frac=clearance_frac)


def camera_coverage(
    mesh: Any,
    positions_m: np.ndarray,
    frames: np.ndarray,
    camera: Camera,
    params: CoverageParams,
    *,
    rng: np.random.Generator,
    index: SegmentIndex | None = None,
    tolerance_m: float = 0.05,
    clearance_frac: float | None = None,
) -> dict[str, Any]:
    """Fraction of the surface area seen by at least one camera, with occlusion.

    mesh : trimesh.Trimesh in the planning frame.
    positions_m : (k, 3) float, the cameras; frames : (k, 3, 3) float, their frames
        (columns: optical axis, image left, image up; :func:`planner.formation.body_frames`).
    camera : the field of view (alpha, beta) and the working distance d (the range).
    index : ray caster to use (e.g. over a simplified proxy); built from ``mesh`` if None.
    tolerance_m : hits closer than this to the sample do not occlude it (set it to the
        proxy's deviation when ``index`` is a proxy).
    clearance_frac : if given, also report ``reachable``: the fraction of the area whose
        straight-on viewpoint (d along the normal) is outside the structure and at least
        ``clearance_frac * d`` from every other sample; an upper bound of sorts for
        what viewpoints at d with that clearance can see head-on (inner courtyards,
        arcades and ceilings are not reachable).

    Returns a JSON-able dict: ``overall``, ``vertical``, ``upward``, ``downward``
    fractions (None where the model has no such surface), ``samples``, ``cameras``.
    """
    pts, normals, _ = sample_surface(mesh, params.samples, rng)
    zmin = mesh.bounds[0, 2]
    ground = (normals[:, 2] < -0.9) & (pts[:, 2] < zmin + 0.5)
    cams = np.asarray(positions_m, float).reshape(-1, 3)
    axes = np.asarray(frames, float).reshape(-1, 3, 3)
    n_cam = len(cams)
    if n_cam and index is None:
        index = SegmentIndex(mesh.triangles)
    covered = seen_samples(pts, normals, cams, axes[:, :, 0], axes[:, :, 1], axes[:, :, 2],
                           alpha_deg=camera.alpha_deg, beta_deg=camera.beta_deg,
                           max_range_m=params.max_range_factor * camera.distance_m,
                           max_incidence_deg=params.max_incidence_deg, index=index, tolerance_m=tolerance_m,
                           skip=ground)
    valid = ~ground
    nz = normals[:, 2]
    reachable = None
    if clearance_frac is not None:
        if index is None:
            index = SegmentIndex(mesh.triangles)
        d = camera.distance_m
        spacing = math.sqrt(mesh.area / len(pts))
        head_on = pts + d * normals
        gap, _ = cKDTree(pts).query(head_on)
        ok = gap >= clearance_frac * d - spacing
        ok[ok] = ~index.inside(head_on[ok])
        reachable = float(ok[valid].mean()) if valid.any() else None

    def frac(mask):
        m = mask & valid
        return float(covered[m].mean()) if m.any() else None

    return {
        "overall": frac(np.ones(len(pts), bool)),
        "vertical": frac(np.abs(nz) < VERTICAL_NZ),
        "upward": frac(nz >= VERTICAL_NZ),
        "downward": frac(nz <= -VERTICAL_NZ),
        "reachable": reachable,
        "samples": int(valid.sum()),
        "cameras": int(n_cam),
        "max_range_m": params.max_range_factor * camera.distance_m,
    }


# --------------------------------------------------------------------------- exposed surface
#: n_z at or above this (within 25 deg of horizontal, the default roof tilt): an upward
#: face; between :data:`VERTICAL_NZ` and this: a tilted face.
UPWARD_NZ = math.cos(math.radians(25.0))
#: Angles (deg) from the normal of the probe rays of :func:`surface_classes`, and the
#: number of azimuths at each.
PROBE_CONES_DEG = ((0.0, 1), (40.0, 4), (70.0, 4))


def formation_cameras(leader_m: np.ndarray, look: np.ndarray, formation: Formation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every follower's camera at every viewpoint, as :func:`estimate_coverage` places
    them (the mission's tilted frames, each camera along the leader's look).

    Returns ``positions (k, 3)``, ``frames (k, 3, 3)`` (columns: optical axis, image
    left, image up) and ``viewpoint (k,) int`` (the row of ``leader_m`` of each camera).
    """
    leader_m = np.asarray(leader_m, float).reshape(-1, 3)
    look = np.asarray(look, float).reshape(-1, 3)
    if len(leader_m) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0, np.int64)
    frames = formation_frames(look, tilt=True).frames
    cams = (leader_m[:, None, :] + np.einsum("nij,kj->nki", frames, formation.offsets_m)).reshape(-1, 3)
    return cams, np.repeat(frames, formation.n_uav, axis=0), np.repeat(np.arange(len(leader_m)), formation.n_uav)


def visible_pairs(
    points: np.ndarray,
    normals: np.ndarray,
    cams: np.ndarray,
    axes: np.ndarray,
    camera: Any,
    params: CoverageParams,
    *,
    index: SegmentIndex,
    tolerance_m: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Every (camera, sample) pair where the camera sees the sample: the test of
    :func:`estimate_coverage` (in front, inside alpha x beta, within
    ``max_range_factor * d``, facing it, nothing in between), without its early stop.

    points, normals : (n, 3) float; cams : (k, 3) float; axes : (k, 3, 3) float (columns:
    optical axis, left, up). Returns ``(camera (p,) int, sample (p,) int)``.
    """
    pts = np.asarray(points, float).reshape(-1, 3)
    cams = np.asarray(cams, float).reshape(-1, 3)
    if len(pts) == 0 or len(cams) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    tree = cKDTree(pts)
    lists = tree.query_ball_point(cams, params.max_range_factor * camera.distance_m, return_sorted=False)
    lens = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(lists))
    if lens.sum() == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    cam = np.repeat(np.arange(len(cams)), lens)
    smp = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists])
    cam, smp, dist = _in_view(pts, np.asarray(normals, float), cams, axes[:, :, 0], axes[:, :, 1], axes[:, :, 2],
                              cam, smp, alpha_deg=camera.alpha_deg, beta_deg=camera.beta_deg,
                              max_incidence_deg=params.max_incidence_deg)
    if len(cam) == 0:
        return cam, smp
    blocked = index.segment_hits(cams[cam], pts[smp],
                                 t_hi=np.maximum(1.0 - tolerance_m / np.maximum(dist, 1e-9), 1e-6))
    return cam[~blocked], smp[~blocked]


def _probe_dirs(normals: np.ndarray, angle_deg: float, k: int) -> np.ndarray:
    """(n, k, 3) unit directions at ``angle_deg`` from each normal, ``k`` azimuths."""
    n = np.asarray(normals, float)
    if angle_deg == 0.0:
        return n[:, None, :]
    ref = np.where(np.abs(n[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(n, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(n, u)
    a = math.radians(angle_deg)
    phi = 2 * math.pi * np.arange(k) / k
    return (math.cos(a) * n[:, None, :] + math.sin(a) * (np.cos(phi)[None, :, None] * u[:, None, :]
                                                         + np.sin(phi)[None, :, None] * w[:, None, :]))


def surface_classes(
    points: np.ndarray,
    normals: np.ndarray,
    *,
    distance_m: float,
    index: SegmentIndex,
    inside: Any,
    tree: cKDTree,
    clearance_m: float,
    ground: np.ndarray | None = None,
    start_m: float = 1e-3,
) -> dict[str, np.ndarray]:
    """What of the surface a camera can see at all, and what a formation can reach.

    For each sample (points, normals : (n, 3) float), probe rays of length d
    (``distance_m``) leave it along the normal and at 40 and 70 degrees from it (4
    azimuths each, :data:`PROBE_CONES_DEG`); a ray is free when it hits no triangle and
    ends outside the structure (``inside``: e.g. :class:`planner.occupancy.Occupancy`).

    * ``exposed``: some probe is free (the rest is occluded: enclosed courtyards,
      the inside of an arcade's pier, the faces between touching parts);
    * ``facing_down``: n_z <= -0.3 (no camera of the planner looks up: the 3DR Solo's
      gimbal cannot);
    * ``reachable``: exposed, not facing down, and some free probe with a camera at or
      above the sample (looking level or down) ends at least ``clearance_m`` from every
      structure point (``tree``, KD over surface samples): a viewpoint at d fits there;
      ``probe``: (n, 3) float, the first such probe direction (NaN where none);
    * ``valid``: not the underside on the ground (``ground``, left out of every fraction).

    A ray starts ``start_m`` from its sample (hits nearer than that are the sample's own
    surface: a splat mesh's neighbouring squares overlap at an angle).

    Returns a dict of those (n,) bool masks and ``probe``.
    """
    pts = np.asarray(points, float).reshape(-1, 3)
    nrm = np.asarray(normals, float).reshape(-1, 3)
    n = len(pts)
    exposed = np.zeros(n, bool)
    reach = np.zeros(n, bool)
    probe = np.full((n, 3), np.nan)
    start = pts + 1e-3 * nrm
    down = nrm[:, 2] <= -VERTICAL_NZ
    for angle, k in PROBE_CONES_DEG:
        todo = np.flatnonzero(~reach & ~down) if angle > 0 else np.arange(n)
        todo = np.union1d(todo, np.flatnonzero(~exposed))
        if len(todo) == 0:
            break
        dirs = _probe_dirs(nrm[todo], angle, k)  # (m, k, 3)
        m = len(todo)
        v = dirs.reshape(-1, 3)
        a = np.repeat(start[todo], k, axis=0) + start_m * v
        end = a + (distance_m - start_m) * v
        free = ~index.segment_hits(a, end)
        if free.any():
            free[np.flatnonzero(free)] = ~inside.inside(end[free])
        free = free.reshape(m, k)
        exposed[todo] |= free.any(axis=1)
        up_ok = free & (dirs[:, :, 2] >= -1e-6) & ~down[todo][:, None]
        if up_ok.any():
            gap = np.full(m * k, -np.inf)
            flat = np.flatnonzero(up_ok.ravel())
            gap[flat], _ = tree.query(end[flat])
            good = (gap.reshape(m, k) >= clearance_m) & up_ok
            hit = good.any(axis=1) & ~reach[todo]
            if hit.any():
                first = np.argmax(good, axis=1)
                rows = np.flatnonzero(hit)
                probe[todo[rows]] = dirs[rows, first[rows]]
                reach[todo[rows]] = True
    valid = np.ones(n, bool) if ground is None else ~np.asarray(ground, bool)
    return {"valid": valid, "exposed": exposed & valid, "facing_down": down & valid,
            "reachable": reach & exposed & valid, "probe": probe}


def class_fractions(covered: np.ndarray, normals: np.ndarray, classes: dict[str, np.ndarray]) -> dict[str, Any]:
    """The honest coverage figures of ``covered`` ((n,) bool over the samples of
    ``classes``, :func:`surface_classes`): fractions of the *exposed* surface seen,
    overall and for walls (|n_z| < 0.3), tilted faces (0.3 <= n_z < cos 25 deg), upward
    faces (n_z >= cos 25 deg) and faces looking down (n_z <= -0.3), the fraction of the
    *reachable* surface seen, and what is left unseen and why (fractions of the whole
    valid surface): occluded (no free line of sight at d), facing down, too narrow for
    the formation (exposed but no viewpoint at d fits), not covered (reachable)."""
    nz = np.asarray(normals, float)[:, 2]
    valid, exposed, reach, down = classes["valid"], classes["exposed"], classes["reachable"], classes["facing_down"]
    seen = np.asarray(covered, bool) & valid

    def frac(mask):
        return float(seen[mask].mean()) if mask.any() else None

    n_valid = max(int(valid.sum()), 1)
    unseen = valid & ~seen
    return {
        "overall": frac(exposed),
        "walls": frac(exposed & (np.abs(nz) < VERTICAL_NZ)),
        "tilted": frac(exposed & (nz >= VERTICAL_NZ) & (nz < UPWARD_NZ)),
        "upward": frac(exposed & (nz >= UPWARD_NZ)),
        "downward": frac(exposed & (nz <= -VERTICAL_NZ)),
        "of_reachable": frac(reach),
        "of_all": float(seen[valid].mean()) if valid.any() else None,
        "exposed_fraction": float(exposed[valid].mean()) if valid.any() else None,
        "reachable_fraction": float(reach[valid].mean()) if valid.any() else None,
        "unseen": {
            "occluded": float((unseen & ~exposed).sum() / n_valid),
            "facing_down": float((unseen & exposed & down).sum() / n_valid),
            "too_narrow": float((unseen & exposed & ~down & ~reach).sum() / n_valid),
            "not_covered": float((unseen & reach).sum() / n_valid),
        },
        "samples": int(valid.sum()),
    }


@dataclass(frozen=True)
class ExposureSamples:
    """Area-weighted surface samples with their classes (:func:`surface_classes`), made
    once and shared by every coverage figure of a plan (both viewpoint modes, the top-up).

    points, normals : (n, 3) float; classes : :func:`surface_classes`'s dict;
    spacing_m : the mean sample spacing (sqrt(area / n)).
    """

    points: np.ndarray
    normals: np.ndarray
    classes: dict
    spacing_m: float


def exposure_samples(mesh: Any, n: int, rng: np.random.Generator, *, distance_m: float, index: SegmentIndex,
                     inside: Any, clearance_frac: float = 0.9, extra_points: np.ndarray | None = None,
                     tree: cKDTree | None = None, tree_spacing_m: float | None = None,
                     start_m: float | None = None) -> ExposureSamples:
    """``n`` samples of ``mesh`` (``rng``) and their classes: a viewpoint fits where it is
    ``clearance_frac * distance_m`` from every structure point (``tree``: a KD tree over
    dense surface samples, its mean spacing ``tree_spacing_m``, half of which is taken
    off; default: about one sample per square metre, 20,000 to 400,000, plus the
    vertices and ``extra_points``, a point cloud's raw points); the underside on the
    ground (within 0.5 m of the lowest point, facing down) is left out, as by
    :func:`estimate_coverage`. ``start_m``: where the probe rays start (default: 2 % of
    d, and three point spacings for a splat mesh: :func:`surface_classes`)."""
    pts, normals, _ = sample_surface(mesh, n, rng)
    ground = (normals[:, 2] < -0.9) & (pts[:, 2] < mesh.bounds[0, 2] + 0.5)
    spacing = math.sqrt(float(mesh.area) / max(n, 1))
    if tree is None:
        k = int(np.clip(mesh.area, 20000, 400000))
        dense, _, _ = sample_surface(mesh, k, rng)
        cloud = [] if extra_points is None else [np.asarray(extra_points, float).reshape(-1, 3)]
        tree = cKDTree(np.vstack([dense, mesh.vertices] + cloud))
        tree_spacing_m = math.sqrt(float(mesh.area) / k)
    meta = getattr(mesh, "metadata", None) or {}
    start = max(0.02 * distance_m, 3.0 * float(meta.get("cloud_spacing_m", 0.0) or 0.0),
                0.0 if start_m is None else float(start_m))
    classes = surface_classes(pts, normals, distance_m=distance_m, index=index, inside=inside, tree=tree,
                              clearance_m=clearance_frac * distance_m - 0.5 * float(tree_spacing_m or 0.0),
                              ground=ground, start_m=start)
    return ExposureSamples(pts, normals, classes, spacing)


def covered_samples(samples: ExposureSamples, leader_m: np.ndarray, look: np.ndarray, formation: Formation,
                    params: CoverageParams, *, index: SegmentIndex, tolerance_m: float = 0.05,
                    cameras: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(n,) bool: the samples some follower's camera at some viewpoint sees
    (:func:`formation_cameras`, :func:`visible_pairs`). ``cameras``: the cameras as
    flown instead, positions (k, 3) and frames (k, 3, 3) (the per-drone aim's photo
    cameras, :func:`planner.pipeline.aim_stage.photo_cameras`)."""
    if cameras is not None:
        cams, axes = np.asarray(cameras[0], float).reshape(-1, 3), np.asarray(cameras[1], float).reshape(-1, 3, 3)
    else:
        cams, axes, _ = formation_cameras(leader_m, look, formation)
    _, smp = visible_pairs(samples.points, samples.normals, cams, axes, formation.require_camera(), params,
                           index=index, tolerance_m=tolerance_m)
    covered = np.zeros(len(samples.points), bool)
    covered[smp] = True
    return covered


def exposed_coverage(
    mesh: Any,
    leader_m: np.ndarray,
    look: np.ndarray,
    formation: Formation,
    params: CoverageParams,
    *,
    rng: np.random.Generator | None = None,
    inside: Any = None,
    index: SegmentIndex | None = None,
    tolerance_m: float = 0.05,
    clearance_frac: float = 0.9,
    samples: ExposureSamples | None = None,
    cameras: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, Any]:
    """The coverage of the exposed surface (:func:`class_fractions`), the same way for
    any set of viewpoints (the paper's, the default's, the authors' own): the samples
    (``samples``, or ``params.samples`` new ones drawn with ``rng`` and classified with
    ``inside`` and ``clearance_frac``, :func:`exposure_samples`), the formation's cameras
    at each viewpoint (or ``cameras``, the photo cameras as aimed: see
    :func:`covered_samples`), each sample seen by :func:`visible_pairs`."""
    camera = formation.require_camera()
    if index is None:
        index = SegmentIndex(mesh.triangles)
    if samples is None:
        samples = exposure_samples(mesh, params.samples, rng, distance_m=camera.distance_m, index=index,
                                   inside=inside, clearance_frac=clearance_frac)
    covered = covered_samples(samples, leader_m, look, formation, params, index=index, tolerance_m=tolerance_m,
                              cameras=cameras)
    out = class_fractions(covered, samples.normals, samples.classes)
    out["viewpoints"] = int(len(np.asarray(leader_m).reshape(-1, 3)))
    return out
