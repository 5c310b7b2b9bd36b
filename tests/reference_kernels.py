"""The all-pairs kernels the env had before its cell buckets: the reference the tests hold it to.

Frozen copies (physics, yield guide, observation) of the implementation that compared every
pair of agents; ``test_env_buckets`` checks that the env, with cell buckets or pairwise, gives
bit-identical positions, collisions, guide actions, observations and rewards. Do not "fix"
these: they define the behaviour.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sb3_mapf.envs.physics.kernels import resolve_walls_one


@njit(cache=True)
def potential_one(i, x, y, field_nbr, offsets):
    """``min_n |p - centre(n)| + distance(n)`` over the cell of ``p`` and its allowed neighbours."""
    c = int(math.floor(x))
    rw = int(math.floor(y))
    phi = np.inf
    for k in range(9):
        nd = field_nbr[i, rw, c, k]
        if nd < np.inf:
            v = math.hypot(x - (c + 0.5 + offsets[k, 0]), y - (rw + 0.5 + offsets[k, 1])) + nd
            if v < phi:
                phi = v
    return phi


EPS = 1e-9
SQRT2 = math.sqrt(2.0)
_PERSONAL = 36
_WIN = 9
_WIN_R = 4
_CELLS = 81
_CH_OBST = _PERSONAL
_CH_AGENTS = _PERSONAL + _CELLS
_CH_TARGET = _PERSONAL + 2 * _CELLS
_NEIGHBOUR_RANGE = 4.5
_RAY_CAP = 4.0


@njit
def physics_step(
    pos, actions, moves, padded, pad, r, target_cells, tol, new, vel, wall_hit, agent_hit, on_target
):
    """Walls per axis, then undo every move that makes two discs overlap (until none do).

    Also writes the displacement ``vel`` and the on-target flags of the new positions.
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
    tol2 = tol * tol
    for i in range(n):
        vel[i, 0] = new[i, 0] - pos[i, 0]
        vel[i, 1] = new[i, 1] - pos[i, 1]
        tx = target_cells[i, 0] + 0.5 - new[i, 0]
        ty = target_cells[i, 1] + 0.5 - new[i, 1]
        on_target[i] = tx * tx + ty * ty <= tol2


@njit
def yield_move_safe(i, x1, y1, pos, moving, r, speed):
    """May agent ``i`` end its step at ``(x1, y1)`` under the yield rule's pairwise margins?"""
    n = pos.shape[0]
    x0 = pos[i, 0]
    y0 = pos[i, 1]
    for j in range(n):
        if j == i:
            continue
        dx = pos[j, 0] - x0
        dy = pos[j, 1] - y0
        if abs(dx) >= _NEIGHBOUR_RANGE or abs(dy) >= _NEIGHBOUR_RANGE:
            continue  # not visible; also too far to reach in one step
        higher = dx > 0.0 or (dx == 0.0 and dy > 0.0)
        if higher:
            margin = 2.0 * r + (speed if moving[j] else 0.0)
        else:
            margin = 2.0 * r + (speed if not moving[i] else 0.0)
        if math.hypot(x1 - pos[j, 0], y1 - pos[j, 1]) < margin + EPS:
            return False
    return True


@njit
def yield_actions(
    pos, vel, on_target, expert, field_nbr, offsets, moves, padded, pad, r, speed, backoff, backoff_range, out
):
    """The yield guide per agent (see ``World.yield_actions`` for the rule)."""
    n = pos.shape[0]
    moving = np.empty(n, dtype=np.bool_)
    for j in range(n):
        moving[j] = vel[j, 0] != 0.0 or vel[j, 1] != 0.0
    for i in range(n):
        x = pos[i, 0]
        y = pos[i, 1]
        a = expert[i]
        if a == 0:
            out[i] = 0
            continue
        x1, y1, hit = resolve_walls_one(x, y, moves[a, 0], moves[a, 1], padded, pad, r)
        if not hit and yield_move_safe(i, x1, y1, pos, moving, r, speed):
            out[i] = a
            continue
        # Blocked: the allowed move (or stay) of least potential. An off-target agent also
        # rewards distance from the agents of higher priority near it, so that in a head-on
        # meeting the lower one backs out of the way instead of both waiting for ever.
        back = backoff > 0.0 and not on_target[i]
        best = potential_one(i, x, y, field_nbr, offsets)
        best_a = 0
        for b in range(1, 9):
            x1, y1, hit = resolve_walls_one(x, y, moves[b, 0], moves[b, 1], padded, pad, r)
            if hit or not yield_move_safe(i, x1, y1, pos, moving, r, speed):
                continue
            cost = potential_one(i, x1, y1, field_nbr, offsets)
            if back:
                nearest = np.inf
                for j in range(n):
                    dx = pos[j, 0] - x
                    dy = pos[j, 1] - y
                    if j == i or math.hypot(dx, dy) >= backoff_range:
                        continue
                    if dx > 0.0 or (dx == 0.0 and dy > 0.0):
                        d = math.hypot(x1 - pos[j, 0], y1 - pos[j, 1])
                        if d < nearest:
                            nearest = d
                if nearest < np.inf:
                    cost -= backoff * nearest
            if cost < best - 1e-12:
                best = cost
                best_a = b
        out[i] = best_a


@njit
def wall_gap_one(x, y, c, rw, win_dx, win_dy, r):
    """Gap from the disc at ``(x, y)`` (cell ``c, rw``) to the nearest blocked window cell; inf if none."""
    fx = x - c
    fy = y - rw
    best = np.inf
    for k in range(_CELLS):
        ox = win_dx[rw, c, k]
        if ox > 1e5:
            continue
        oy = win_dy[rw, c, k]
        gx = max(ox - fx, fx - ox - 1.0, 0.0)
        gy = max(oy - fy, fy - oy - 1.0, 0.0)
        d2 = gx * gx + gy * gy
        if d2 < best:
            best = d2
    if best == np.inf:
        return np.inf
    return math.sqrt(best) - r


@njit
def observe(
    pos,
    vel,
    last_action,
    target_cells,
    on_target,
    expert,
    field_dist,
    field_path,
    windows,
    win_dx,
    win_dy,
    ray_runs,
    directions,
    size,
    diag,
    max_speed,
    r,
    obs,
    min_gap,
):
    """Fill ``obs`` ``(N, 279)`` and ``min_gap`` ``(N,)`` (clearance to nearest disc or wall, cells)."""
    n = pos.shape[0]
    width = windows.shape[1]
    horizon = field_path.shape[2]
    obs[:, :] = 0.0
    for i in range(n):
        x, y = pos[i, 0], pos[i, 1]
        c = int(math.floor(x))
        rw = int(math.floor(y))
        tx = target_cells[i, 0] + 0.5 - x
        ty = target_cells[i, 1] + 0.5 - y
        o = obs[i]
        o[0] = x / size[0]
        o[1] = y / size[1]
        o[2] = vel[i, 0] / max_speed
        o[3] = vel[i, 1] / max_speed
        o[4] = tx / diag
        o[5] = ty / diag
        o[6] = math.hypot(tx, ty) / diag
        o[7 + expert[i]] = 1.0
        o[16] = field_dist[i, rw, c] / diag
        o[17] = directions[last_action[i], 0]
        o[18] = directions[last_action[i], 1]
        o[19] = 1.0 if on_target[i] else 0.0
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
            o[20 + k] = min(edges[k] + ray_runs[rw, c, k] * step, _RAY_CAP) / _RAY_CAP
        # Two nearest visible neighbours.
        best1 = np.inf
        best2 = np.inf
        j1 = -1
        j2 = -1
        gap = wall_gap_one(x, y, c, rw, win_dx, win_dy, r)
        for j in range(n):
            if j == i:
                continue
            dx = pos[j, 0] - x
            dy = pos[j, 1] - y
            d = math.hypot(dx, dy)
            g = d - 2.0 * r
            if g < gap:
                gap = g
            if abs(dx) < _NEIGHBOUR_RANGE and abs(dy) < _NEIGHBOUR_RANGE:
                if d < best1:
                    best2, j2 = best1, j1
                    best1, j1 = d, j
                elif d < best2:
                    best2, j2 = d, j
        min_gap[i] = gap
        for slot in range(2):
            j = j1 if slot == 0 else j2
            base = 28 + 4 * slot
            if j < 0:
                o[base] = 1.0
                o[base + 1] = 1.0
            else:
                o[base] = (pos[j, 0] - x) / _NEIGHBOUR_RANGE
                o[base + 1] = (pos[j, 1] - y) / _NEIGHBOUR_RANGE
                o[base + 2] = (vel[j, 0] - vel[i, 0]) / max_speed
                o[base + 3] = (vel[j, 1] - vel[i, 1]) / max_speed
        # Lattice 0: obstacles.
        for k in range(_CELLS):
            o[_CH_OBST + k] = windows[rw, c, k]
        # Lattice 1: cells of other agents' centres.
        for j in range(n):
            if j == i:
                continue
            dc = int(math.floor(pos[j, 0])) - c
            dr = int(math.floor(pos[j, 1])) - rw
            if abs(dc) <= _WIN_R and abs(dr) <= _WIN_R:
                o[_CH_AGENTS + (dr + _WIN_R) * _WIN + dc + _WIN_R] = 1.0
        # Lattice 2: expert path (0.5), then own target (1.0, projected onto the border).
        here = rw * width + c
        for k in range(horizon):
            cell = field_path[i, here, k]
            dr = cell // width - rw
            dc = cell % width - c
            if abs(dc) <= _WIN_R and abs(dr) <= _WIN_R:
                o[_CH_TARGET + (dr + _WIN_R) * _WIN + dc + _WIN_R] = 0.5
        dc = target_cells[i, 0] - c
        dr = target_cells[i, 1] - rw
        reach = max(abs(dc), abs(dr))
        if reach > _WIN_R:
            scale = _WIN_R / reach
            dc = int(np.rint(dc * scale))
            dr = int(np.rint(dr * scale))
        o[_CH_TARGET + (dr + _WIN_R) * _WIN + dc + _WIN_R] = 1.0


# ------------------------------------------------------------------ the tables these kernels read
# The env now stores fields as move counts and derives the rest (sb3_mapf.envs.expert); the frozen
# kernels read the former dense tables, rebuilt here from the fields by the former code.
def dense_fields(world):
    """``(field_dist (N,H,W), field_path (N,H*W,16), field_nbr (N,H,W,9))`` of a world's agents."""
    from sb3_mapf.envs.actions import ACTION_OFFSETS, N_ACTIONS
    from sb3_mapf.envs.expert import allowed_moves, target_field

    key = world.target_cells.tobytes()
    cached = world.__dict__.get("_dense_fields")
    if cached is not None and cached[0] == key:
        return cached[1]
    fields = [target_field(world.grid_map, (int(t[0]), int(t[1]))) for t in world.target_cells]
    dist = np.stack([f.distance for f in fields])
    path = np.stack([f.path for f in fields])
    allowed = allowed_moves(world.grid_map)
    n, h, w = dist.shape
    nbr = np.empty((n, h, w, N_ACTIONS))
    for i in range(n):
        padded = np.full((h + 2, w + 2), np.inf)
        padded[1:-1, 1:-1] = dist[i]
        for a in range(N_ACTIONS):
            dx, dy = ACTION_OFFSETS[a]
            nbr[i, :, :, a] = np.where(allowed[a], padded[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w], np.inf)
    world.__dict__["_dense_fields"] = (key, (dist, path, nbr))
    return dist, path, nbr


def dense_windows(grid_map):
    """``(windows (H,W,81) float32, win_dx, win_dy (H,W,81))``: the former per-map window tables."""
    radius, size = 4, 9
    h, w = grid_map.height, grid_map.width
    windows = np.lib.stride_tricks.sliding_window_view(grid_map.padded(radius), (size, size))
    windows = np.ascontiguousarray(windows.reshape(h, w, size * size), dtype=np.float32)
    blocked = windows > 0.5
    dx = np.tile(np.arange(-radius, radius + 1), size)
    dy = np.repeat(np.arange(-radius, radius + 1), size)
    far = 1e6
    win_dx = np.where(blocked, dx, far).astype(np.float64)
    return windows, win_dx, np.where(blocked, dy, far).astype(np.float64)
