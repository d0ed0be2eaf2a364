"""2-opt, Or-opt, 3-opt and LK-style local search on a closed tour (numba, ``cache=True``).

The open path of the paper (free ends) is searched as a closed tour over ``n + 1`` nodes
where node ``n`` is a dummy at cost 0 from every viewpoint; with a launch point, node
``n`` is the home point with its true costs (a fixed depot). Removing node ``n`` from
the closed tour gives the path. Moves:

- **2-opt** with neighbour lists: for node ``a`` and its successor (or predecessor)
  ``b``, try the neighbours ``c`` of ``a`` nearer than ``b`` (sorted, so the scan stops
  at the first that is not); the shorter side of the tour is reversed.
- **Or-opt**: move a segment of 1 to 3 nodes that starts or ends at ``a`` between two
  adjacent nodes ``x, y`` where ``x`` or ``y`` is a neighbour of one of the segment's
  ends, in either orientation; the shorter side is shifted.
- **Segment exchange** (pure 3-opt, ``use_or3``): swap two adjacent segments of any
  length found from neighbour lists (Or-opt without the length limit); the two shortest
  of the three segments are moved.
- **Lin-Kernighan-style chain** (``lk_depth`` > 0): a sequence of 2-opt moves from one
  node, each choosing the best next edge from the neighbour list, cut back to the best
  closing gain (Johnson & McGeoch's array form of LK; added edges are not removed again).
- **Don't-look bits** as a FIFO queue of active nodes: a node leaves the queue when no
  improving move starts at it; the ends of every changed edge re-enter it.

First improvement; a move is taken when it lowers the tour cost by more than ``eps``.
Memory: ``tour``, ``pos`` and the queue are (N,) arrays; the cost matrix and the
neighbour lists are the caller's.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _reverse(tour, pos, i, j):
    """Reverse the cyclic segment of positions i..j (forward), or its shorter complement."""
    n = tour.shape[0]
    length = (j - i) % n + 1
    if 2 * length > n:
        i, j = (j + 1) % n, (i - 1 + n) % n
        length = n - length
    for s in range(length // 2):
        p = (i + s) % n
        q = (j - s + n) % n
        a = tour[p]
        b = tour[q]
        tour[p] = b
        tour[q] = a
        pos[b] = p
        pos[a] = q


@numba.njit(cache=True, inline="always")
def _push(queue, inq, head_tail, v):
    if not inq[v]:
        n = queue.shape[0]
        queue[head_tail[1] % n] = v
        head_tail[1] += 1
        inq[v] = True


@numba.njit(cache=True)
def _try_2opt(tour, pos, cost, neigh, a, eps, queue, inq, ht):
    n = tour.shape[0]
    k = neigh.shape[1]
    for direction in range(2):
        if direction == 0:
            b = tour[(pos[a] + 1) % n]
        else:
            b = tour[(pos[a] - 1 + n) % n]
        dab = cost[a, b]
        for t in range(k):
            c = neigh[a, t]
            dac = cost[a, c]
            if dac >= dab - eps:
                break
            if direction == 0:
                d = tour[(pos[c] + 1) % n]
            else:
                d = tour[(pos[c] - 1 + n) % n]
            if c == b or d == a:
                continue
            delta = dac + cost[b, d] - dab - cost[c, d]
            if delta < -eps:
                if direction == 0:
                    _reverse(tour, pos, pos[b], pos[c])
                else:
                    _reverse(tour, pos, pos[a], pos[d])
                _push(queue, inq, ht, a)
                _push(queue, inq, ht, b)
                _push(queue, inq, ht, c)
                _push(queue, inq, ht, d)
                return True
    return False


@numba.njit(cache=True)
def _move_segment(tour, pos, i, s, x, f_first, tmp):
    """Move the segment at positions i..i+s-1 between x and succ(x).

    ``f_first``: the segment keeps its orientation (True) or is reversed (False).
    """
    n = tour.shape[0]
    for t in range(s):
        if f_first:
            tmp[t] = tour[(i + t) % n]
        else:
            tmp[t] = tour[(i + s - 1 - t) % n]
    px = pos[x]
    la = (px - (i + s)) % n + 1  # arc from succ(segment end) to x
    lb = n - s - la  # arc from succ(x) to pred(segment start)
    if la <= lb:
        for t in range(la):
            v = tour[(i + s + t) % n]
            q = (i + t) % n
            tour[q] = v
            pos[v] = q
        for t in range(s):
            q = (i + la + t) % n
            tour[q] = tmp[t]
            pos[tmp[t]] = q
    else:
        j0 = (px + 1) % n
        for t in range(lb - 1, -1, -1):
            v = tour[(j0 + t) % n]
            q = (j0 + s + t) % n
            tour[q] = v
            pos[v] = q
        for t in range(s):
            q = (j0 + t) % n
            tour[q] = tmp[t]
            pos[tmp[t]] = q


@numba.njit(cache=True)
def _try_oropt(tour, pos, cost, neigh, a, eps, queue, inq, ht, tmp, max_seg):
    n = tour.shape[0]
    k = neigh.shape[1]
    for s in range(1, max_seg + 1):
        if n < s + 4:
            break
        for side in range(2):
            i = pos[a] if side == 0 else (pos[a] - s + 1 + n) % n
            s1 = tour[i]
            se = tour[(i + s - 1) % n]
            p = tour[(i - 1 + n) % n]
            nx = tour[(i + s) % n]
            gain_rm = cost[p, s1] + cost[se, nx] - cost[p, nx]
            if gain_rm <= eps:
                continue
            for end in range(2):
                e = s1 if end == 0 else se
                for t in range(k):
                    c = neigh[e, t]
                    dec = cost[e, c]
                    if dec >= gain_rm - eps:
                        break
                    # is c inside the segment?
                    if (pos[c] - i) % n < s:
                        continue
                    for side_c in range(2):
                        if side_c == 0:  # insert between c and succ(c): c, e, ..., y
                            x = c
                            y = tour[(pos[c] + 1) % n]
                            if (pos[y] - i) % n < s:
                                continue
                            f = e
                            other = se if end == 0 else s1
                            add = dec + cost[other, y] - cost[x, y]
                        else:  # insert between pred(c) and c: x, ..., e, c
                            x = tour[(pos[c] - 1 + n) % n]
                            y = c
                            if (pos[x] - i) % n < s:
                                continue
                            other = se if end == 0 else s1
                            f = other
                            add = dec + cost[x, other] - cost[x, y]
                        if gain_rm - add > eps:
                            _move_segment(tour, pos, i, s, x, f == s1, tmp)
                            _push(queue, inq, ht, p)
                            _push(queue, inq, ht, nx)
                            _push(queue, inq, ht, s1)
                            _push(queue, inq, ht, se)
                            _push(queue, inq, ht, x)
                            _push(queue, inq, ht, y)
                            return True
    return False


@numba.njit(cache=True)
def _swap_adjacent(tour, pos, buf, s, p, q):
    """Positions s..s+p-1 (X) and s+p..s+p+q-1 (Y), cyclic: X Y -> Y X."""
    n = tour.shape[0]
    for t in range(q):
        buf[t] = tour[(s + p + t) % n]
    for t in range(p):
        buf[q + t] = tour[(s + t) % n]
    for t in range(p + q):
        r = (s + t) % n
        v = buf[t]
        tour[r] = v
        pos[v] = r


@numba.njit(cache=True)
def _segment_exchange(tour, pos, buf, i, l1, l2):
    """The pure 3-opt move A B C -> B A C (cyclic; A starts at position i, lengths l1, l2).

    Swapping any two of the three segments gives the same cyclic tour, so the two
    shortest are swapped.
    """
    n = tour.shape[0]
    l3 = n - l1 - l2
    if l1 + l2 <= l2 + l3 and l1 + l2 <= l3 + l1:
        _swap_adjacent(tour, pos, buf, i, l1, l2)
    elif l2 + l3 <= l3 + l1:
        _swap_adjacent(tour, pos, buf, (i + l1) % n, l2, l3)
    else:
        _swap_adjacent(tour, pos, buf, (i + l1 + l2) % n, l3, l1)


@numba.njit(cache=True)
def _try_or3(tour, pos, cost, neigh, a, eps, queue, inq, ht, buf):
    """Sequential pure 3-opt (segment exchange, no reversal) from node ``a``."""
    n = tour.shape[0]
    k = neigh.shape[1]
    for direction in range(2):
        if direction == 0:
            a2 = tour[(pos[a] + 1) % n]
        else:
            a2 = tour[(pos[a] - 1 + n) % n]
        d1 = cost[a, a2]
        for t in range(k):
            b2 = neigh[a, t]
            g1 = d1 - cost[a, b2]
            if g1 <= eps:
                break
            if direction == 0:
                rb2 = (pos[b2] - pos[a]) % n
                b = tour[(pos[b2] - 1 + n) % n]
            else:
                rb2 = (pos[a] - pos[b2]) % n
                b = tour[(pos[b2] + 1) % n]
            if rb2 < 2:
                continue
            db = cost[b, b2]
            for t2 in range(k):
                c = neigh[a2, t2]
                g2 = g1 + db - cost[a2, c]
                if g2 <= eps:
                    break
                if direction == 0:
                    rc = (pos[c] - pos[a]) % n
                    c2 = tour[(pos[c] + 1) % n]
                else:
                    rc = (pos[a] - pos[c]) % n
                    c2 = tour[(pos[c] - 1 + n) % n]
                if rc < rb2:
                    continue
                gain = g2 + cost[c, c2] - cost[b, c2]
                if gain > eps:
                    l1 = rb2 - 1  # a2 .. b
                    l2 = rc - rb2 + 1  # b2 .. c
                    if direction == 0:
                        _segment_exchange(tour, pos, buf, pos[a2], l1, l2)
                    else:
                        # forward: c .. b2 (l2) then b .. a2 (l1)
                        _segment_exchange(tour, pos, buf, pos[c], l2, l1)
                    _push(queue, inq, ht, a)
                    _push(queue, inq, ht, a2)
                    _push(queue, inq, ht, b)
                    _push(queue, inq, ht, b2)
                    _push(queue, inq, ht, c)
                    _push(queue, inq, ht, c2)
                    return True
    return False


@numba.njit(cache=True, inline="always")
def _lk_step(tour, pos, t1, t2, t3):
    """2-opt move that removes (t1, t2), (t3, t4) and adds (t2, t3), (t4, t1); returns t4.

    t2 is a tour neighbour of t1; t4 is the neighbour of t3 on t2's side.
    """
    n = tour.shape[0]
    if tour[(pos[t1] + 1) % n] == t2:
        t4 = tour[(pos[t3] - 1 + n) % n]
        _reverse(tour, pos, pos[t2], pos[t4])
    else:
        t4 = tour[(pos[t3] + 1) % n]
        _reverse(tour, pos, pos[t4], pos[t2])
    return t4


@numba.njit(cache=True)
def _try_lk(tour, pos, cost, neigh, t1, eps, queue, inq, ht, max_depth, breadth, hist):
    """Lin-Kernighan-style chain of 2-opt moves from ``t1`` (array representation).

    Level 1 tries up to ``breadth`` candidates, deeper levels the best one (largest
    d(t3, t4) - d(t2, t3)); added edges are never removed again. The chain is cut back
    to its best closing gain; nothing changes if no closing gain is positive.
    hist : (max_depth, 3) int64 scratch (t2, t3, t4 of each level).
    """
    n = tour.shape[0]
    k = neigh.shape[1]
    for direction in range(2):
        for first in range(min(breadth, k)):
            if direction == 0:
                t2 = tour[(pos[t1] + 1) % n]
            else:
                t2 = tour[(pos[t1] - 1 + n) % n]
            g = cost[t1, t2]
            depth = 0
            best_gain = eps
            best_depth = 0
            while depth < max_depth:
                fwd = tour[(pos[t1] + 1) % n] == t2
                pick = -1
                pick_t4 = -1
                pick_val = -1e300
                tries = 0
                for t in range(k):
                    t3 = neigh[t2, t]
                    g1 = g - cost[t2, t3]
                    if g1 <= eps:
                        break
                    if t3 == t1:
                        continue
                    if fwd:
                        t4 = tour[(pos[t3] - 1 + n) % n]
                    else:
                        t4 = tour[(pos[t3] + 1) % n]
                    if t4 == t2:
                        continue
                    # never remove an edge added in this chain
                    tabu = False
                    for h in range(depth):
                        a2 = hist[h, 0]
                        a3 = hist[h, 1]
                        if (a2 == t3 and a3 == t4) or (a2 == t4 and a3 == t3):
                            tabu = True
                            break
                    if tabu:
                        continue
                    if depth == 0:
                        if tries == first:
                            pick = t3
                            pick_t4 = t4
                            tries += 1
                            break
                        tries += 1
                        continue
                    val = cost[t3, t4] - cost[t2, t3]
                    if val > pick_val:
                        pick_val = val
                        pick = t3
                        pick_t4 = t4
                if pick < 0:
                    break
                t3 = pick
                g = g - cost[t2, t3] + cost[t3, pick_t4]
                t4 = _lk_step(tour, pos, t1, t2, t3)
                hist[depth, 0] = t2
                hist[depth, 1] = t3
                hist[depth, 2] = t4
                depth += 1
                close = g - cost[t4, t1]
                if close > best_gain:
                    best_gain = close
                    best_depth = depth
                t2 = t4
            # undo the levels beyond the best one
            while depth > best_depth:
                depth -= 1
                _lk_step(tour, pos, t1, hist[depth, 2], hist[depth, 1])
            if best_depth > 0:
                _push(queue, inq, ht, t1)
                for h in range(best_depth):
                    _push(queue, inq, ht, hist[h, 0])
                    _push(queue, inq, ht, hist[h, 1])
                    _push(queue, inq, ht, hist[h, 2])
                return True
            if depth == 0 and first > 0:
                break
    return False


@numba.njit(cache=True)
def local_search(tour, cost, neigh, active, eps, max_seg, use_or3=True, lk_depth=0, lk_breadth=5):
    """Improve the closed ``tour`` in place with 2-opt + Or-opt until no move applies.

    Parameters
    ----------
    tour : (N,) int64, a permutation of range(N), modified in place
    cost : (N, N) float64, symmetric
    neigh : (N, k) int64, each row sorted by increasing cost, without the node itself
    active : (N,) bool, nodes whose don't-look bit starts off (they are searched first)
    eps : float, smallest accepted improvement
    max_seg : int, longest Or-opt segment
    use_or3 : bool, also try the pure 3-opt segment exchange
    lk_depth : int, longest Lin-Kernighan-style chain of 2-opt moves (0: none)
    lk_breadth : int, alternatives tried at the chain's first level

    Returns
    -------
    int, number of improving moves applied
    """
    n = tour.shape[0]
    if n < 5:
        return 0
    pos = np.empty(n, dtype=np.int64)
    for i in range(n):
        pos[tour[i]] = i
    queue = np.empty(n, dtype=np.int64)
    inq = np.zeros(n, dtype=np.bool_)
    ht = np.zeros(2, dtype=np.int64)  # head, tail (monotone counters)
    for i in range(n):
        v = tour[i]
        if active[v]:
            _push(queue, inq, ht, v)
    tmp = np.empty(max(max_seg, 1), dtype=np.int64)
    buf = np.empty(n, dtype=np.int64)
    hist = np.empty((max(lk_depth, 1), 3), dtype=np.int64)
    moves = 0
    while ht[0] < ht[1]:
        a = queue[ht[0] % n]
        ht[0] += 1
        inq[a] = False
        improved = True
        while improved:
            improved = _try_2opt(tour, pos, cost, neigh, a, eps, queue, inq, ht)
            if not improved:
                improved = _try_oropt(tour, pos, cost, neigh, a, eps, queue, inq, ht, tmp, max_seg)
            if not improved and use_or3:
                improved = _try_or3(tour, pos, cost, neigh, a, eps, queue, inq, ht, buf)
            if not improved and lk_depth > 0:
                improved = _try_lk(tour, pos, cost, neigh, a, eps, queue, inq, ht, lk_depth, lk_breadth, hist)
            if improved:
                moves += 1
    return moves


@numba.njit(cache=True)
def tour_cost(tour, cost):
    """Cost of the closed tour."""
    n = tour.shape[0]
    total = 0.0
    for i in range(n):
        total += cost[tour[i], tour[(i + 1) % n]]
    return total


def neighbour_lists(cost: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` cheapest other nodes of each node, sorted by cost.

    cost : (N, N) float -> (N, min(k, N-1)) int64. Works row block by row block so that
    no second (N, N) array is held at once.
    """
    n = len(cost)
    k = min(k, n - 1)
    out = np.empty((n, k), dtype=np.int64)
    block = 256
    for r0 in range(0, n, block):
        rows = np.array(cost[r0 : r0 + block], dtype=np.float64, copy=True)
        idx = np.arange(r0, min(r0 + block, n))
        rows[idx - r0, idx] = np.inf
        part = np.argpartition(rows, k - 1, axis=1)[:, :k] if k < n - 1 else np.argsort(rows, axis=1)[:, :k]
        vals = np.take_along_axis(rows, part, axis=1)
        order = np.argsort(vals, axis=1, kind="stable")
        out[r0 : r0 + len(idx)] = np.take_along_axis(part, order, axis=1)
    return out
