"""Compiled loops of the ``local-astar`` guide (numba): per agent, a shortest-path search inside its
9x9 window around the cells the visible agents cover, and the first move of the best path. The
semantics are in :mod:`sb3_mapf.envs.guides.local_astar`.

Window cell ``(dc, dr)`` (offsets from the agent's cell, each in ``[-WINDOW_RADIUS, WINDOW_RADIUS]``)
is slot ``(dr + WINDOW_RADIUS) * WINDOW_SIZE + dc + WINDOW_RADIUS`` of the per-window arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sb3_mapf.envs.constants import EPS, KERNEL_STAMP, OFFSETS, SQRT2, TIE_TOL, drop_stale_cache
from sb3_mapf.envs.layout import WINDOW_CELLS, WINDOW_RADIUS, WINDOW_SIZE
from sb3_mapf.envs.physics.kernels import fill_buckets, gather, resolve_walls_one

#: Room in each of the search's two move queues: a cell enters each at most four times.
QUEUE_CAP = 4 * WINDOW_CELLS


@njit(cache=True, inline="always")
def covers(x, y, r, col, row):
    """Whether the disc of radius ``r`` at ``(x, y)`` overlaps cell ``(col, row)`` by more than ``EPS``
    (touching is not overlapping)."""
    gx = max(col - x, x - (col + 1.0), 0.0)
    gy = max(row - y, y - (row + 1.0), 0.0)
    return gx * gx + gy * gy < (r - EPS) * (r - EPS)


@njit(cache=True)
def mark_covered(i, pos, vel, c, rw, r, others, m, covered):
    """``covered[slot]`` = a cell of agent ``i``'s window (cell ``(c, rw)``) that the disc of an agent of
    ``others[:m]`` whose centre's cell lies in the window overlaps, or that such an agent is heading to
    (the cell of its centre plus its last displacement ``vel``, when it moved); the agent's own cell
    never is."""
    covered[:] = False
    for t in range(m):
        j = others[t]
        xj, yj = pos[j, 0], pos[j, 1]
        cj = int(math.floor(xj))
        rj = int(math.floor(yj))
        if abs(cj - c) > WINDOW_RADIUS or abs(rj - rw) > WINDOW_RADIUS:
            continue
        # 2 r < 1: a disc overlaps at most its own cell and the 8 around it
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                wc = cj + dc - c
                wr = rj + dr - rw
                if abs(wc) > WINDOW_RADIUS or abs(wr) > WINDOW_RADIUS or (wc == 0 and wr == 0):
                    continue
                if covers(xj, yj, r, cj + dc, rj + dr):
                    covered[(wr + WINDOW_RADIUS) * WINDOW_SIZE + wc + WINDOW_RADIUS] = True
        # where it is heading (what i sees of its motion): one more step of its last displacement
        if vel[j, 0] != 0.0 or vel[j, 1] != 0.0:
            wc = int(math.floor(xj + vel[j, 0])) - c
            wr = int(math.floor(yj + vel[j, 1])) - rw
            if abs(wc) <= WINDOW_RADIUS and abs(wr) <= WINDOW_RADIUS and not (wc == 0 and wr == 0):
                covered[(wr + WINDOW_RADIUS) * WINDOW_SIZE + wc + WINDOW_RADIUS] = True


@njit(cache=True, inline="always")
def cuts_covered_corner(covered, wc, wr, a):
    """Whether move ``a`` from window cell ``(wc, wr)`` is a diagonal past a covered cell: one of the two
    orthogonal neighbours it passes is covered (the map's rule for walls, :func:`~sb3_mapf.envs.expert.
    allowed_moves`, applied to covered cells). Both lie in the window when the destination does."""
    if a % 2 == 1:
        return False
    kx = (wr + WINDOW_RADIUS) * WINDOW_SIZE + wc + OFFSETS[a, 0] + WINDOW_RADIUS
    ky = (wr + OFFSETS[a, 1] + WINDOW_RADIUS) * WINDOW_SIZE + wc + WINDOW_RADIUS
    return covered[kx] or covered[ky]


@njit(cache=True)
def window_field(
    field, target_col, target_row, cell_index, move_mask, c, rw, covered, straight, diagonal, seeds, q1, q2
):
    """Cost-to-go of every cell of the window of cell ``(c, rw)`` into ``straight``/``diagonal``
    (move counts; ``straight = -1``: no path), through free cells that ``covered`` leaves open.

    The search runs backward from the goals, which is the forward search from each cell at once
    (moves are symmetric): every open border cell of the window, at the static ``field``'s distance,
    and the target cell, at 0, when it lies in the window. Dijkstra with three FIFO queues (the goals
    sorted, then one per move cost, as :func:`~sb3_mapf.envs.field_kernels.octile_field`): cells leave
    in non-decreasing cost, so no heap is needed and a window costs O(cells). Costs are kept as move
    counts (``straight + diagonal * sqrt 2`` is unique per length), so with nothing covered every
    cell's cost is the static field's, bit for bit: a shortest path that leaves the window does so
    through a border cell, and the field is exact there.
    """
    h, w = cell_index.shape
    n_seeds = 0
    for k in range(WINDOW_CELLS):
        straight[k] = -1
        diagonal[k] = 0
        col = c + k % WINDOW_SIZE - WINDOW_RADIUS
        row = rw + k // WINDOW_SIZE - WINDOW_RADIUS
        if covered[k] or col < 0 or row < 0 or col >= w or row >= h or cell_index[row, col] < 0:
            continue
        if col == target_col and row == target_row:
            straight[k] = 0
        elif abs(col - c) == WINDOW_RADIUS or abs(row - rw) == WINDOW_RADIUS:
            f = cell_index[row, col]
            if field[f, 0] == 0:
                continue  # the target is unreachable from there
            straight[k] = field[f, 0] - 1
            diagonal[k] = field[f, 1] >> 4
        else:
            continue
        # insertion sort by cost (at most the border ring and the target), entries (slot, counts)
        key = float(straight[k]) + float(diagonal[k]) * SQRT2
        s = n_seeds
        while s > 0 and seeds[s - 1, 1] + seeds[s - 1, 2] * SQRT2 > key:
            seeds[s] = seeds[s - 1]
            s -= 1
        seeds[s, 0] = k
        seeds[s, 1] = straight[k]
        seeds[s, 2] = diagonal[k]
        n_seeds += 1
    done = np.zeros(WINDOW_CELLS, dtype=np.bool_)
    hs = 0
    h1 = t1 = 0
    h2 = t2 = 0
    while hs < n_seeds or h1 < t1 or h2 < t2:
        # the smallest head of the three queues (each is non-decreasing)
        best = np.inf
        which = -1
        if hs < n_seeds:
            best = seeds[hs, 1] + seeds[hs, 2] * SQRT2
            which = 0
        if h1 < t1:
            k1 = q1[h1, 1] + q1[h1, 2] * SQRT2
            if k1 < best:
                best = k1
                which = 1
        if h2 < t2:
            k2 = q2[h2, 1] + q2[h2, 2] * SQRT2
            if k2 < best:
                best = k2
                which = 2
        if which == 0:
            k = seeds[hs, 0]
            sa = seeds[hs, 1]
            sb = seeds[hs, 2]
            hs += 1
        elif which == 1:
            k = q1[h1, 0]
            sa = q1[h1, 1]
            sb = q1[h1, 2]
            h1 += 1
        else:
            k = q2[h2, 0]
            sa = q2[h2, 1]
            sb = q2[h2, 2]
            h2 += 1
        if done[k] or sa != straight[k] or sb != diagonal[k]:
            continue  # left already, or a stale entry
        done[k] = True
        wc = k % WINDOW_SIZE - WINDOW_RADIUS
        wr = k // WINDOW_SIZE - WINDOW_RADIUS
        m = move_mask[rw + wr, c + wc]
        for a in range(1, 9):
            if not (m >> a) & 1:
                continue
            nc = wc + OFFSETS[a, 0]
            nr = wr + OFFSETS[a, 1]
            if abs(nc) > WINDOW_RADIUS or abs(nr) > WINDOW_RADIUS:
                continue
            v = (nr + WINDOW_RADIUS) * WINDOW_SIZE + nc + WINDOW_RADIUS
            if done[v] or covered[v] or cuts_covered_corner(covered, wc, wr, a):
                continue
            na = sa + 1 if a % 2 == 1 else sa
            nb = sb if a % 2 == 1 else sb + 1
            nd = float(na) + float(nb) * SQRT2
            if straight[v] >= 0 and nd >= float(straight[v]) + float(diagonal[v]) * SQRT2:
                continue
            straight[v] = na
            diagonal[v] = nb
            if a % 2 == 1:
                q1[t1, 0] = v
                q1[t1, 1] = na
                q1[t1, 2] = nb
                t1 += 1
            else:
                q2[t2, 0] = v
                q2[t2, 1] = na
                q2[t2, 2] = nb
                t2 += 1


@njit(cache=True, inline="always")
def window_neighbour(dist, covered, move_mask, c, rw, col, row, a):
    """Window cost of the cell move ``a`` reaches from map cell ``(col, row)`` (window of ``(c, rw)``);
    ``inf`` when the map forbids the move, it cuts a covered corner or the cell is outside the window."""
    if not (move_mask[row, col] >> a) & 1:
        return np.inf
    wc = col + OFFSETS[a, 0] - c
    wr = row + OFFSETS[a, 1] - rw
    if abs(wc) > WINDOW_RADIUS or abs(wr) > WINDOW_RADIUS:
        return np.inf
    if cuts_covered_corner(covered, col - c, row - rw, a):
        return np.inf
    return dist[(wr + WINDOW_RADIUS) * WINDOW_SIZE + wc + WINDOW_RADIUS]


@njit(cache=True)
def window_potential(dist, covered, move_mask, c, rw, x, y):
    """The astar guide's potential ``min_n |p - centre(n)| + cost(n)`` with the window's costs."""
    col = int(math.floor(x))
    row = int(math.floor(y))
    phi = np.inf
    for k in range(9):
        nd = window_neighbour(dist, covered, move_mask, c, rw, col, row, k)
        if nd < np.inf:
            v = math.hypot(x - (col + 0.5 + OFFSETS[k, 0]), y - (row + 0.5 + OFFSETS[k, 1])) + nd
            if v < phi:
                phi = v
    return phi


@njit(cache=True)
def local_actions(
    at,
    pos,
    vel,
    target_cells,
    on_target,
    fields,
    cell_index,
    move_mask,
    moves,
    padded,
    pad,
    r,
    head,
    nxt,
    cell_of,
    pairwise,
    out,
):
    """Local A* action per agent (see :func:`sb3_mapf.envs.guides.local_astar.local_actions`): agent
    ``i`` judged at ``at[i]``, the others seen at ``pos``."""
    n = at.shape[0]
    width = cell_index.shape[1]
    if not pairwise:
        fill_buckets(pos, width, head, nxt, cell_of)
    others = np.empty(n, dtype=np.int64)
    covered = np.zeros(WINDOW_CELLS, dtype=np.bool_)
    straight = np.empty(WINDOW_CELLS, dtype=np.int64)
    diagonal = np.empty(WINDOW_CELLS, dtype=np.int64)
    dist = np.empty(WINDOW_CELLS)
    seeds = np.empty((WINDOW_CELLS, 3), dtype=np.int64)
    q1 = np.empty((QUEUE_CAP, 3), dtype=np.int64)
    q2 = np.empty((QUEUE_CAP, 3), dtype=np.int64)
    centre = WINDOW_RADIUS * WINDOW_SIZE + WINDOW_RADIUS
    for i in range(n):
        if on_target[i]:
            out[i] = 0
            continue
        x, y = at[i, 0], at[i, 1]
        c = int(math.floor(x))
        rw = int(math.floor(y))
        m = gather(i, x, y, WINDOW_RADIUS, pos, head, nxt, width, pairwise, others)
        mark_covered(i, pos, vel, c, rw, r, others, m, covered)
        tc = target_cells[i, 0]
        tr = target_cells[i, 1]
        window_field(
            fields[i], tc, tr, cell_index, move_mask, c, rw, covered, straight, diagonal, seeds, q1, q2
        )
        for k in range(WINDOW_CELLS):
            dist[k] = np.inf if straight[k] < 0 else float(straight[k]) + float(diagonal[k]) * SQRT2
        # The grid move: the astar guide's rule (field_kernels.expert_move) on the window's costs.
        a = 0
        here = dist[centre]
        if here != 0.0 and here != np.inf:
            best = np.inf
            for b in range(1, 9):
                t = window_neighbour(dist, covered, move_mask, c, rw, c, rw, b) + (
                    1.0 if b % 2 == 1 else SQRT2
                )
                if t < best:
                    best = t
            for b in range(1, 9):
                t = window_neighbour(dist, covered, move_mask, c, rw, c, rw, b) + (
                    1.0 if b % 2 == 1 else SQRT2
                )
                if t <= best + TIE_TOL:
                    a = b
                    break
        # The continuous refinement of the astar guide (astar_kernels.expert_actions), with the window's
        # costs and never toward a covered cell.
        _, _, hit = resolve_walls_one(x, y, moves[a, 0], moves[a, 1], padded, pad, r)
        if hit or (c == tc and rw == tr):
            best = np.inf
            best_a = 0
            best_hit = np.inf
            best_hit_a = 0
            phi_here = np.inf
            for b in range(9):
                slot = centre + OFFSETS[b, 1] * WINDOW_SIZE + OFFSETS[b, 0]
                if b > 0 and (covered[slot] or cuts_covered_corner(covered, 0, 0, b)):
                    continue
                x1, y1, hit_b = resolve_walls_one(x, y, moves[b, 0], moves[b, 1], padded, pad, r)
                phi = window_potential(dist, covered, move_mask, c, rw, x1, y1)
                if b == 0:
                    phi_here = phi
                if hit_b:
                    if phi < best_hit - 1e-12:
                        best_hit = phi
                        best_hit_a = b
                elif phi < best - 1e-12:
                    best = phi
                    best_a = b
            if best < phi_here - 1e-12 or best_hit >= phi_here - 1e-12:
                a = best_a
            else:
                a = best_hit_a
        out[i] = a


@njit(cache=True)
def compiled_stamp():
    """The :data:`~sb3_mapf.envs.constants.KERNEL_STAMP` this module's kernels were compiled with."""
    return KERNEL_STAMP


drop_stale_cache(globals(), compiled_stamp)
