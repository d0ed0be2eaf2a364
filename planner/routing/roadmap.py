"""The roadmap around the structure: viewpoints plus transit nodes, joined by clear edges.

**Roadmap** (:func:`build_router`): nodes are the viewpoints plus transit nodes, a cubic
lattice (spacing ``transit_spacing_m``, default half the clearance, at least 2 voxels)
kept where the field distance is in ``[required + g/4, required + 5g/4]``: a shell around
the structure that also covers the top, within the field's band of heights
(``DistanceField.z_range_m``: no transit node above the ceiling or below the floor the
drones may use). Edges join each node to its ``neighbours``
nearest nodes when the segment is clear; the weight is the paper's F (eq. 8,
``w1 |dxy| + w2 |dz|``), so J (eq. 7) stays the objective.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse
from scipy.spatial import cKDTree

from planner.cost import pair_cost
from planner.routing.field import (
    DistanceField,
    field_distance,
    segments_clear,
    segments_min_distance,
)


@dataclass(frozen=True)
class Router:
    """A roadmap around the structure.

    field : the distance field. nodes_m : (k, 3) float, the first ``n_fixed`` are the
    viewpoints (in the order given to :func:`build_router`), then the transit nodes.
    graph : (k, k) scipy.sparse CSR, symmetric, edge weight F (eq. 8) of each clear edge.
    pairs : (e, 2) int, every candidate edge (k nearest neighbours); pair_clear : (e,)
        bool, the clear ones (in ``graph``); pair_min_m : (e,) float, the least field
        distance along each blocked one (inf for clear ones; for the relaxed fallback).
    w1, w2 : the weights of F.
    """

    field: DistanceField
    nodes_m: np.ndarray
    n_fixed: int
    graph: Any
    w1: float
    w2: float
    neighbours: int
    pairs: np.ndarray
    pair_min_m: np.ndarray
    pair_clear: np.ndarray



def transit_nodes(field: DistanceField, spacing_m: float) -> np.ndarray:
    """A lattice of transit nodes in a shell at ~required + [g/4, 5g/4] around the structure."""
    lo = field.origin_m
    hi = field.origin_m + (np.array(field.dist_m.shape) - 1) * field.voxel_m
    axes = [np.arange(lo[k] + 0.5 * spacing_m, hi[k], spacing_m) for k in range(3)]
    if any(len(ax) == 0 for ax in axes):
        return np.zeros((0, 3))
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    lo_z, hi_z = field.z_range_m
    g = g[(g[:, 2] >= lo_z) & (g[:, 2] <= hi_z)]
    d = field_distance(field, g)
    req = field.required_m
    keep = (d >= req + 0.25 * spacing_m) & (d <= req + 1.25 * spacing_m)
    return g[keep]


def edges_csr(nodes: np.ndarray, i: np.ndarray, j: np.ndarray, w1: float, w2: float, k: int):
    w = pair_cost(nodes[i], nodes[j], w1=w1, w2=w2)
    w = np.maximum(w, 1e-9)  # explicit zeros would vanish from the sparse matrix
    g = scipy.sparse.coo_matrix((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                                shape=(k, k)).tocsr()
    g.sum_duplicates()
    return g


def _knn_pairs(nodes: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    kk = min(k + 1, len(nodes))
    _, nb = cKDTree(nodes).query(nodes, k=kk)
    nb = np.asarray(nb).reshape(len(nodes), kk)
    i = np.repeat(np.arange(len(nodes)), kk - 1)
    j = nb[:, 1:].ravel()
    ok = j < len(nodes)
    i, j = i[ok], j[ok]
    pairs = np.unique(np.sort(np.column_stack([i, j]), axis=1), axis=0)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    return pairs[:, 0], pairs[:, 1]


def build_router(
    field: DistanceField,
    points_m: np.ndarray,
    *,
    w1: float = 1.0,
    w2: float = 2.0,
    transit_spacing_m: float | None = None,
    neighbours: int = 16,
) -> Router:
    """Roadmap of the viewpoints ``points_m`` ((n, 3) float) plus transit nodes."""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    g = max(0.5 * field.clearance_m, 2.0 * field.voxel_m) if transit_spacing_m is None else float(transit_spacing_m)
    tn = transit_nodes(field, g)
    nodes = np.vstack([p, tn])
    k = len(nodes)
    if k < 2:
        return Router(field, nodes, len(p), scipy.sparse.csr_matrix((k, k)), w1, w2, neighbours,
                      np.zeros((0, 2), np.int64), np.zeros(0), np.zeros(0, bool))
    i, j = _knn_pairs(nodes, neighbours)
    ok = segments_clear(field, nodes[i], nodes[j])
    mins = np.full(len(i), np.inf)  # only the blocked candidates matter (relaxed fallback)
    mins[~ok] = segments_min_distance(field, nodes[i[~ok]], nodes[j[~ok]])
    return Router(field, nodes, len(p), edges_csr(nodes, i[ok], j[ok], w1, w2, k), w1, w2, neighbours,
                  np.column_stack([i, j]), mins, ok)


def node_path(pred: np.ndarray, src: int, dst: int) -> list[int]:
    out = [dst]
    while out[-1] != src:
        nxt = int(pred[out[-1]])
        if nxt < 0:
            return []
        out.append(nxt)
    return out[::-1]

