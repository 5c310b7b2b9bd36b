"""Compiled loops of the robot dynamics (numba): acceleration-limited drives and the yield guide
that plans with them. The semantics are in :mod:`sb3_mapf.envs.dynamics` and
:meth:`sb3_mapf.envs.world.World.yield_actions`; the default (unlimited, undelayed) world never
calls these, so its results stay those of :mod:`~sb3_mapf.envs._kernels`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sb3_mapf.envs._kernels import EPS, backoff_term, fill_buckets, gather, potential_one, resolve_walls_one


@njit(cache=True, inline="always")
def drive_axis(v, c, accel):
    """One step of one axis: velocity ``v`` moves toward the command ``c`` at most ``accel`` per
    step (cells/step^2), then holds it. Returns ``(displacement, end velocity)``, both per step."""
    dv = c - v
    if abs(dv) <= accel:
        t = abs(dv) / accel  # the part of the step spent accelerating (0 when accel is inf)
        return 0.5 * t * (v + c) + (1.0 - t) * c, c
    a = accel if dv > 0.0 else -accel
    return v + 0.5 * a, v + a


@njit(cache=True)
def drive_step(vel, commands, accel, disp, vel_out):
    """Displacements ``disp`` and end velocities ``vel_out`` ``(N, 2)`` of drives at velocity ``vel``
    commanded ``commands`` ``(N, 2)`` for one step, free of walls and other agents."""
    for i in range(vel.shape[0]):
        for k in range(2):
            d, v = drive_axis(vel[i, k], commands[i, k], accel)
            disp[i, k] = d
            vel_out[i, k] = v


@njit(cache=True)
def futures(pos, vel, queue, delays, moves, accel, padded, pad, r, horizon, out, wall):
    """Every agent's positions at the ends of the next ``horizon`` steps for each of its 9 actions.

    Agent ``j`` first executes its ``delays[j]`` queued actions ``queue[j, :delays[j]]``, then the
    action ``b``, then stays until it stands still; ``out[j, b, k]`` is where step ``k`` ends and
    ``wall[j, b]`` whether a wall or the border shortens any of those steps.
    """
    n = pos.shape[0]
    for j in range(n):
        for b in range(moves.shape[0]):
            x = pos[j, 0]
            y = pos[j, 1]
            vx = vel[j, 0]
            vy = vel[j, 1]
            hit_any = False
            for k in range(horizon):
                if k < delays[j]:
                    a = queue[j, k]
                elif k == delays[j]:
                    a = b
                else:
                    a = 0
                dx, vx = drive_axis(vx, moves[a, 0], accel)
                dy, vy = drive_axis(vy, moves[a, 1], accel)
                x, y, hit = resolve_walls_one(x, y, dx, dy, padded, pad, r)
                hit_any = hit_any or hit
                out[j, b, k, 0] = x
                out[j, b, k, 1] = y
            wall[j, b] = hit_any


@njit(cache=True, inline="always")
def apart(fut, i, a, j, b, limit):
    """Do future ``a`` of ``i`` and future ``b`` of ``j`` keep ``limit`` apart at every step end?"""
    for k in range(fut.shape[2]):
        dx = fut[i, a, k, 0] - fut[j, b, k, 0]
        dy = fut[i, a, k, 1] - fut[j, b, k, 1]
        if dx * dx + dy * dy < limit:
            return False
    return True


@njit(cache=True)
def future_safe(i, a, pos, fut, wall, busy, r, near, m, reach2):
    """May agent ``i`` choose action ``a`` under the dynamic yield rule (``World.yield_actions``)?"""
    if a == 0:
        return True  # its fallback, which the invariant keeps clear of every other agent's
    if wall[i, a]:
        return False
    limit = (2.0 * r + EPS) ** 2
    x0 = pos[i, 0]
    y0 = pos[i, 1]
    for q in range(m):
        j = near[q]
        dx = pos[j, 0] - x0
        dy = pos[j, 1] - y0
        if dx * dx + dy * dy > reach2:
            continue  # too far for the two futures to meet
        higher = dx > 0.0 or (dx == 0.0 and dy > 0.0)
        # The carrier of a pair allows for all 9 futures of the other, the other for the carrier's
        # fallback (action 0): the lower agent carries while the higher one is under way, else the
        # higher one (a restarting agent gives way), as in the undelayed rule.
        carrier = busy[j] if higher else not busy[i]
        if carrier:
            for b in range(fut.shape[1]):
                if not apart(fut, i, a, j, b, limit):
                    return False
        elif not apart(fut, i, a, j, 0, limit):
            return False
    return True


@njit(cache=True)
def yield_actions_dynamic(
    pos,
    busy,
    on_target,
    expert,
    fut,
    wall,
    delays,
    fields,
    cell_index,
    move_mask,
    offsets,
    r,
    reach,
    backoff,
    backoff_range,
    head,
    nxt,
    cell_of,
    width,
    pairwise,
    out,
):
    """The yield guide under acceleration limits and delays (``World.yield_actions``): like
    :func:`~sb3_mapf.envs._kernels.yield_actions` with the step's end position replaced by the
    action's future ``fut`` (:func:`futures`) and its potential taken where the action has acted
    (the end of step ``delays[i]``)."""
    n = pos.shape[0]
    if not pairwise:
        fill_buckets(pos, width, head, nxt, cell_of)
    near = np.empty(n, dtype=np.int64)
    cells = int(math.ceil(reach)) + 1
    reach2 = reach * reach
    for i in range(n):
        a = expert[i]
        if a == 0:
            out[i] = 0
            continue
        x = pos[i, 0]
        y = pos[i, 1]
        m = gather(i, x, y, max(cells, int(math.ceil(backoff_range))), pos, head, nxt, width, pairwise, near)
        if future_safe(i, a, pos, fut, wall, busy, r, near, m, reach2):
            out[i] = a
            continue
        k = delays[i]
        back = backoff > 0.0 and not on_target[i]
        best = potential_one(i, fut[i, 0, k, 0], fut[i, 0, k, 1], fields, cell_index, move_mask, offsets)
        best_a = 0
        for b in range(1, fut.shape[1]):
            if not future_safe(i, b, pos, fut, wall, busy, r, near, m, reach2):
                continue
            x1 = fut[i, b, k, 0]
            y1 = fut[i, b, k, 1]
            cost = potential_one(i, x1, y1, fields, cell_index, move_mask, offsets)
            if back:
                cost -= backoff_term(x, y, x1, y1, pos, near, m, backoff, backoff_range)
            if cost < best - 1e-12:
                best = cost
                best_a = b
        out[i] = best_a
