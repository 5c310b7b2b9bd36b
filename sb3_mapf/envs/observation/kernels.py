"""Compiled loops of the observation (numba): the 279 values of every agent and its clearance.

The semantics are in :mod:`sb3_mapf.envs.observation`, the offsets in :mod:`sb3_mapf.envs.layout`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sb3_mapf.envs.constants import (
    KERNEL_STAMP,
    OFFSETS,
    PATH_HORIZON,
    SQRT2,
    VISIBLE_CELLS,
    drop_stale_cache,
)
from sb3_mapf.envs.field_kernels import field_distance, stored_move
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
from sb3_mapf.envs.physics.kernels import fill_buckets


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
            k = VISIBLE_CELLS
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
            pr += OFFSETS[a, 1]
            pc += OFFSETS[a, 0]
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
def compiled_stamp():
    """The :data:`~sb3_mapf.envs.constants.KERNEL_STAMP` this module's kernels were compiled with."""
    return KERNEL_STAMP


drop_stale_cache(globals(), compiled_stamp)
