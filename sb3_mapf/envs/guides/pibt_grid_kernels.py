"""Compiled iterative PIBT on a 4-connected grid (numba): the grid planners' and the teacher's PIBT.

Each step ranks every deciding robot's candidate cells, its own and its 4 side neighbours, by the
4-connected BFS distance to its goal with a seeded hash tie-break (:func:`rank_grid4`; pymapf shuffles
the candidates before a stable sort, which is the same rule with another random stream), then
:func:`~sb3_mapf.envs.guides.pibt_kernels.pibt_grid_step` (the ``pibt`` shield's step) assigns the
next cells, and priorities follow PIBT (Okumura et al., AIJ 2022): +1 per step while off the goal,
back to the initial tie-breaker on it (:func:`pibt_grid4_run`, :func:`pibt_grid4_next`).

With only straight candidates the step's diagonal rules never apply; what remains is PIBT's: no two
robots in one cell, no swap (a robot asked to make room never takes its asker's cell), a straight
follow into a cell whose robot leaves it, and rotations (a cycle of follows: the last robot of a
chain claims the cell of the first, already decided, so nobody is asked to move from it).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sb3_mapf.envs.constants import KERNEL_STAMP, drop_stale_cache
from sb3_mapf.envs.guides.pibt_kernels import insert_ranked, pibt_grid_step, tie_noise

#: ``(dx, dy)`` of the candidates: stay, E, N, W, S.
GRID4 = np.array([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]], dtype=np.int64)


@njit(cache=True)
def rank_grid4(cur, nxt, dist, free, width, salt, cand):
    """Each deciding robot's candidate cells (stay and its free side neighbours), nearest to its goal
    first, ties in an order hashed from ``(robot, candidate, salt)``; ``-1`` after the last.

    :param cur: ``(N,)`` int64 current flat cells ``row * width + col``
    :param nxt: ``(N,)`` int64 ``-1`` for a robot that decides (others are left ``-1`` in ``cand``)
    :param dist: ``(N, H * W)`` unsigned distances of every cell to each robot's goal
    :param free: ``(H * W,)`` bool cells without a wall
    :param width: the grid's width ``W``
    :param salt: non-negative, changes the tie-breaking (seed and step)
    :param cand: ``(N, 5)`` int64 out
    """
    n_cells = free.shape[0]
    keys = np.empty(5)
    cells = np.empty(5, dtype=np.int64)
    for i in range(cur.shape[0]):
        cand[i, :] = -1
        if nxt[i] >= 0:
            continue
        col = cur[i] % width
        m = 0
        for a in range(5):
            c = col + GRID4[a, 0]
            v = cur[i] + GRID4[a, 0] + GRID4[a, 1] * width
            if c < 0 or c >= width or v < 0 or v >= n_cells or not free[v]:
                continue
            m = insert_ranked(keys, cells, m, float(dist[i, v]) + tie_noise(i, a, salt), v)
        for q in range(m):
            cand[i, q] = cells[q]


@njit(cache=True)
def _step(cur, nxt, dist, free, width, priority, salt, scratch):
    """One PIBT step from ``cur`` into ``nxt`` (robots with ``nxt >= 0`` hold their cell)."""
    cand, box, occ_now, occ_next, sent, log, stats = scratch
    for i in range(cur.shape[0]):
        box[i, :] = -1
        if nxt[i] >= 0:
            box[i, 0] = cur[i]
    rank_grid4(cur, nxt, dist, free, width, salt, cand)
    pibt_grid_step(cur, cand, priority, free, width, nxt, box, occ_now, occ_next, sent, log, stats)


@njit(cache=True)
def _scratch(n, n_cells):
    return (
        np.full((n, 5), -1, dtype=np.int64),
        np.full((n, 4), -1, dtype=np.int64),
        np.full(n_cells, -1, dtype=np.int64),
        np.full(n_cells, -1, dtype=np.int64),
        np.zeros(n, dtype=np.int64),
        np.zeros((0, 2), dtype=np.int64),
        np.zeros(4, dtype=np.int64),
    )


@njit(cache=True)
def pibt_grid4_next(cur, goal, dist, free, width, priority, base, hold, salt, nxt):
    """One step of iterative PIBT (the teachers' step): every robot's next cell, then PIBT's priority
    update (``base`` on the goal, +1 off it).

    :param cur: ``(N,)`` int64 distinct current flat cells
    :param goal: ``(N,)`` int64 goal flat cells
    :param dist: ``(N, H * W)`` unsigned distances to each robot's goal
    :param free: ``(H * W,)`` bool cells without a wall
    :param width: the grid's width
    :param priority: ``(N,)`` float64 in/out, higher decides first
    :param base: ``(N,)`` float64 distinct initial tie-breakers
    :param hold: ``(N,)`` bool robots that must stay in their cell this step (never asked to move)
    :param salt: non-negative tie-breaking salt
    :param nxt: ``(N,)`` int64 out
    """
    n = cur.shape[0]
    for i in range(n):
        nxt[i] = cur[i] if hold[i] else -1
    _step(cur, nxt, dist, free, width, priority, salt, _scratch(n, free.shape[0]))
    for i in range(n):
        priority[i] = base[i] if nxt[i] == goal[i] else priority[i] + 1.0


@njit(cache=True)
def pibt_grid4_run(cur, goal, dist, free, width, priority, base, seed, first_step, out):
    """Up to ``out.shape[0]`` steps of iterative PIBT from ``cur``, stopping once every robot is on its
    goal; ``cur`` and ``priority`` are advanced in place, so a run continues where the last stopped.

    :param cur: ``(N,)`` int64 in/out distinct flat cells
    :param goal: ``(N,)`` int64 goal flat cells
    :param dist: ``(N, H * W)`` unsigned distances to each robot's goal
    :param free: ``(H * W,)`` bool cells without a wall
    :param width: the grid's width
    :param priority: ``(N,)`` float64 in/out
    :param base: ``(N,)`` float64 distinct initial tie-breakers
    :param seed: non-negative tie-breaking seed
    :param first_step: the index of this run's first step in the whole plan (the tie-break's salt)
    :param out: ``(S, N)`` int64 out, row ``s`` the cells after step ``s``
    :return: the steps made (``< S`` only when every robot reached its goal)
    """
    n = cur.shape[0]
    scratch = _scratch(n, free.shape[0])
    nxt = np.empty(n, dtype=np.int64)
    for s in range(out.shape[0]):
        if (cur == goal).all():
            return s
        nxt[:] = -1
        _step(cur, nxt, dist, free, width, priority, seed * 1_000_003 + first_step + s, scratch)
        for i in range(n):
            cur[i] = nxt[i]
            out[s, i] = nxt[i]
            priority[i] = base[i] if nxt[i] == goal[i] else priority[i] + 1.0
    return out.shape[0]


@njit(cache=True)
def compiled_stamp():
    """The :data:`~sb3_mapf.envs.constants.KERNEL_STAMP` this module's kernels were compiled with."""
    return KERNEL_STAMP


drop_stale_cache(globals(), compiled_stamp)
