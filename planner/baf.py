"""Back-and-forth (BAF) baseline of the paper's Table I.

Layer by layer from the bottom; each layer swept once around the structure; the
direction alternates from one layer to the next (counter-clockwise on the bottom layer).
Choices where the paper (and its reference) is vague, documented here:

- **Layers**: the ``layers`` ids of the viewpoints when given, visited in order of their
  median height (the generator numbers roof layers after the slices; they are flown at
  their own height), layers less than ``z_gap_m`` apart in height being one; otherwise viewpoints are grouped by height (a new layer starts
  where sorted z jumps by more than ``z_gap_m``).
- **Blocks**: within a layer, the ``clusters`` ids (DBSCAN, several blocks) when given;
  otherwise the whole layer is one block. Blocks of a layer are visited one after the
  other, nearest next (the block holding the viewpoint cheapest to reach from the current
  end, in F of eq. 8).
- **Sweep**: a block's viewpoints are ordered by angle around the block's centroid (x, y).
  A closed ring is swept in the layer's direction, starting at the viewpoint cheapest to
  reach from where the path is (the previous end, or home), once around, ending beside
  where it started. An open arc (a block whose largest angular gap exceeds twice the
  mean, e.g. one face of a structure) is flown end to end from its nearer end.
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
    z_gap_m: float = DEFAULT_Z_GAP_M,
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
    # layers from the bottom by their median height; layers at the same height (within
    # z_gap_m, e.g. roof pieces the generator numbers separately) are flown as one layer
    # whose blocks are the (layer, cluster) pairs
    ids = np.unique(lay)
    med = np.array([np.median(p[lay == i, 2]) for i in ids])
    level_of_id = dict(zip(ids.tolist(), layers_from_z(med, z_gap_m=z_gap_m).tolist()))
    level = np.array([level_of_id[int(v)] for v in lay], dtype=np.int64)
    block = np.unique(np.column_stack([lay, clu]), axis=0, return_inverse=True)[1].reshape(-1)
    for li in range(int(level.max()) + 1):
        in_layer = np.flatnonzero(level == li)
        if len(in_layer) == 0:
            continue
        ccw = li % 2 == 0
        remaining = {int(c): in_layer[block[in_layer] == c] for c in np.unique(block[in_layer])}
        while remaining:
            # nearest next block (the one holding the viewpoint cheapest to reach)
            if cur is None:
                key = min(remaining)
            else:
                key = min(remaining, key=lambda c: float(pair_cost(p[remaining[c]], cur, w1=w1, w2=w2).min()))
            members = remaining.pop(key)
            sweep = _sweep(p, members, cur, ccw, w1, w2)
            order.extend(sweep)
            cur = p[sweep[-1]]
    return np.asarray(order, dtype=np.int64)


def _sweep(
    p: np.ndarray, members: np.ndarray, cur: np.ndarray | None, ccw: bool, w1: float, w2: float
) -> list[int]:
    """One block's viewpoints in sweep order.

    Sorted by angle around the block's centroid (x, y). A closed ring (no angular gap
    larger than twice the mean) is swept in the layer's direction from the viewpoint
    cheapest to reach from ``cur``; an open arc (a DBSCAN cluster covering one side) is
    cut at its largest gap and flown from the end cheaper to reach from ``cur``.
    """
    m = len(members)
    c_xy = p[members, :2].mean(axis=0)
    ang = np.arctan2(p[members, 1] - c_xy[1], p[members, 0] - c_xy[0])
    srt = np.lexsort((p[members, 2], ang))
    idx = members[srt]
    a_sorted = ang[srt]
    if m >= 3:
        gaps = np.diff(np.concatenate([a_sorted, [a_sorted[0] + 2 * np.pi]]))
        g = int(np.argmax(gaps))
        if gaps[g] > 2.0 * (2 * np.pi / m):  # an arc: cut after the largest gap
            seq = np.roll(idx, -(g + 1))
            if cur is None:
                seq = seq if ccw else seq[::-1]
            elif pair_cost(p[seq[-1]], cur, w1=w1, w2=w2) < pair_cost(p[seq[0]], cur, w1=w1, w2=w2):
                seq = seq[::-1]
            return [int(v) for v in seq]
    if not ccw:
        idx = idx[::-1]
    if cur is None:
        start = int(np.argmin(np.mod(ang[srt] if ccw else ang[srt][::-1], 2 * np.pi)))
    else:
        start = int(np.argmin(pair_cost(p[idx], cur, w1=w1, w2=w2)))
    return [int(v) for v in np.roll(idx, -start)]
