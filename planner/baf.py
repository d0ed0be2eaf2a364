"""Back-and-forth (BAF) baseline of the paper's Table I.

Layer by layer from the bottom; each layer swept once around the structure; the
direction alternates from one layer to the next (counter-clockwise on the bottom layer).
Choices where the paper (and its reference) is vague, documented here:

- **Layers**: the ``layers`` slice ids of the viewpoints when given; otherwise viewpoints
  are grouped by height (a new layer starts where sorted z jumps by more than
  ``z_gap_m``).
- **Blocks**: within a layer, the ``clusters`` ids (DBSCAN, several blocks) when given;
  otherwise the whole layer is one block. Blocks of a layer are visited one after the
  other, nearest next (the block holding the viewpoint cheapest to reach from the current
  end, in F of eq. 11).
- **Sweep**: a block's viewpoints are ordered by angle around the block's centroid (x, y);
  the sweep starts at the viewpoint cheapest to reach from where the path is (the
  previous layer's end, or home), goes once around and ends beside where it started.
- **First viewpoint**: with a home point, the viewpoint of the bottom layer cheapest to
  reach from home; with free ends, the bottom layer's viewpoint of smallest angle.
"""

from __future__ import annotations

import numpy as np

from planner.cost import pair_cost

#: Default height gap that separates two layers when no layer ids are given.
DEFAULT_Z_GAP_M = 1.0


def layers_from_z(z_m: np.ndarray, *, z_gap_m: float = DEFAULT_Z_GAP_M) -> np.ndarray:
    """Layer ids (0 = bottom) by splitting sorted heights at gaps larger than ``z_gap_m``.

    z_m : (n,) float -> (n,) int
    """
    z = np.asarray(z_m, dtype=np.float64)
    if len(z) == 0:
        return np.zeros(0, dtype=np.int64)
    idx = np.argsort(z, kind="stable")
    breaks = np.concatenate([[0], (np.diff(z[idx]) > z_gap_m).astype(np.int64)])
    out = np.empty(len(z), dtype=np.int64)
    out[idx] = np.cumsum(breaks)
    return out


def baf_order(
    points_m: np.ndarray,
    *,
    layers: np.ndarray | None = None,
    clusters: np.ndarray | None = None,
    home_m: np.ndarray | None = None,
    w1: float = 1.0,
    w2: float = 2.0,
) -> np.ndarray:
    """The BAF visiting order.

    Parameters
    ----------
    points_m : (n, 3) float
    layers : (n,) int or None, slice index from the bottom
    clusters : (n,) int or None, block id within a layer
    home_m : (3,) float or None

    Returns
    -------
    (n,) int, a permutation of ``range(n)``
    """
    p = np.asarray(points_m, dtype=np.float64)
    n = len(p)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    lay = layers_from_z(p[:, 2]) if layers is None else np.asarray(layers, dtype=np.int64)
    clu = np.zeros(n, dtype=np.int64) if clusters is None else np.asarray(clusters, dtype=np.int64)
    order: list[int] = []
    cur = None if home_m is None else np.asarray(home_m, dtype=np.float64)
    # order layers by their rank (ids) from the bottom; ties in ids are one layer
    for li, layer_id in enumerate(np.unique(lay)):
        in_layer = np.flatnonzero(lay == layer_id)
        ccw = li % 2 == 0
        remaining = {int(c): in_layer[clu[in_layer] == c] for c in np.unique(clu[in_layer])}
        while remaining:
            # nearest next block and its entry viewpoint
            if cur is None:
                key = min(remaining)
                members = remaining[key]
                c_xy = p[members, :2].mean(axis=0)
                ang = np.arctan2(p[members, 1] - c_xy[1], p[members, 0] - c_xy[0])
                entry = int(members[np.argmin(np.mod(ang, 2 * np.pi))])
            else:
                best = None
                for key_c, members_c in remaining.items():
                    costs = pair_cost(p[members_c], cur, w1=w1, w2=w2)
                    k = int(np.argmin(costs))
                    if best is None or costs[k] < best[0]:
                        best = (float(costs[k]), key_c, int(members_c[k]))
                _, key, entry = best
                members = remaining[key]
            del remaining[key]
            sweep = _sweep(p, members, entry, ccw)
            order.extend(sweep)
            cur = p[sweep[-1]]
    return np.asarray(order, dtype=np.int64)


def _sweep(p: np.ndarray, members: np.ndarray, entry: int, ccw: bool) -> list[int]:
    """Members sorted by angle around their centroid, rotated to start at ``entry``."""
    c_xy = p[members, :2].mean(axis=0)
    ang = np.arctan2(p[members, 1] - c_xy[1], p[members, 0] - c_xy[0])
    idx = members[np.lexsort((p[members, 2], ang))]
    if not ccw:
        idx = idx[::-1]
    start = int(np.flatnonzero(idx == entry)[0])
    return [int(v) for v in np.roll(idx, -start)]
