"""Compiled loops of the disc physics (numba): walls per axis, cell buckets, undone overlaps.

With 3-8 agents every numpy call costs more than the arithmetic it does, so the per-step work runs
as plain loops compiled by numba (``cache=True``: compiled once per machine, then loaded from
``__pycache__``). The semantics are documented in :mod:`sb3_mapf.envs.world`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sb3_mapf.envs.constants import CONTACT_CELLS, EPS, KERNEL_STAMP, drop_stale_cache


@njit(cache=True)
def resolve_walls_one(x0, y0, dx, dy, padded, pad, r):
    """Per-axis wall resolution of one square; returns ``(x1, y1, hit)``."""
    hit = False
    x1 = x0 + dx
    if dx != 0.0:
        row_lo = math.floor(y0 - r + EPS) + pad
        row_hi = math.ceil(y0 + r - EPS) - 1 + pad
        if dx > 0.0:
            lead = math.ceil(x1 + r - EPS) - 1
        else:
            lead = math.floor(x1 - r + EPS)
        if padded[row_lo, lead + pad] or padded[row_hi, lead + pad]:
            hit = True
            x1 = lead - r if dx > 0.0 else lead + 1.0 + r
    y1 = y0 + dy
    if dy != 0.0:
        col_lo = math.floor(x1 - r + EPS) + pad
        col_hi = math.ceil(x1 + r - EPS) - 1 + pad
        if dy > 0.0:
            lead = math.ceil(y1 + r - EPS) - 1
        else:
            lead = math.floor(y1 - r + EPS)
        if padded[lead + pad, col_lo] or padded[lead + pad, col_hi]:
            hit = True
            y1 = lead - r if dy > 0.0 else lead + 1.0 + r
    return x1, y1, hit


@njit(cache=True)
def resolve_walls(pos, delta, padded, pad, r, out, hit):
    """:func:`resolve_walls_one` for every row of ``pos``/``delta`` (writes ``out``, ``hit``)."""
    for i in range(pos.shape[0]):
        x1, y1, h = resolve_walls_one(pos[i, 0], pos[i, 1], delta[i, 0], delta[i, 1], padded, pad, r)
        out[i, 0] = x1
        out[i, 1] = y1
        hit[i] = h


@njit(cache=True)
def fill_buckets(pos, width, head, nxt, cell_of):
    """Put every agent in the bucket of the cell holding its centre (an O(N) rebuild).

    ``head[row * width + col]`` is the first agent of a cell (-1: none), ``nxt[i]`` the next agent
    in ``i``'s cell (-1: last); each list runs in increasing agent index. ``cell_of[i]`` is ``i``'s
    cell from the previous fill (-1 before the first), so only those heads need clearing: the
    cost does not grow with the map.
    """
    n = pos.shape[0]
    for i in range(n):
        if cell_of[i] >= 0:
            head[cell_of[i]] = -1
    for i in range(n - 1, -1, -1):
        cell = int(math.floor(pos[i, 1])) * width + int(math.floor(pos[i, 0]))
        cell_of[i] = cell
        nxt[i] = head[cell]
        head[cell] = i


@njit(cache=True)
def gather(i, x, y, reach, pos, head, nxt, width, pairwise, out):
    """Write into ``out`` every other agent whose centre's cell is within ``reach`` cells (both axes)
    of the cell of ``(x, y)`` (with ``pairwise``: every other agent); return how many.

    A superset of the agents any pairwise test within ``reach`` cells can accept, so a caller that
    applies the exact test to each gets the all-pairs answer.
    """
    n = pos.shape[0]
    m = 0
    if pairwise:
        for j in range(n):
            if j != i:
                out[m] = j
                m += 1
        return m
    height = head.shape[0] // width
    c = int(math.floor(x))
    rw = int(math.floor(y))
    for rr in range(max(rw - reach, 0), min(rw + reach + 1, height)):
        for cc in range(max(c - reach, 0), min(c + reach + 1, width)):
            j = head[rr * width + cc]
            while j >= 0:
                if j != i:
                    out[m] = j
                    m += 1
                j = nxt[j]
    return m


@njit(cache=True)
def physics_step(
    pos,
    actions,
    moves,
    padded,
    pad,
    r,
    target_cells,
    tol,
    new,
    vel,
    wall_hit,
    agent_hit,
    on_target,
    head,
    nxt,
    cell_of,
    pairwise,
):
    """Walls per axis, then undo every move that makes two discs overlap (until none do).

    Also writes the displacement ``vel`` and the on-target flags of the new positions. The other
    agents come from cell buckets (:func:`fill_buckets`) of the wall-resolved positions, filled
    into the scratch arrays ``head``, ``nxt``, ``cell_of``. Rounds after the first only test the
    agents sent back in the round before against the agents still moving: a pair of which
    neither moved back keeps the distance it had, and two agents at their start positions never
    overlap. ``pairwise`` tests every pair of the current positions in every round instead
    (cheaper for a few agents; the same result).
    """
    n = pos.shape[0]
    for i in range(n):
        a = actions[i]
        x1, y1, h = resolve_walls_one(pos[i, 0], pos[i, 1], moves[a, 0], moves[a, 1], padded, pad, r)
        new[i, 0] = x1
        new[i, 1] = y1
        wall_hit[i] = h
        agent_hit[i] = False
    limit = 4.0 * r * r - EPS
    if pairwise:
        involved = np.zeros(n, dtype=np.bool_)
        for _ in range(n):
            found = False
            involved[:] = False
            for i in range(n):
                for j in range(i + 1, n):
                    ddx = new[i, 0] - new[j, 0]
                    ddy = new[i, 1] - new[j, 1]
                    if ddx * ddx + ddy * ddy < limit:
                        involved[i] = True
                        involved[j] = True
                        found = True
            if not found:
                break
            for i in range(n):
                if involved[i]:
                    new[i, 0] = pos[i, 0]
                    new[i, 1] = pos[i, 1]
                    agent_hit[i] = True
    else:
        width = padded.shape[1] - 2 * pad
        fill_buckets(new, width, head, nxt, cell_of)  # the buckets hold the wall-resolved positions
        near = np.empty(n, dtype=np.int64)
        back = np.empty(n, dtype=np.int64)  # agents sent back in the last round
        m = 0
        for i in range(n):
            k = gather(i, new[i, 0], new[i, 1], CONTACT_CELLS, new, head, nxt, width, False, near)
            for q in range(k):
                j = near[q]
                ddx = new[i, 0] - new[j, 0]
                ddy = new[i, 1] - new[j, 1]
                if ddx * ddx + ddy * ddy < limit:
                    agent_hit[i] = True
                    back[m] = i
                    m += 1
                    break
        follow = np.empty(n, dtype=np.int64)
        while m > 0:
            for q in range(m):
                i = back[q]
                new[i, 0] = pos[i, 0]
                new[i, 1] = pos[i, 1]
            # Agents still moving (at their bucketed position) that now overlap one sent back.
            m_next = 0
            for q in range(m):
                i = back[q]
                k = gather(i, pos[i, 0], pos[i, 1], CONTACT_CELLS, new, head, nxt, width, False, near)
                for p in range(k):
                    j = near[p]
                    if agent_hit[j]:
                        continue
                    ddx = pos[i, 0] - new[j, 0]
                    ddy = pos[i, 1] - new[j, 1]
                    if ddx * ddx + ddy * ddy < limit:
                        agent_hit[j] = True
                        follow[m_next] = j
                        m_next += 1
            back, follow = follow, back
            m = m_next
    tol2 = tol * tol
    for i in range(n):
        vel[i, 0] = new[i, 0] - pos[i, 0]
        vel[i, 1] = new[i, 1] - pos[i, 1]
        tx = target_cells[i, 0] + 0.5 - new[i, 0]
        ty = target_cells[i, 1] + 0.5 - new[i, 1]
        on_target[i] = tx * tx + ty * ty <= tol2


@njit(cache=True)
def first_bad_action(actions, n_actions):
    """Index of the first action outside ``[0, n_actions)``, or -1."""
    for i in range(actions.shape[0]):
        if actions[i] < 0 or actions[i] >= n_actions:
            return i
    return -1


@njit(cache=True)
def compiled_stamp():
    """The :data:`~sb3_mapf.envs.constants.KERNEL_STAMP` this module's kernels were compiled with."""
    return KERNEL_STAMP


drop_stale_cache(globals(), compiled_stamp)
