"""Compiled inner loops of the world (numba).

With 3-8 agents every numpy call costs more than the arithmetic it does, so the per-step
work (physics, expert, observation, reward) runs as plain loops compiled by numba
(``cache=True``: compiled once per machine, then loaded from ``__pycache__``). The
semantics are documented in :mod:`sb3_mapf.envs.world`, :mod:`~sb3_mapf.envs.observation`
and :mod:`~sb3_mapf.envs.rewards`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.core.dispatcher import Dispatcher

from sb3_mapf.envs.actions import ACTION_OFFSETS
from sb3_mapf.envs.layout import (
    COMMANDED_DIRECTION,
    EXPERT,
    LATTICE_AGENTS,
    LATTICE_OBSTACLES,
    LATTICE_TARGET,
    N_NEIGHBOURS,
    NEIGHBOUR_RANGE,
    NEIGHBOUR_STRIDE,
    NEIGHBOURS,
    ON_TARGET,
    PATH_TO_GO,
    POSITION,
    RAY_CAP,
    RAYS,
    TARGET_DISTANCE,
    TARGET_VECTOR,
    VELOCITY,
    WINDOW_CELLS,
    WINDOW_RADIUS,
    WINDOW_SIZE,
)

#: Geometric tolerance (cells): touching is not overlapping.
EPS = 1e-9
SQRT2 = math.sqrt(2.0)
#: Overlapping discs (``2 r < 1``) have centres in the same or adjacent cells.
_CONTACT_CELLS = 1
#: Other agents' centres within ``NEIGHBOUR_RANGE`` on both axes lie within this many cells.
_VISIBLE_CELLS = int(math.floor(NEIGHBOUR_RANGE)) + 1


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
            k = gather(i, new[i, 0], new[i, 1], _CONTACT_CELLS, new, head, nxt, width, False, near)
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
                k = gather(i, pos[i, 0], pos[i, 1], _CONTACT_CELLS, new, head, nxt, width, False, near)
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
def potential_one(i, x, y, fields, cell_index, move_mask, offsets):
    """``min_n |p - centre(n)| + distance(n)`` over the cell of ``p`` and its allowed neighbours."""
    c = int(math.floor(x))
    rw = int(math.floor(y))
    phi = np.inf
    field = fields[i]
    for k in range(9):
        nd = neighbour_distance(field, cell_index, move_mask, rw, c, k)
        if nd < np.inf:
            v = math.hypot(x - (c + 0.5 + offsets[k, 0]), y - (rw + 0.5 + offsets[k, 1])) + nd
            if v < phi:
                phi = v
    return phi


@njit(cache=True)
def expert_actions(
    pos, target_cells, on_target, fields, cell_index, move_mask, offsets, moves, padded, pad, r, out
):
    """Expert action per agent (see ``World.expert_actions`` for the rule)."""
    n = pos.shape[0]
    for i in range(n):
        if on_target[i]:
            out[i] = 0
            continue
        x, y = pos[i, 0], pos[i, 1]
        c = int(math.floor(x))
        rw = int(math.floor(y))
        a = stored_move(fields[i], cell_index, rw, c)
        _, _, hit = resolve_walls_one(x, y, moves[a, 0], moves[a, 1], padded, pad, r)
        if hit or (c == target_cells[i, 0] and rw == target_cells[i, 1]):
            # Prefer moves no wall shortens; a wall-sliding move only if nothing else makes progress.
            best = np.inf
            best_a = 0
            best_hit = np.inf
            best_hit_a = 0
            phi_here = np.inf
            for b in range(9):
                x1, y1, hit_b = resolve_walls_one(x, y, moves[b, 0], moves[b, 1], padded, pad, r)
                phi = potential_one(i, x1, y1, fields, cell_index, move_mask, offsets)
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
def yield_move_safe(i, x1, y1, pos, moving, r, speed, near, m):
    """May agent ``i`` end its step at ``(x1, y1)`` under the yield rule's pairwise margins?

    Only the ``m`` agents of ``near`` are tested: a superset of the ones ``i`` sees.
    """
    x0 = pos[i, 0]
    y0 = pos[i, 1]
    for q in range(m):
        j = near[q]
        dx = pos[j, 0] - x0
        dy = pos[j, 1] - y0
        if abs(dx) >= NEIGHBOUR_RANGE or abs(dy) >= NEIGHBOUR_RANGE:
            continue  # not visible; also too far to reach in one step
        higher = dx > 0.0 or (dx == 0.0 and dy > 0.0)
        if higher:
            margin = 2.0 * r + (speed if moving[j] else 0.0)
        else:
            margin = 2.0 * r + (speed if not moving[i] else 0.0)
        if math.hypot(x1 - pos[j, 0], y1 - pos[j, 1]) < margin + EPS:
            return False
    return True


@njit(cache=True, inline="always")  # once per candidate move: a call would cost more than the loop
def backoff_term(x, y, x1, y1, pos, near, m, backoff, backoff_range):
    """The yield rule's back-off: ``backoff`` x the distance from ``(x1, y1)`` to the nearest agent of
    priority (further right, then further up) within ``backoff_range`` cells of ``(x, y)``; 0 if none."""
    nearest = np.inf
    for q in range(m):
        j = near[q]
        dx = pos[j, 0] - x
        dy = pos[j, 1] - y
        if math.hypot(dx, dy) >= backoff_range:
            continue
        if dx > 0.0 or (dx == 0.0 and dy > 0.0):
            d = math.hypot(x1 - pos[j, 0], y1 - pos[j, 1])
            if d < nearest:
                nearest = d
    return backoff * nearest if nearest < np.inf else 0.0


@njit(cache=True)
def yield_actions(
    pos,
    vel,
    on_target,
    expert,
    fields,
    cell_index,
    move_mask,
    offsets,
    moves,
    padded,
    pad,
    r,
    speed,
    backoff,
    backoff_range,
    head,
    nxt,
    cell_of,
    pairwise,
    out,
):
    """The yield guide per agent (see ``World.yield_actions`` for the rule).

    The other agents come from cell buckets (:func:`fill_buckets` into the scratch arrays
    ``head``, ``nxt``, ``cell_of``), within the visible window and the back-off range;
    ``pairwise``: all of them.
    """
    n = pos.shape[0]
    width = padded.shape[1] - 2 * pad
    height = padded.shape[0] - 2 * pad
    if not pairwise:
        fill_buckets(pos, width, head, nxt, cell_of)
    moving = np.empty(n, dtype=np.bool_)
    for j in range(n):
        moving[j] = vel[j, 0] != 0.0 or vel[j, 1] != 0.0
    # An agent at distance < R has its centre's cell within ceil(R) cells on both axes.
    reach = _VISIBLE_CELLS
    if backoff > 0.0:
        reach = max(reach, int(min(math.ceil(backoff_range), max(width, height))))
    near = np.empty(n, dtype=np.int64)
    for i in range(n):
        x = pos[i, 0]
        y = pos[i, 1]
        a = expert[i]
        if a == 0:
            out[i] = 0
            continue
        m = gather(i, x, y, reach, pos, head, nxt, width, pairwise, near)
        x1, y1, hit = resolve_walls_one(x, y, moves[a, 0], moves[a, 1], padded, pad, r)
        if not hit and yield_move_safe(i, x1, y1, pos, moving, r, speed, near, m):
            out[i] = a
            continue
        # Blocked: the allowed move (or stay) of least potential. An off-target agent also
        # rewards distance from the agents of higher priority near it, so that in a head-on
        # meeting the lower one backs out of the way instead of both waiting for ever.
        back = backoff > 0.0 and not on_target[i]
        best = potential_one(i, x, y, fields, cell_index, move_mask, offsets)
        best_a = 0
        for b in range(1, 9):
            x1, y1, hit = resolve_walls_one(x, y, moves[b, 0], moves[b, 1], padded, pad, r)
            if hit or not yield_move_safe(i, x1, y1, pos, moving, r, speed, near, m):
                continue
            cost = potential_one(i, x1, y1, fields, cell_index, move_mask, offsets)
            if back:
                cost -= backoff_term(x, y, x1, y1, pos, near, m, backoff, backoff_range)
            if cost < best - 1e-12:
                best = cost
                best_a = b
        out[i] = best_a


@njit(cache=True)
def wall_gap_one(x, y, c, rw, windows, r):
    """Gap from the disc at ``(x, y)`` (cell ``c, rw``) to the nearest blocked window cell; inf if none.

    ``windows`` is the grid padded by the window radius: the window of the cell is
    ``windows[rw : rw + 9, c : c + 9]``."""
    fx = x - c
    fy = y - rw
    best = np.inf
    for k in range(WINDOW_CELLS):
        if not windows[rw + k // WINDOW_SIZE, c + k % WINDOW_SIZE]:
            continue
        ox = float(k % WINDOW_SIZE - WINDOW_RADIUS)
        oy = float(k // WINDOW_SIZE - WINDOW_RADIUS)
        gx = max(ox - fx, fx - ox - 1.0, 0.0)
        gy = max(oy - fy, fy - oy - 1.0, 0.0)
        d2 = gx * gx + gy * gy
        if d2 < best:
            best = d2
    if best == np.inf:
        return np.inf
    return math.sqrt(best) - r


@njit(cache=True, inline="always")
def see_one(i, j, x, y, c, rw, pos, r, o, gap, best1, j1, best2, j2):
    """Account for agent ``j`` in agent ``i``'s observation ``o``: the gap, the two nearest visible
    neighbours (ranked by distance, then index: the same in any visiting order) and the lattice's
    agent channel. Returns the updated ``(gap, best1, j1, best2, j2)``."""
    dx = pos[j, 0] - x
    dy = pos[j, 1] - y
    dc = int(math.floor(pos[j, 0])) - c
    dr = int(math.floor(pos[j, 1])) - rw
    if abs(dc) <= WINDOW_RADIUS and abs(dr) <= WINDOW_RADIUS:
        o[LATTICE_AGENTS + (dr + WINDOW_RADIUS) * WINDOW_SIZE + dc + WINDOW_RADIUS] = 1.0
    visible = abs(dx) < NEIGHBOUR_RANGE and abs(dy) < NEIGHBOUR_RANGE
    # Most agents are too far to change anything: tell from the squared distance, with a margin
    # far above rounding, and skip the hypot.
    reach = gap + 2.0 * r
    if visible and best2 > reach:
        reach = best2
    if dx * dx + dy * dy > reach * reach * (1.0 + 1e-9):
        return gap, best1, j1, best2, j2
    d = math.hypot(dx, dy)
    g = d - 2.0 * r
    if g < gap:
        gap = g
    if visible:
        if d < best1 or (d == best1 and j < j1):
            best2, j2 = best1, j1
            best1, j1 = d, j
        elif d < best2 or (d == best2 and j < j2):
            best2, j2 = d, j
    return gap, best1, j1, best2, j2


@njit(cache=True)
def observe(
    pos,
    vel,
    last_action,
    target_cells,
    on_target,
    expert,
    fields,
    cell_index,
    move_mask,
    windows,
    ray_runs,
    directions,
    size,
    diag,
    max_speed,
    r,
    head,
    nxt,
    cell_of,
    pairwise,
    obs,
    min_gap,
):
    """Fill ``obs`` ``(N, OBS_SIZE)`` and ``min_gap`` ``(N,)`` (clearance to nearest disc or wall, cells).

    The other agents come from cell buckets (:func:`fill_buckets` into the scratch arrays
    ``head``, ``nxt``, ``cell_of``) in rings of cells around the agent's, out to the visible
    window and then on until no farther agent can be closer than the gap found (an agent
    ``k + 1`` rings out is more than ``k`` cells away); ``pairwise``: all of them.
    """
    n = pos.shape[0]
    height, width = cell_index.shape[0], cell_index.shape[1]
    if not pairwise:
        fill_buckets(pos, width, head, nxt, cell_of)
    obs[:, :] = 0.0
    for i in range(n):
        x, y = pos[i, 0], pos[i, 1]
        c = int(math.floor(x))
        rw = int(math.floor(y))
        tx = target_cells[i, 0] + 0.5 - x
        ty = target_cells[i, 1] + 0.5 - y
        o = obs[i]
        o[POSITION] = x / size[0]
        o[POSITION + 1] = y / size[1]
        o[VELOCITY] = vel[i, 0] / max_speed
        o[VELOCITY + 1] = vel[i, 1] / max_speed
        o[TARGET_VECTOR] = tx / diag
        o[TARGET_VECTOR + 1] = ty / diag
        o[TARGET_DISTANCE] = math.hypot(tx, ty) / diag
        o[EXPERT + expert[i]] = 1.0
        o[PATH_TO_GO] = field_distance(fields[i], cell_index[rw, c]) / diag
        o[COMMANDED_DIRECTION] = directions[last_action[i], 0]
        o[COMMANDED_DIRECTION + 1] = directions[last_action[i], 1]
        o[ON_TARGET] = 1.0 if on_target[i] else 0.0
        # Rays: edge of the own cell along the direction + free cell run (E, NE, N, NW, W, SW, S, SE).
        fx = x - c
        fy = y - rw
        ex, wx, ny, sy = 1.0 - fx, fx, 1.0 - fy, fy
        edges = (
            ex,
            min(ex, ny) * SQRT2,
            ny,
            min(wx, ny) * SQRT2,
            wx,
            min(wx, sy) * SQRT2,
            sy,
            min(ex, sy) * SQRT2,
        )
        for k in range(8):
            step = SQRT2 if k % 2 == 1 else 1.0
            o[RAYS + k] = min(edges[k] + ray_runs[rw, c, k] * step, RAY_CAP) / RAY_CAP
        # Two nearest visible neighbours, the gap and the lattice's agent channel.
        best1 = np.inf
        best2 = np.inf
        j1 = -1
        j2 = -1
        gap = wall_gap_one(x, y, c, rw, windows, r)
        if pairwise:
            for j in range(n):
                if j != i:
                    gap, best1, j1, best2, j2 = see_one(
                        i, j, x, y, c, rw, pos, r, o, gap, best1, j1, best2, j2
                    )
        else:
            # The visible square first (one pass over its rows), then ring after ring around it.
            k = _VISIBLE_CELLS
            for rr in range(max(rw - k, 0), min(rw + k + 1, height)):
                for cc in range(max(c - k, 0), min(c + k + 1, width)):
                    j = head[rr * width + cc]
                    while j >= 0:
                        if j != i:
                            gap, best1, j1, best2, j2 = see_one(
                                i, j, x, y, c, rw, pos, r, o, gap, best1, j1, best2, j2
                            )
                        j = nxt[j]
            last_ring = max(c, width - 1 - c, rw, height - 1 - rw)
            # Agents k + 1 or more rings out are more than k cells away.
            while k < last_ring and gap > k - 2.0 * r:
                k += 1
                # Ring k: the full top and bottom rows, the two end cells of the rows between.
                for rr in range(max(rw - k, 0), min(rw + k + 1, height)):
                    full = rr == rw - k or rr == rw + k
                    cc = max(c - k, 0) if full else c - k
                    stop = min(c + k, width - 1) if full else c + k
                    while cc <= stop:
                        if 0 <= cc < width:
                            j = head[rr * width + cc]
                            while j >= 0:
                                gap, best1, j1, best2, j2 = see_one(
                                    i, j, x, y, c, rw, pos, r, o, gap, best1, j1, best2, j2
                                )
                                j = nxt[j]
                        cc += 1 if full else 2 * k
        min_gap[i] = gap
        for slot in range(N_NEIGHBOURS):
            j = j1 if slot == 0 else j2
            base = NEIGHBOURS + NEIGHBOUR_STRIDE * slot
            if j < 0:
                o[base] = 1.0
                o[base + 1] = 1.0
            else:
                o[base] = (pos[j, 0] - x) / NEIGHBOUR_RANGE
                o[base + 1] = (pos[j, 1] - y) / NEIGHBOUR_RANGE
                o[base + 2] = (vel[j, 0] - vel[i, 0]) / max_speed
                o[base + 3] = (vel[j, 1] - vel[i, 1]) / max_speed
        # Lattice 0: obstacles.
        for k in range(WINDOW_CELLS):
            o[LATTICE_OBSTACLES + k] = windows[rw + k // WINDOW_SIZE, c + k % WINDOW_SIZE]
        # Lattice 1 (cells of other agents' centres) was filled by see_one.
        # Lattice 2: expert path (0.5), then own target (1.0, projected onto the border).
        pr = rw
        pc = c
        for _ in range(PATH_HORIZON):
            a = stored_move(fields[i], cell_index, pr, pc)
            pr += _OFFSETS[a, 1]
            pc += _OFFSETS[a, 0]
            dr = pr - rw
            dc = pc - c
            if abs(dc) <= WINDOW_RADIUS and abs(dr) <= WINDOW_RADIUS:
                o[LATTICE_TARGET + (dr + WINDOW_RADIUS) * WINDOW_SIZE + dc + WINDOW_RADIUS] = 0.5
        dc = target_cells[i, 0] - c
        dr = target_cells[i, 1] - rw
        reach = max(abs(dc), abs(dr))
        if reach > WINDOW_RADIUS:
            scale = WINDOW_RADIUS / reach
            dc = int(np.rint(dc * scale))
            dr = int(np.rint(dr * scale))
        o[LATTICE_TARGET + (dr + WINDOW_RADIUS) * WINDOW_SIZE + dc + WINDOW_RADIUS] = 1.0


@njit(cache=True)
def account(
    pos,
    vel,
    target_cells,
    wall_hit,
    agent_hit,
    on_target,
    time_now,
    coll_agents,
    coll_walls,
    path_length,
    time_to_target,
    min_gap,
    actions,
    expert_before,
    on_before,
    w,
    cell_size,
    terms,
    total,
):
    """Update the per-agent counters, then the Eq. 19 terms and reward.

    Counters: collisions (agents, walls), path length, time of first arrival. ``terms``
    ``(N, 5)`` = goal, collision, collision_force, dir, stop (weighted, they sum to ``total``);
    ``w`` = (k1, k2, k3, k4, k5, s1, s2). Returns the number of agents on target.
    """
    k1, k2, k3, k4, k5, s1, s2 = w[0], w[1], w[2], w[3], w[4], w[5], w[6]
    n_on = 0
    for i in range(pos.shape[0]):
        if on_target[i]:
            n_on += 1
        if agent_hit[i]:
            coll_agents[i] += 1
        if wall_hit[i]:
            coll_walls[i] += 1
        path_length[i] += math.hypot(vel[i, 0], vel[i, 1])
        if on_target[i] and time_to_target[i] == np.inf:
            time_to_target[i] = time_now
        dist = math.hypot(target_cells[i, 0] + 0.5 - pos[i, 0], target_cells[i, 1] + 0.5 - pos[i, 1])
        goal = s1 * math.exp(-k1 * dist * cell_size)
        coll = s2 * (coll_agents[i] + coll_walls[i])
        g = min_gap[i]
        force = 0.0 if g == np.inf else -math.exp(-k2 * max(g, 0.0) * cell_size * 100.0)
        direction = -k3 if actions[i] == expert_before[i] else -k4
        stop = -k5 if (actions[i] == 0 and not on_before[i]) else 0.0
        terms[i, 0] = goal
        terms[i, 1] = coll
        terms[i, 2] = force
        terms[i, 3] = direction
        terms[i, 4] = stop
        total[i] = goal + coll + force + direction + stop
    return n_on


@njit(cache=True)
def first_bad_action(actions, n_actions):
    """Index of the first action outside ``[0, n_actions)``, or -1."""
    for i in range(actions.shape[0]):
        if actions[i] < 0 or actions[i] >= n_actions:
            return i
    return -1


# ---------------------------------------------------------------------------------------------
# Distance fields (sb3_mapf.envs.expert) and per-map tables (sb3_mapf.envs.world.MapTables).
#
# A field stores, per free cell (``cell_index[row, col]``, -1 on blocked cells), the number of
# straight and diagonal moves of a shortest path to the target and the expert action there, as
# ``(straight + 1, diagonal * 16 + action)`` (``(0, 0)`` = unreachable). sqrt 2 is irrational,
# so the pair is unique for each path length and the length ``straight + diagonal * sqrt 2`` is
# exact up to one float64 rounding, whatever order a search adds the moves in. The neighbour
# distances are derived from it and the per-cell move mask (bit ``a`` set: move ``a`` allowed,
# bit 0: the cell is free); the expert path follows the stored actions.
# ---------------------------------------------------------------------------------------------

#: Expert path cells shown in the lattice.
PATH_HORIZON = 16
_OFFSETS = ACTION_OFFSETS  # a global array is a compile-time constant to numba
_TIE_TOL = 1e-9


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
    return field_distance(field, cell_index[rw + _OFFSETS[a, 1], c + _OFFSETS[a, 0]])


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
    limit = min(min(min(t1, t2), min(t3, t4)), min(min(t5, t6), min(t7, t8))) + _TIE_TOL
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
                pr += _OFFSETS[a, 1]
                pc += _OFFSETS[a, 0]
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
        step[a] = _OFFSETS[a, 1] * w + _OFFSETS[a, 0]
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
            limit = best + _TIE_TOL
            for a in range(1, 9):
                if total[a] <= limit:
                    move = a
                    break
        k = cell_index[r, c]
        out[k, 0] = sa + 1
        out[k, 1] = (sb << 4) | move
    return ecc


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
                        r += _OFFSETS[a, 1]
                        c += _OFFSETS[a, 0]
                out[r0, c0, a - 1] = count


# numba bakes module globals into the compiled code, and its on-disk cache is keyed on this
# file alone: after an edit of the layout module the cache would serve kernels built for the
# old offsets. The first kernel below returns the constants as compiled; when they differ from
# the layout's, every kernel's cache is dropped so that each compiles afresh on its first call.
_LAYOUT = (
    COMMANDED_DIRECTION, EXPERT, LATTICE_AGENTS, LATTICE_OBSTACLES, LATTICE_TARGET, N_NEIGHBOURS,
    NEIGHBOUR_RANGE, NEIGHBOUR_STRIDE, NEIGHBOURS, ON_TARGET, PATH_TO_GO, POSITION, RAY_CAP, RAYS,
    TARGET_DISTANCE, TARGET_VECTOR, VELOCITY, WINDOW_CELLS, WINDOW_RADIUS, WINDOW_SIZE,
)  # fmt: skip


@njit(cache=True)
def compiled_layout():
    """The layout constants the kernels of this process were compiled with."""
    return (
        COMMANDED_DIRECTION, EXPERT, LATTICE_AGENTS, LATTICE_OBSTACLES, LATTICE_TARGET, N_NEIGHBOURS,
        NEIGHBOUR_RANGE, NEIGHBOUR_STRIDE, NEIGHBOURS, ON_TARGET, PATH_TO_GO, POSITION, RAY_CAP, RAYS,
        TARGET_DISTANCE, TARGET_VECTOR, VELOCITY, WINDOW_CELLS, WINDOW_RADIUS, WINDOW_SIZE,
    )  # fmt: skip


def _drop_stale_cache() -> None:
    if compiled_layout() == _LAYOUT:
        return
    for kernel in list(globals().values()):
        if isinstance(kernel, Dispatcher):
            kernel.recompile()  # drops the on-disk cache and recompiles what this process loaded


_drop_stale_cache()
