"""Cleaning meshes and point clouds into a surface the planner can slice and ray-cast.

Meshes: merge duplicate vertices, drop degenerate and duplicate faces, make the winding
consistent within each connected part and orient every part outward (watertight parts
by the sign of their volume; open parts so that most of their area faces away from
their own centroid). Works on several disjoint parts and on open meshes.

Point clouds (PLY without faces, the paper's "sample down and filter noise"): voxel
down-sampling, statistical outlier removal (k nearest neighbours, scikit-learn),
normals from a PCA of the neighbours, oriented away from the centroid of the point's
connected cluster. The planner needs triangles to slice and to ray-cast, so the cleaned
cloud becomes a "splat" mesh: one small square (two triangles) per point, in the plane
of its normal, sized to the voxel. The planner uses it like any other mesh.

All functions are pure: arrays or trimesh objects in, new objects out.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
import trimesh
from scipy.sparse.csgraph import breadth_first_order, connected_components

from planner.errors import ModelError


def face_components(mesh: trimesh.Trimesh) -> np.ndarray:
    """Label of the connected part (through shared edges) of each face: (n_faces,) int."""
    n = len(mesh.faces)
    adj = mesh.face_adjacency
    if len(adj) == 0:
        return np.arange(n)
    g = scipy.sparse.coo_matrix((np.ones(len(adj)), (adj[:, 0], adj[:, 1])), shape=(n, n))
    return connected_components(g, directed=False)[1]


def fix_winding(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Make the winding consistent inside each connected part (BFS over shared edges)."""
    faces = mesh.faces.copy()
    n = len(faces)
    adj = mesh.face_adjacency
    if len(adj) == 0 or mesh.is_winding_consistent:
        return mesh
    edges = mesh.face_adjacency_edges  # (m, 2) vertex ids of the shared edge

    def directed(f_idx):
        f = faces[f_idx]
        e = edges
        # +1 if the face walks the edge e0 -> e1, -1 if e1 -> e0
        fwd = np.zeros(len(f_idx), dtype=int)
        for a, b in ((0, 1), (1, 2), (2, 0)):
            fwd[(f[:, a] == e[:, 0]) & (f[:, b] == e[:, 1])] = 1
            fwd[(f[:, a] == e[:, 1]) & (f[:, b] == e[:, 0])] = -1
        return fwd

    inconsistent = directed(adj[:, 0]) == directed(adj[:, 1])  # same direction: one is flipped
    w = scipy.sparse.coo_matrix(
        (inconsistent.astype(np.int8) + 1, (adj[:, 0], adj[:, 1])), shape=(n, n)
    ).tocsr()
    w = (w + w.T).tocsr()
    # a BFS tree per connected part, then the XOR of "inconsistent" along the tree path
    # to the root by pointer jumping (log depth vectorised steps, no per-face Python loop)
    pred = np.full(n, -1, dtype=np.int64)
    _, labels = connected_components(w, directed=False)
    _, starts = np.unique(labels, return_index=True)
    for start in starts:
        order, p = breadth_first_order(w, int(start), directed=False, return_predecessors=True)
        pred[order[1:]] = p[order[1:]]
    has = pred >= 0
    val = np.zeros(n, dtype=bool)
    val[has] = np.asarray(w[pred[has], np.flatnonzero(has)]).ravel() == 2
    # val[i]: XOR of the flags from i up to anc[i]; roots have anc = self, val = False
    anc = np.where(has, pred, np.arange(n))
    while True:
        val = val ^ val[anc]  # simultaneous update from the old values
        new_anc = anc[anc]
        if np.array_equal(new_anc, anc):
            break
        anc = new_anc
    flip = val
    faces[flip] = faces[flip][:, ::-1]
    return trimesh.Trimesh(mesh.vertices, faces, process=False)


def orient_outward(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Flip each connected part whose faces point inward (see the module docstring)."""
    labels = face_components(mesh)
    tri = mesh.triangles
    normals = mesh.face_normals
    area = mesh.area_faces
    centres = tri.mean(axis=1)
    # signed volume of each part (divergence theorem), valid for closed parts
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    n_parts = labels.max() + 1
    part_vol = np.bincount(labels, vol, n_parts)
    part_area = np.bincount(labels, area, n_parts)
    centroid = np.column_stack(
        [np.bincount(labels, centres[:, k] * area, n_parts) for k in range(3)]
    ) / np.maximum(part_area, 1e-300)[:, None]
    outward = np.einsum("ij,ij->i", normals, centres - centroid[labels]) * area
    part_out = np.bincount(labels, outward, n_parts)
    # closed parts (every edge shared by two faces): trust the volume sign;
    # open parts: the centroid vote
    _, inv, counts = np.unique(mesh.edges_sorted, axis=0, return_inverse=True, return_counts=True)
    boundary = counts[inv.ravel()] != 2
    open_part = np.zeros(n_parts, dtype=bool)
    open_part[labels[mesh.edges_face[boundary]]] = True
    flip_part = np.where(open_part, part_out < 0, part_vol < 0)
    flip = flip_part[labels]
    if not flip.any():
        return mesh
    faces = mesh.faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return trimesh.Trimesh(mesh.vertices, faces, process=False)


def clean_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Merge vertices, drop degenerate/duplicate faces, fix winding and orientation."""
    m = trimesh.Trimesh(mesh.vertices.copy(), mesh.faces.copy(), process=False)
    m.merge_vertices()
    keep = m.nondegenerate_faces(height=1e-8)
    m.update_faces(keep)
    m.update_faces(m.unique_faces())
    area_ok = m.area_faces > 1e-12
    m.update_faces(area_ok)
    m.remove_unreferenced_vertices()
    if len(m.faces) == 0:
        return m
    m = fix_winding(m)
    m = orient_outward(m)
    return m


def voxel_downsample(points: np.ndarray, voxel_m: float, *, return_inverse: bool = False):
    """Average of the points in each cubic voxel: (n, 3) -> (k, 3).

    ``return_inverse``: also return the voxel of each input point ((n,) int into the
    output).
    """
    keys = np.floor((points - points.min(axis=0)) / voxel_m).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    out = np.zeros((len(counts), 3))
    np.add.at(out, inv, points)
    out /= counts[:, None]
    return (out, inv) if return_inverse else out


def remove_outliers(points: np.ndarray, *, k: int = 16, std_ratio: float = 2.0,
                    max_ratio: float = 2.0) -> np.ndarray:
    """Statistical outlier removal: drop points whose mean k-NN distance is far above the rest.

    "Far above" is judged robustly: above ``median + std_ratio * sigma`` with sigma the
    median absolute deviation scaled to a standard deviation (1.4826 MAD), and in any case
    above ``max_ratio`` times the median. (The classic mean + 2 std lets outliers up to
    a metre or so off a scan survive: a few per cent of far outliers inflate the std.
    Edge and corner points of a scan have about 1.4 and 1.7 times the median spacing, so
    ``max_ratio`` 2 keeps them.)

    Returns the boolean mask of the points kept.
    """
    from sklearn.neighbors import NearestNeighbors

    k = min(k, len(points) - 1)
    if k < 1:
        return np.ones(len(points), bool)
    dist, _ = NearestNeighbors(n_neighbors=k + 1).fit(points).kneighbors(points)
    mean = dist[:, 1:].mean(axis=1)
    med = float(np.median(mean))
    sigma = 1.4826 * float(np.median(np.abs(mean - med)))
    return mean <= max(med + std_ratio * sigma, max_ratio * med)


def estimate_normals(points: np.ndarray, *, k: int = 16) -> np.ndarray:
    """Unit normals by PCA of the k nearest neighbours, oriented away from the centroid
    of each point's connected cluster (k-NN graph components).

    points : (n, 3) float. Returns (n, 3) float.
    """
    from sklearn.neighbors import NearestNeighbors

    k = max(3, min(k, len(points) - 1))
    nn = NearestNeighbors(n_neighbors=k + 1).fit(points)
    dist, idx = nn.kneighbors(points)
    nb = points[idx]  # (n, k+1, 3)
    nb = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]  # eigenvector of the smallest eigenvalue
    # clusters: connect neighbours closer than 3x the median spacing
    spacing = np.median(dist[:, 1])
    rows = np.repeat(np.arange(len(points)), k)
    cols = idx[:, 1:].ravel()
    close = dist[:, 1:].ravel() < 3.0 * spacing
    g = scipy.sparse.coo_matrix(
        (np.ones(close.sum()), (rows[close], cols[close])), shape=(len(points),) * 2
    )
    _, labels = connected_components(g, directed=False)
    n_lab = labels.max() + 1
    cnt = np.bincount(labels, minlength=n_lab)
    centroid = np.column_stack(
        [np.bincount(labels, points[:, j], n_lab) for j in range(3)]
    ) / cnt[:, None]
    away = points - centroid[labels]
    # for tall structures "away" is best judged horizontally
    away[:, 2] *= 0.25
    flip = np.einsum("ij,ij->i", normals, away) < 0
    normals[flip] *= -1
    return _smooth_orientation(points, normals, idx[:, 1:])


def _smooth_orientation(points: np.ndarray, normals: np.ndarray, nbr: np.ndarray, *, rounds: int = 10) -> np.ndarray:
    """Flip normals that disagree with most of their neighbours on the same sheet.

    The centroid rule fails where the surface is nearly parallel to the direction to
    the centroid: on the roof of a low, wide building a roof normal tilted by 2 degrees
    of noise near an edge 30 m from the centroid (and 4 m above it) points "towards" it
    and is flipped down. A neighbour counts only if it lies near the point's tangent
    plane (offset along the normal below half the distance), so the two faces of a thin
    wall do not vote for each other. Repeated until nothing changes (at most ``rounds``).

    points, normals : (n, 3) float; nbr : (n, k) int neighbour indices.
    """
    normals = normals.copy()
    rel = points[nbr] - points[:, None, :]  # (n, k, 3)
    dist = np.linalg.norm(rel, axis=2)
    for _ in range(rounds):
        along = np.abs(np.einsum("nkj,nj->nk", rel, normals))
        same_sheet = along < 0.5 * dist
        vote = (np.einsum("nkj,nj->nk", normals[nbr], normals) * same_sheet).sum(axis=1)
        flip = vote < 0
        if not flip.any():
            break
        normals[flip] *= -1
    return normals


def splat_mesh(points: np.ndarray, normals: np.ndarray, size_m: float) -> trimesh.Trimesh:
    """One square of side ``size_m`` per point, in the plane of its normal (two triangles).

    points, normals : (n, 3) float. Returns a mesh of 2n faces whose face normals are the
    point normals.
    """
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    ref = np.where(np.abs(n[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(ref, n)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(n, u)
    half = 0.5 * size_m
    corners = np.stack(
        [points + half * (-u - v), points + half * (u - v), points + half * (u + v), points + half * (-u + v)],
        axis=1,
    ).reshape(-1, 3)
    base = 4 * np.arange(len(points))[:, None]
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]])
    return trimesh.Trimesh(corners, faces, process=False)


def clean_point_cloud(
    points: np.ndarray, *, voxel_m: float | None = None, k: int = 16, std_ratio: float = 2.0,
    min_points: int = 10, return_raw: bool = False,
):
    """Down-sample, filter and estimate normals of a point cloud.

    voxel_m : voxel size; ``None`` picks the largest extent / 300 (the extent between the
        0.5 and 99.5 percentiles, so far outliers do not inflate it).
    min_points : fewer points than this after filtering raise :class:`ModelError` (before
        the normals, whose neighbourhoods need a few points).
    return_raw : also return the raw input points whose voxel survived the outlier
        filter ((r, 3) float): what the structure really is, for clearance
        (:mod:`planner.occupancy`), without the isolated scan noise.

    Returns
    -------
    points : (k, 3) float, normals : (k, 3) float, voxel_m : float used
    (and ``raw`` (r, 3) float with ``return_raw``).
    """
    if voxel_m is None:
        lo, hi = np.percentile(points, [0.5, 99.5], axis=0)
        voxel_m = max(float((hi - lo).max()) / 300.0, 1e-6)
    pts, inv = voxel_downsample(points, voxel_m, return_inverse=True)
    keep = remove_outliers(pts, k=k, std_ratio=std_ratio)
    pts = pts[keep]
    if len(pts) < min_points:
        raise ModelError(f"the point cloud has fewer than {min_points} points after filtering")
    normals = estimate_normals(pts, k=k)
    if return_raw:
        return pts, normals, voxel_m, np.asarray(points, dtype=np.float64)[keep[inv]]
    return pts, normals, voxel_m


def point_spacing_m(points: np.ndarray) -> float:
    """Median distance of each point to its nearest neighbour ((n, 3) float; 0 if n < 2)."""
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) < 2:
        return 0.0
    d, _ = cKDTree(p).query(p, k=2)
    return float(np.median(d[:, 1]))


def vertex_cluster_proxy(mesh: trimesh.Trimesh, cell_m: float) -> trimesh.Trimesh:
    """A simplified copy for ray casting on huge meshes: vertices snapped to a grid of
    ``cell_m`` cells (one vertex per occupied cell, the mean), collapsed faces dropped.
    """
    v = mesh.vertices
    keys = np.floor((v - v.min(axis=0)) / cell_m).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    newv = np.zeros((len(counts), 3))
    np.add.at(newv, inv, v)
    newv /= counts[:, None]
    f = inv[mesh.faces]
    ok = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = np.sort(f[ok], axis=1)
    _, first = np.unique(f, axis=0, return_index=True)
    faces = inv[mesh.faces][ok][np.sort(first)]
    m = trimesh.Trimesh(newv, faces, process=False)
    m.update_faces(m.area_faces > 1e-12)
    m.remove_unreferenced_vertices()
    return m
