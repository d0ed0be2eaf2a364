"""Safety checks of the per-drone paths: clearance, separation, altitude, geofence.

Each check returns a JSON-able dict with its figures and ``"pass"``; the export decides
which failures stop (``MissionParams.fail_on``, raising CheckError) and which are only
reported. Endurance is checked where sorties are split (:mod:`mission.paths.sorties`).

Clearance
    The structure is sampled on its surface (every ``step`` metres on average, plus
    its vertices and, for a point cloud, its raw points) into a KD-tree; every path
    *segment* is sampled every ``step`` metres and each sample's nearest surface sample
    is found. A KD distance overestimates the true one by at most about the surface
    spacing, so around each leg's closest samples (and wherever the KD distance is
    within the margin + spacing) the exact closest point on the triangles is computed
    with ``trimesh.proximity.closest_point`` (the raw points of a cloud are exact
    already). A leg that crosses a face (ray test) or has a sample inside the structure
    (the closed voxel occupancy of :mod:`planner.occupancy`, which needs no watertight
    mesh: a splat mesh's gaps do not hide a leg through a scanned torso) has clearance
    0 and ``cuts_structure``. Legs touching the ground (take-off, landing) are checked
    only above ``min_alt_m`` so that a model with a ground plate does not flag every
    landing.
Separation
    :mod:`mission.paths.separation` (re-exported here): exact on the planned clock,
    under a skew of that clock, and at the points where a drone may wait.
Altitude
    Paths are straight between waypoints, so the waypoints' altitudes above the drone's
    own launch point bound the flight: highest vs ``max_alt_m``; lowest away from
    take-off and landing vs ``min_alt_m``.
Geofence
    An inclusion polygon (the operator's ``geofence_m`` or the convex hull of all paths
    grown by ``geofence_margin_m``); every segment sample must lie inside it.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.path import Path as MplPath
from scipy.spatial import ConvexHull, cKDTree

from mission.paths.separation import check_separation

#: Most surface samples drawn for the clearance KD-tree.
MAX_SURFACE_SAMPLES = 200_000


# --------------------------------------------------------------------------- clearance
class SurfaceIndex:
    """Nearest-surface queries on a mesh (or a point cloud): KD-tree + exact refinement.

    Parameters
    ----------
    mesh : trimesh.Trimesh or trimesh.PointCloud (or anything with ``vertices``); a
        splat mesh made from a point cloud also brings its raw points
        (:func:`planner.occupancy.cloud_points`), which count as structure.
    step_m : float
        Mean spacing of the surface samples.
    rng : numpy.random.Generator
        Source of the surface samples.
    inside_voxel_m : float or None
        Voxel of the inside test (:meth:`inside`); None: ``clip(step_m * 2, 0.5, 2)``.
    """

    def __init__(self, mesh, step_m: float, *, rng: np.random.Generator, inside_voxel_m: float | None = None):
        from planner.occupancy import cloud_points

        self.mesh = mesh
        verts = np.asarray(mesh.vertices, dtype=np.float64)
        faces = getattr(mesh, "faces", None)
        self.has_faces = faces is not None and len(faces) > 0
        self.cloud = cloud_points(mesh) if self.has_faces else None
        self._cloud_tree = cKDTree(self.cloud) if self.cloud is not None and len(self.cloud) else None
        self.inside_voxel_m = float(np.clip(2.0 * step_m, 0.5, 2.0)) if inside_voxel_m is None else float(inside_voxel_m)
        self._occupancy = None
        pts = [verts] + ([self.cloud] if self._cloud_tree is not None else [])
        if self.has_faces:
            import trimesh

            area = float(mesh.area)
            count = int(min(MAX_SURFACE_SAMPLES, max(1000, math.ceil(area / (step_m * step_m)))))
            samples, _ = trimesh.sample.sample_surface(mesh, count, seed=rng)
            pts.append(np.asarray(samples, dtype=np.float64))
            self.spacing_m = math.sqrt(area / count) if count else step_m
        else:
            self.spacing_m = 0.0
        self.points = np.vstack(pts)
        self.tree = cKDTree(self.points)

    def kd_distance(self, q: np.ndarray, *, upper_m: float = np.inf) -> np.ndarray:
        """Distance to the nearest surface sample (an upper bound on the true distance);
        ``inf`` where it is farther than ``upper_m`` (a faster query)."""
        d, _ = self.tree.query(np.asarray(q, dtype=np.float64).reshape(-1, 3), distance_upper_bound=upper_m)
        return d

    def exact(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact distance and closest structure point: to the triangles, or to a cloud's
        raw points where those are nearer (KD result for bare point clouds)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 3)
        if len(q) == 0:
            return np.zeros(0), np.zeros((0, 3))
        if not self.has_faces:
            d, i = self.tree.query(q)
            return d, self.points[i]
        import trimesh

        closest, dist, _ = trimesh.proximity.closest_point(self.mesh, q)
        dist = np.asarray(dist, dtype=np.float64)
        closest = np.asarray(closest, dtype=np.float64)
        if self._cloud_tree is not None:
            dc, ic = self._cloud_tree.query(q)
            nearer = dc < dist
            dist = np.where(nearer, dc, dist)
            closest[nearer] = self.cloud[ic[nearer]]
        return dist, closest

    @property
    def occupancy(self):
        """The closed voxel occupancy of the structure (:func:`planner.occupancy.build_occupancy`),
        built on first use."""
        if self._occupancy is None and self.has_faces:
            from planner.occupancy import build_occupancy

            self._occupancy = build_occupancy(self.mesh, voxel_m=self.inside_voxel_m, max_voxels=16_000_000)
        return self._occupancy

    def inside(self, q: np.ndarray) -> np.ndarray:
        """(k,) bool: points inside the structure (closed occupancy; no watertight mesh needed)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 3)
        occ = self.occupancy
        if occ is None or len(q) == 0:
            return np.zeros(len(q), dtype=bool)
        # below the model's base is the ground, not the structure: the altitude check's
        return occ.inside(q) & (q[:, 2] >= occ.floor_z_m - 0.5 * occ.voxel_m)

    def segment_hits(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(k,) bool: does segment a[i] -> b[i] cross a face of the mesh?"""
        a = np.asarray(a, dtype=np.float64).reshape(-1, 3)
        b = np.asarray(b, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(len(a), dtype=bool)
        if not self.has_faces or len(a) == 0:
            return out
        d = b - a
        length = np.linalg.norm(d, axis=1)
        ok = length > 1e-9
        if not ok.any():
            return out
        idx = np.flatnonzero(ok)
        dirs = d[idx] / length[idx, None]
        locs, ray_idx, _ = self.mesh.ray.intersects_location(a[idx], dirs, multiple_hits=False)
        if len(ray_idx):
            t = np.einsum("ij,ij->i", locs - a[idx][ray_idx], dirs[ray_idx])
            hit = t <= length[idx][ray_idx] + 1e-9
            out[idx[ray_idx[hit]]] = True
        return out


def check_clearance(
    paths_m: np.ndarray,
    kinds: tuple[str, ...],
    index: SurfaceIndex,
    *,
    margin_m: float,
    step_m: float,
    ground_z_m: np.ndarray | None = None,
    min_alt_m: float = 0.0,
    drone_ids: np.ndarray | None = None,
    sortie: int = 1,
) -> dict:
    """Smallest distance from every drone's path segments to the structure.

    Parameters
    ----------
    paths_m : (n_uav, m, 3) float
        Paths; leg j goes from waypoint j to j + 1.
    kinds : (m,) str
        Waypoint kinds (legs ending at 'takeoff' or 'land' touch the ground).
    index : SurfaceIndex
    margin_m : float
        The safety margin: legs closer than this are violations.
    step_m : float
        Sample spacing along the segments.
    ground_z_m : (n_uav,) float or None
        Launch heights; on ground legs only samples ``min_alt_m`` above them count.
    min_alt_m : float
    drone_ids : (n_uav,) int or None
        Ids used in the report (1-based by default).
    sortie : int
        Sortie number for the report.

    Returns
    -------
    dict
        ``min_clearance_m``, ``per_drone_min_m``, ``violations`` (one entry per leg:
        drone, sortie, leg, from/to kinds, distance, closest point, cuts_structure),
        ``margin_m``, ``pass``.
    """
    p = np.asarray(paths_m, dtype=np.float64)
    n_uav, m = p.shape[:2]
    ids = np.arange(1, n_uav + 1) if drone_ids is None else np.asarray(drone_ids)
    a = p[:, :-1].reshape(-1, 3)
    b = p[:, 1:].reshape(-1, 3)
    leg_drone = np.repeat(np.arange(n_uav), m - 1)
    leg_no = np.tile(np.arange(m - 1), n_uav)
    lengths = np.linalg.norm(b - a, axis=1)
    counts = np.maximum(2, np.ceil(lengths / step_m).astype(np.int64) + 1)
    seg_of = np.repeat(np.arange(len(a)), counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    t = (np.arange(len(seg_of)) - starts[seg_of]) / (counts[seg_of] - 1)
    q = a[seg_of] + (b - a)[seg_of] * t[:, None]
    valid = np.ones(len(q), dtype=bool)
    if ground_z_m is not None:
        gz = np.asarray(ground_z_m, dtype=np.float64)
        ground_leg = np.array([kinds[j + 1] in ("takeoff", "land") for j in range(m - 1)])
        on_ground_leg = ground_leg[leg_no[seg_of]]
        low = q[:, 2] < gz[leg_drone[seg_of]] + min_alt_m
        valid &= ~(on_ground_leg & low)
    kd = np.full(len(q), np.inf)
    kd[valid] = index.kd_distance(q[valid])
    # refine: each leg's closest KD sample and its neighbours, plus all samples near the margin
    refine = np.zeros(len(q), dtype=bool)
    order = np.lexsort((kd, seg_of))
    first_of_seg = np.concatenate([[0], np.flatnonzero(np.diff(seg_of[order])) + 1])
    best = order[first_of_seg]
    best = best[np.isfinite(kd[best])]
    for off in (-1, 0, 1):
        j = np.clip(best + off, 0, len(q) - 1)
        same = seg_of[j] == seg_of[best]
        refine[j[same]] = True
    refine |= kd < margin_m + index.spacing_m
    refine &= valid
    exact = kd.copy()
    closest = np.full((len(q), 3), np.nan)
    ridx = np.flatnonzero(refine)
    if len(ridx):
        d, c = index.exact(q[ridx])
        exact[ridx] = np.minimum(d, kd[ridx])
        closest[ridx] = c
    seg_min = np.full(len(a), np.inf)
    np.minimum.at(seg_min, seg_of, exact)
    seg_arg = np.full(len(a), -1)
    # argmin per segment
    o2 = np.lexsort((exact, seg_of))
    f2 = np.concatenate([[0], np.flatnonzero(np.diff(seg_of[o2])) + 1])
    seg_arg[seg_of[o2[f2]]] = o2[f2]
    cuts = index.segment_hits(a, b)
    # a sample inside the structure (robust to holes in the mesh and gaps in a cloud)
    ins = np.zeros(len(q), dtype=bool)
    ins[valid] = index.inside(q[valid])
    if ins.any():
        cuts[np.unique(seg_of[ins])] = True
    if ground_z_m is not None:
        # a ground leg may touch a ground plate on purpose: only its upper part counts
        gl = np.array([kinds[j + 1] in ("takeoff", "land") for j in range(m - 1)])[leg_no]
        cuts &= ~gl
    seg_min = np.where(cuts, 0.0, seg_min)
    violations = []
    for s in np.flatnonzero(seg_min < margin_m):
        i, j = int(leg_drone[s]), int(leg_no[s])
        k = seg_arg[s]
        violations.append(
            {
                "drone": int(ids[i]),
                "sortie": int(sortie),
                "leg": j,
                "from": kinds[j],
                "to": kinds[j + 1],
                "min_distance_m": round(float(seg_min[s]), 3),
                "at": [round(float(v), 3) for v in q[k]] if k >= 0 else None,
                "cuts_structure": bool(cuts[s]),
            }
        )
    per_drone = np.full(n_uav, np.inf)
    np.minimum.at(per_drone, leg_drone, seg_min)
    finite = np.isfinite(seg_min)
    return {
        "margin_m": float(margin_m),
        "min_clearance_m": float(seg_min[finite].min()) if finite.any() else None,
        "per_drone_min_m": {str(int(ids[i])): (float(per_drone[i]) if np.isfinite(per_drone[i]) else None) for i in range(n_uav)},
        "violations": violations,
        "legs_checked": int(len(a)),
        "samples": int(valid.sum()),
        "pass": not violations,
    }


class ObstacleTops:
    """How high a level leg must fly to pass over the structure between two points.

    Parameters
    ----------
    points_m : (k, 3) float
        Points on the structure (surface samples and vertices).
    half_width_m : float
        Half-width of the corridor around a leg's ground track.
    """

    def __init__(self, points_m: np.ndarray, half_width_m: float):
        self.points = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        self.xy_tree = cKDTree(self.points[:, :2])
        self.half_width_m = float(half_width_m)
        self._cache: dict[tuple, float] = {}

    def top_between(self, a_xy: np.ndarray, b_xy: np.ndarray) -> float:
        """Highest structure point within the corridor of the ground track a -> b (-inf if none)."""
        a = np.asarray(a_xy, dtype=np.float64)[:2]
        b = np.asarray(b_xy, dtype=np.float64)[:2]
        key = (round(a[0], 2), round(a[1], 2), round(b[0], 2), round(b[1], 2))
        if key in self._cache:
            return self._cache[key]
        length = float(np.linalg.norm(b - a))
        n = max(2, int(math.ceil(length / max(self.half_width_m, 0.5))) + 1)
        q = a + (b - a) * np.linspace(0.0, 1.0, n)[:, None]
        r = self.half_width_m + length / (n - 1) / 2.0 + 1e-9
        idx = set()
        for hits in self.xy_tree.query_ball_point(q, r):
            idx.update(hits)
        top = -math.inf
        if idx:
            cand = self.points[np.fromiter(idx, dtype=np.int64)]
            d = cand[:, :2] - a
            ab = b - a
            den = float(ab @ ab)
            u = np.clip((d @ ab) / den, 0.0, 1.0) if den > 0 else np.zeros(len(cand))
            dist = np.linalg.norm(cand[:, :2] - (a + u[:, None] * ab), axis=1)
            near = dist <= self.half_width_m
            if near.any():
                top = float(cand[near, 2].max())
        self._cache[key] = top
        return top

    def clear_height(self, a_xy: np.ndarray, b_xy: np.ndarray, margin_m: float) -> np.ndarray:
        """For (n, 2) ground tracks a[i] -> b[i]: the height that clears them all (max top + margin)."""
        a = np.asarray(a_xy, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(b_xy, dtype=np.float64).reshape(-1, 2)
        return max(self.top_between(x, y) for x, y in zip(a, b)) + margin_m


# --------------------------------------------------------------------------- altitude
def check_altitude(
    paths_m: np.ndarray,
    kinds: tuple[str, ...],
    launch_z_m: np.ndarray,
    *,
    max_alt_m: float,
    min_alt_m: float,
    drone_ids: np.ndarray | None = None,
) -> dict:
    """Highest and lowest altitude above each drone's launch point.

    ``paths_m`` : (n_uav, m, 3); ``launch_z_m`` : (n_uav,). The lowest altitude is taken
    over waypoints other than launch, take-off and land. Each waypoint out of range is
    listed with its drone, index, kind ('inspect': a viewpoint; 'transit', 'return':
    the legs to and from it, detours included) and altitude.
    """
    p = np.asarray(paths_m, dtype=np.float64)
    n_uav = p.shape[0]
    ids = np.arange(1, n_uav + 1) if drone_ids is None else np.asarray(drone_ids)
    rel = p[..., 2] - np.asarray(launch_z_m, dtype=np.float64)[:, None]
    hi = float(rel.max())
    airborne = np.array([k not in ("launch", "takeoff", "land") for k in kinds])
    lo = float(rel[:, airborne].min()) if airborne.any() else hi
    too_high = [
        {"drone": int(ids[i]), "waypoint": int(w), "kind": kinds[w], "rel_alt_m": round(float(rel[i, w]), 2)}
        for i, w in zip(*np.nonzero(rel > max_alt_m + 1e-6))
    ]
    too_low = [
        {"drone": int(ids[i]), "waypoint": int(w), "kind": kinds[w], "rel_alt_m": round(float(rel[i, w]), 2)}
        for i, w in zip(*np.nonzero((rel < min_alt_m - 1e-6) & airborne[None, :]))
    ]
    return {
        "max_alt_m": float(max_alt_m),
        "min_alt_m": float(min_alt_m),
        "highest_rel_alt_m": hi,
        "lowest_rel_alt_m": lo,
        "too_high": too_high,
        "too_low": too_low,
        "pass": not too_high and not too_low,
    }


# --------------------------------------------------------------------------- geofence
def fence_polygon(xy_m: np.ndarray, margin_m: float, *, n_arc: int = 16) -> np.ndarray:
    """The convex hull of ``xy_m`` ((k, 2) float) grown by ``margin_m``: (p, 2), CCW.

    Each hull vertex is replaced by a circle of ``n_arc`` points whose polygon contains
    the true disc (radius ``margin / cos(pi / n_arc)``), so the fence keeps at least the
    margin everywhere.
    """
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    r = margin_m / math.cos(math.pi / n_arc) if margin_m > 0 else 0.0
    ang = np.linspace(0, 2 * math.pi, n_arc, endpoint=False)
    circ = np.stack([np.cos(ang), np.sin(ang)], axis=1) * r
    base = xy
    try:
        base = xy[ConvexHull(xy).vertices]
    except Exception:  # degenerate (collinear / single point): the circles make it 2-D
        pass
    grown = (base[:, None, :] + circ[None, :, :]).reshape(-1, 2) if r > 0 else base
    hull = ConvexHull(grown)
    return grown[hull.vertices]


def check_geofence(paths_m: np.ndarray, polygon_xy_m: np.ndarray, *, step_m: float = 1.0) -> dict:
    """Is every path (segments sampled every ``step_m``) inside the inclusion polygon?

    ``paths_m`` : (n_uav, m, 3); ``polygon_xy_m`` : (p, 2). Reports the smallest
    distance from the paths to the fence edge (negative = outside).
    """
    p = np.asarray(paths_m, dtype=np.float64)
    poly = np.asarray(polygon_xy_m, dtype=np.float64)
    a = p[:, :-1].reshape(-1, 3)[:, :2]
    b = p[:, 1:].reshape(-1, 3)[:, :2]
    lengths = np.linalg.norm(b - a, axis=1)
    counts = np.maximum(2, np.ceil(lengths / step_m).astype(np.int64) + 1)
    seg_of = np.repeat(np.arange(len(a)), counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    t = (np.arange(len(seg_of)) - starts[seg_of]) / (counts[seg_of] - 1)
    q = a[seg_of] + (b - a)[seg_of] * t[:, None]
    inside = MplPath(np.vstack([poly, poly[:1]]), closed=True).contains_points(q)
    # distance to the polygon's edges
    e0, e1 = poly, np.roll(poly, -1, axis=0)
    best = np.full(len(q), np.inf)
    for s0, s1 in zip(e0, e1):
        d = s1 - s0
        den = float(d @ d)
        u = np.clip(((q - s0) @ d) / den, 0, 1) if den > 0 else np.zeros(len(q))
        best = np.minimum(best, np.linalg.norm(q - (s0 + u[:, None] * d), axis=1))
    signed = np.where(inside, best, -best)
    return {
        "polygon_points": int(len(poly)),
        "min_inside_distance_m": float(signed.min()) if len(signed) else None,
        "outside_samples": int((~inside).sum()),
        "pass": bool(inside.all()),
    }


__all__ = [
    "MAX_SURFACE_SAMPLES",
    "SurfaceIndex",
    "ObstacleTops",
    "check_clearance",
    "check_separation",
    "check_altitude",
    "fence_polygon",
    "check_geofence",
]
