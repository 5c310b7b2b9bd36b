"""Compiled loops of the ``yield`` guide (numba): the pairwise margins, the back-off term, and the rule
per agent, in the kinematic world and with robot dynamics (futures). The semantics are in
:mod:`sb3_mapf.envs.guides.yield_guide`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sb3_mapf.envs.constants import EPS, KERNEL_STAMP, VISIBLE_CELLS, drop_stale_cache
from sb3_mapf.envs.guides.astar_kernels import potential_one
from sb3_mapf.envs.layout import NEIGHBOUR_RANGE
from sb3_mapf.envs.physics.kernels import fill_buckets, gather, resolve_walls_one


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
    """The yield guide per agent (see ``guides.yield_guide.yield_actions`` for the rule).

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
    reach = VISIBLE_CELLS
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
    """May agent ``i`` choose action ``a`` under the dynamic yield rule (``yield_guide.yield_actions``)?"""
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
    """The yield guide under acceleration limits and delays (``guides.yield_guide.yield_actions``): like
    :func:`yield_actions` with the step's end position replaced by the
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


@njit(cache=True)
def compiled_stamp():
    """The :data:`~sb3_mapf.envs.constants.KERNEL_STAMP` this module's kernels were compiled with."""
    return KERNEL_STAMP


drop_stale_cache(globals(), compiled_stamp)
