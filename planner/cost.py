"""Path cost of the paper (eqs. 7-8) and the authors' MATLAB variant.

The specification is the paper's equation (8)::

    F_ij = w1 * ||P_i^xy - P_j^xy|| + w2 * |P_i^z - P_j^z|

and equation (7): ``J`` is the sum of ``F`` over the edges of the path. The path is an
open Hamiltonian path (free ends) unless a launch point closes it (``endpoints: home``).

:func:`matlab_path_cost` reproduces the cost the authors' published MATLAB code
(duynamrcv/aco_3d_ipp, ``CreateModel.m`` and ``TourCost.m``) actually computes; the
magnitudes of the paper's Table I (about 1.2e4 for the Turtle Tower) are of that cost,
not of equation (7). It is only for comparing with Table I.
"""

from __future__ import annotations

import numpy as np

from planner.errors import PlannerError


def _as_points(points_m: np.ndarray) -> np.ndarray:
    p = np.asarray(points_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise PlannerError(f"points must be an (n, 3) array, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise PlannerError("points contain NaN or infinite coordinates")
    return p


def pair_cost(a_m: np.ndarray, b_m: np.ndarray, *, w1: float = 1.0, w2: float = 2.0) -> np.ndarray:
    """Edge cost F (eq. 8) between matching rows of ``a_m`` and ``b_m``.

    Parameters
    ----------
    a_m, b_m : (..., 3) float
        End points in metres (broadcast against each other).

    Returns
    -------
    (...,) float
    """
    d = np.asarray(a_m, dtype=np.float64) - np.asarray(b_m, dtype=np.float64)
    return w1 * np.hypot(d[..., 0], d[..., 1]) + w2 * np.abs(d[..., 2])


def cost_matrix(points_m: np.ndarray, *, w1: float = 1.0, w2: float = 2.0) -> np.ndarray:
    """The matrix F of eq. (8); symmetric, zero diagonal.

    Parameters
    ----------
    points_m : (n, 3) float

    Returns
    -------
    (n, n) float64
    """
    p = _as_points(points_m)
    n = len(p)
    out = np.empty((n, n), dtype=np.float64)
    block = 256  # row blocks keep the temporaries small (2,000 points: 4 MB, not 100 MB)
    for r0 in range(0, n, block):
        q = p[r0 : r0 + block]
        row = out[r0 : r0 + block]
        np.hypot(q[:, None, 0] - p[None, :, 0], q[:, None, 1] - p[None, :, 1], out=row)
        row *= w1
        row += w2 * np.abs(q[:, None, 2] - p[None, :, 2])
    return out


def _check_order(order: np.ndarray, n: int) -> np.ndarray:
    o = np.asarray(order)
    if o.shape != (n,) or not np.array_equal(np.sort(o), np.arange(n)):
        raise PlannerError(f"order must be a permutation of range({n})")
    return o.astype(np.int64)


def path_cost(
    points_m: np.ndarray,
    order: np.ndarray,
    *,
    w1: float = 1.0,
    w2: float = 2.0,
    home_m: np.ndarray | None = None,
) -> float:
    """J (eq. 7) of the path visiting ``points_m`` in ``order``.

    Parameters
    ----------
    points_m : (n, 3) float
    order : (n,) int, a permutation of ``range(n)``
    home_m : (3,) float or None
        If given, the path is home -> order -> home and both home legs are included.
    """
    p = _as_points(points_m)
    o = _check_order(order, len(p))
    q = p[o]
    if home_m is not None:
        h = np.asarray(home_m, dtype=np.float64).reshape(1, 3)
        q = np.vstack([h, q, h])
    if len(q) < 2:
        return 0.0
    return float(pair_cost(q[:-1], q[1:], w1=w1, w2=w2).sum())


def path_cost_from_matrix(cost: np.ndarray, order: np.ndarray) -> float:
    """J of the open path ``order`` given a cost matrix ``cost`` : (n, n) float."""
    o = np.asarray(order, dtype=np.int64)
    if len(o) < 2:
        return 0.0
    return float(cost[o[:-1], o[1:]].sum())


def path_length_m(points_m: np.ndarray, order: np.ndarray, *, home_m: np.ndarray | None = None) -> float:
    """Euclidean 3D length of the path (with both home legs if ``home_m`` is given)."""
    p = _as_points(points_m)
    o = _check_order(order, len(p))
    q = p[o]
    if home_m is not None:
        h = np.asarray(home_m, dtype=np.float64).reshape(1, 3)
        q = np.vstack([h, q, h])
    if len(q) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())


#: Horizontal distance beyond which the authors' MATLAB cost charges 4 |dxy| instead of |dxy|.
MATLAB_FAR_XY_M = 50.0


def matlab_cost_matrix(points_m: np.ndarray) -> np.ndarray:
    """The authors' MATLAB edge cost (``CreateModel.m``), NOT eq. (8).

    ``D_ij = 1.2 |d| + k |dxy| + 2 |dz|`` with ``k = 1`` if ``|dxy| < 50`` m else ``k = 4``
    (``d`` the 3D difference). Weights are fixed in their code.

    Parameters
    ----------
    points_m : (n, 3) float

    Returns
    -------
    (n, n) float64
    """
    p = _as_points(points_m)
    d = p[:, None, :] - p[None, :, :]
    dxy = np.hypot(d[..., 0], d[..., 1])
    k = np.where(dxy < MATLAB_FAR_XY_M, 1.0, 4.0)
    return 1.2 * np.linalg.norm(d, axis=2) + k * dxy + 2.0 * np.abs(d[..., 2])


def matlab_path_cost(points_m: np.ndarray, order: np.ndarray) -> float:
    """The authors' MATLAB path cost (``TourCost.m``) of the open path ``order``.

    Sums :func:`matlab_cost_matrix` over the path's edges and doubles every edge whose
    ends have different z (exact comparison, as their ``~=``). Use only to compare with
    the magnitudes of the paper's Table I.
    """
    p = _as_points(points_m)
    o = _check_order(order, len(p))
    if len(o) < 2:
        return 0.0
    a, b = p[o[:-1]], p[o[1:]]
    d = a - b
    dxy = np.hypot(d[:, 0], d[:, 1])
    k = np.where(dxy < MATLAB_FAR_XY_M, 1.0, 4.0)
    edge = 1.2 * np.linalg.norm(d, axis=1) + k * dxy + 2.0 * np.abs(d[:, 2])
    edge = np.where(a[:, 2] != b[:, 2], 2.0 * edge, edge)
    return float(edge.sum())
