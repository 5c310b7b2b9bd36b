"""Compiled loops of the distance fields and per-map tables (numba).

A field stores, per free cell (``cell_index[row, col]``, -1 on blocked cells), the number of
straight and diagonal moves of a shortest path to the target and the expert action there, as
``(straight + 1, diagonal * 16 + action)`` (``(0, 0)`` = unreachable). sqrt 2 is irrational,
so the pair is unique for each path length and the length ``straight + diagonal * sqrt 2`` is
exact up to one float64 rounding, whatever order a search adds the moves in. The neighbour
distances are derived from it and the per-cell move mask (bit ``a`` set: move ``a`` allowed,
bit 0: the cell is free); the expert path follows the stored actions. The fields themselves are
:mod:`sb3_mapf.envs.expert`; the per-map tables :mod:`sb3_mapf.envs.tables`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sb3_mapf.envs.constants import KERNEL_STAMP, OFFSETS, SQRT2, TIE_TOL, drop_stale_cache


@njit(cache=True, inline="always")  # a call per read would cost more than the read
def field_distance(field, k):
    """Path length stored at free-cell index ``k`` of one field (``inf``: unreachable or ``k < 0``)."""
    if k < 0:
        return np.inf
    straight = field[k, 0]
    if straight == 0:
        return np.inf
    return float(straight - 1) + float(field[k, 1] >> 4) * SQRT2


@njit(cache=True, inline="always")  # a call per read would cost more than the read
def neighbour_distance(field, cell_index, mask, rw, c, a):
    """Distance of the cell action ``a`` reaches from ``(rw, c)``; ``inf`` when the move is not allowed."""
    if not (mask[rw, c] >> a) & 1:
        return np.inf
    return field_distance(field, cell_index[rw + OFFSETS[a, 1], c + OFFSETS[a, 0]])


@njit(cache=True, inline="always")  # a call per read would cost more than the read
def expert_move(field, cell_index, mask, rw, c):
    """The grid expert's action from ``(rw, c)``: argmin over moves of step cost + neighbour distance,
    ties (within 1e-9) to the lowest action; 0 on the target and where the target is unreachable."""
    here = field_distance(field, cell_index[rw, c])
    if here == 0.0 or here == np.inf:
        return 0
    # One decode per neighbour (this runs 17 times per agent and step): the eight totals as scalars.
    t1 = neighbour_distance(field, cell_index, mask, rw, c, 1) + 1.0
    t2 = neighbour_distance(field, cell_index, mask, rw, c, 2) + SQRT2
    t3 = neighbour_distance(field, cell_index, mask, rw, c, 3) + 1.0
    t4 = neighbour_distance(field, cell_index, mask, rw, c, 4) + SQRT2
    t5 = neighbour_distance(field, cell_index, mask, rw, c, 5) + 1.0
    t6 = neighbour_distance(field, cell_index, mask, rw, c, 6) + SQRT2
    t7 = neighbour_distance(field, cell_index, mask, rw, c, 7) + 1.0
    t8 = neighbour_distance(field, cell_index, mask, rw, c, 8) + SQRT2
    limit = min(min(min(t1, t2), min(t3, t4)), min(min(t5, t6), min(t7, t8))) + TIE_TOL
    if t1 <= limit:
        return 1
    if t2 <= limit:
        return 2
    if t3 <= limit:
        return 3
    if t4 <= limit:
        return 4
    if t5 <= limit:
        return 5
    if t6 <= limit:
        return 6
    if t7 <= limit:
        return 7
    if t8 <= limit:
        return 8
    return 0


@njit(cache=True, inline="always")  # a call per read would cost more than the read
def stored_move(field, cell_index, rw, c):
    """The expert action stored for ``(rw, c)`` (0 on blocked cells)."""
    k = cell_index[rw, c]
    if k < 0:
        return 0
    return int(field[k, 1] & 15)


@njit(cache=True)
def store_moves(field, cell_index, mask):
    """Write :func:`expert_move` of every free cell into the low 4 bits of its diagonal word.

    :func:`octile_field` writes the same moves during the search; this second pass over a finished
    field is the reference it is tested against."""
    h, w = cell_index.shape
    for rw in range(h):
        for c in range(w):
            k = cell_index[rw, c]
            if k >= 0:
                field[k, 1] = (field[k, 1] >> 4 << 4) | expert_move(field, cell_index, mask, rw, c)


@njit(cache=True)
def field_tables(field, cell_index, mask, dist, action, path):
    """Full ``(H, W)`` distance and action tables and ``(H * W, PATH_HORIZON)`` path table of a field."""
    h, w = cell_index.shape
    for rw in range(h):
        for c in range(w):
            dist[rw, c] = field_distance(field, cell_index[rw, c])
            action[rw, c] = stored_move(field, cell_index, rw, c)
    for rw in range(h):
        for c in range(w):
            pr = rw
            pc = c
            for k in range(path.shape[1]):
                a = action[pr, pc]
                pr += OFFSETS[a, 1]
                pc += OFFSETS[a, 0]
                path[rw * w + c, k] = pr * w + pc


@njit(cache=True)
def field_distance_table(field, cell_index, out):
    """``out`` ``(H, W)`` = the field's distance of every cell (``inf``: blocked or unreachable)."""
    h, w = cell_index.shape
    for rw in range(h):
        for c in range(w):
            out[rw, c] = field_distance(field, cell_index[rw, c])


@njit(cache=True)
def field_distances_at(fields, cell_index, cells, out):
    """``out[i]`` = distance of agent ``i``'s field at its cell ``cells[i] = (col, row)``."""
    for i in range(cells.shape[0]):
        out[i] = field_distance(fields[i], cell_index[cells[i, 1], cells[i, 0]])


@njit(cache=True)
def stored_moves_at(fields, cell_index, cells, out):
    """``out[i]`` = the grid expert's action stored in agent ``i``'s field at its cell ``cells[i]``."""
    for i in range(cells.shape[0]):
        out[i] = stored_move(fields[i], cell_index, cells[i, 1], cells[i, 0])


@njit(cache=True)
def octile_field(mask, cell_index, row, col, out, q1c, q1k, q2c, q2k):
    """Shortest-path move counts and expert moves to ``(row, col)`` for every free cell into ``out``
    ``(F, 2)`` (zeroed): the field layout, what :func:`store_moves` would write included.

    Dijkstra with two FIFO queues, one per edge cost (1 and sqrt 2): cells leave the search in
    non-decreasing distance, so the keys pushed into each queue are non-decreasing and the
    smaller of the two heads is always the global minimum; no heap is needed. Moves are
    symmetric (no corner cutting either way), so distances from the target are distances to it.
    ``q1c``/``q1k`` and ``q2c``/``q2k`` are the queues' cells and keys (workspace, equal lengths):
    a search pushes about one entry per cell, at most four per cell into each queue.

    The expert move (:func:`expert_move`) is decided when a cell leaves the search with its
    distance ``d``: a neighbour still in the search will leave at ``>= d``, so its total (step
    cost + distance) is ``>= d + 1``, beyond the minimum (``<= d``, through the cell that reached
    this one) plus the 1e-9 tie tolerance; the neighbours that decide the argmin have left
    already, with the distances ``expert_move`` decodes (the same ``straight + diagonal * sqrt 2``).

    :return: the largest finite distance (the target's eccentricity), or -1.0 when a queue ran
        out of room (``out`` is then incomplete: search again with longer queues)
    """
    h, w = mask.shape
    n = h * w
    cap = q1c.shape[0]
    step = np.empty(9, dtype=np.int64)
    for a in range(9):
        step[a] = OFFSETS[a, 1] * w + OFFSETS[a, 0]
    dist = np.full(n, np.inf)
    straight = np.empty(n, dtype=np.int32)
    diagonal = np.empty(n, dtype=np.int32)
    done = np.zeros(n, dtype=np.bool_)
    cost = np.empty(9)
    for a in range(9):
        cost[a] = 1.0 if a % 2 == 1 else SQRT2
    total = np.empty(9)
    start = row * w + col
    dist[start] = 0.0
    straight[start] = 0
    diagonal[start] = 0
    q1c[0] = start
    q1k[0] = 0.0
    h1 = 0
    t1 = 1
    h2 = 0
    t2 = 0
    ecc = 0.0
    while h1 < t1 or h2 < t2:
        if h2 == t2 or (h1 < t1 and q1k[h1] <= q2k[h2]):
            flat = q1c[h1]
            key = q1k[h1]
            h1 += 1
        else:
            flat = q2c[h2]
            key = q2k[h2]
            h2 += 1
        if done[flat] or key > dist[flat]:
            continue
        done[flat] = True
        r = flat // w
        c = flat - r * w
        sa = straight[flat]
        sb = diagonal[flat]
        ecc = key
        m = mask[r, c]
        best = np.inf
        for a in range(1, 9):
            total[a] = np.inf
            if not (m >> a) & 1:
                continue
            nxt = flat + step[a]
            if done[nxt]:
                total[a] = dist[nxt] + cost[a]
                best = min(best, total[a])
                continue
            if a % 2 == 1:
                nd = float(sa + 1) + float(sb) * SQRT2
                if nd < dist[nxt]:
                    if t1 == cap:
                        return -1.0
                    dist[nxt] = nd
                    straight[nxt] = sa + 1
                    diagonal[nxt] = sb
                    q1c[t1] = nxt
                    q1k[t1] = nd
                    t1 += 1
            else:
                nd = float(sa) + float(sb + 1) * SQRT2
                if nd < dist[nxt]:
                    if t2 == cap:
                        return -1.0
                    dist[nxt] = nd
                    straight[nxt] = sa
                    diagonal[nxt] = sb + 1
                    q2c[t2] = nxt
                    q2k[t2] = nd
                    t2 += 1
        move = 0
        if key != 0.0:  # the target stays (expert_move: 0 where the distance is 0)
            limit = best + TIE_TOL
            for a in range(1, 9):
                if total[a] <= limit:
                    move = a
                    break
        k = cell_index[r, c]
        out[k, 0] = sa + 1
        out[k, 1] = (sb << 4) | move
    return ecc


@njit(cache=True)
def grid4_field(mask, row, col, unreachable, out, queue):
    """4-connected move counts to ``(row, col)`` from every cell into ``out`` ``(H, W)``.

    Breadth-first search over the straight moves the mask allows (actions 1, 3, 5, 7: free
    destination, on the map), the moves of the grid planners; every move costs 1 and is
    symmetric, so distances from the target are distances to it. Blocked and unreachable cells get
    ``unreachable``. ``queue`` is workspace of at least ``H * W`` entries (each cell is queued
    once).

    :return: the largest finite distance (the target's 4-connected eccentricity)
    """
    h, w = mask.shape
    for r in range(h):
        for c in range(w):
            out[r, c] = unreachable
    out[row, col] = 0
    queue[0] = row * w + col
    head = 0
    tail = 1
    far = 0
    while head < tail:
        flat = queue[head]
        head += 1
        r = flat // w
        c = flat - r * w
        d = out[r, c]
        far = d
        m = mask[r, c]
        for a in range(1, 9, 2):
            if (m >> a) & 1:
                nr = r + OFFSETS[a, 1]
                nc = c + OFFSETS[a, 0]
                if out[nr, nc] == unreachable:
                    out[nr, nc] = d + 1
                    queue[tail] = nr * w + nc
                    tail += 1
    return far


@njit(cache=True)
def ray_runs(mask, cap, out):
    """Free run (cells, at most ``cap``) from each cell along each move 1..8 into ``out`` ``(H, W, 8)``.

    A run step is a move the mask allows (so diagonals follow the no-corner-cutting rule).
    """
    h, w = mask.shape
    for r0 in range(h):
        for c0 in range(w):
            for a in range(1, 9):
                count = 0
                r = r0
                c = c0
                if mask[r0, c0] & 1:
                    while count < cap and (mask[r, c] >> a) & 1:
                        count += 1
                        r += OFFSETS[a, 1]
                        c += OFFSETS[a, 0]
                out[r0, c0, a - 1] = count


# numba bakes module globals into the compiled code, and its on-disk cache is keyed on this
# file alone: after an edit of the layout module the cache would serve kernels built for the


@njit(cache=True)
def compiled_stamp():
    """The :data:`~sb3_mapf.envs.constants.KERNEL_STAMP` this module's kernels were compiled with."""
    return KERNEL_STAMP


drop_stale_cache(globals(), compiled_stamp)
