"""Compiled loop of the reward (numba): the episode counters and the Eq. 19 terms of every agent.

The semantics are in :mod:`sb3_mapf.envs.rewards`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sb3_mapf.envs.constants import KERNEL_STAMP, drop_stale_cache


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
def compiled_stamp():
    """The :data:`~sb3_mapf.envs.constants.KERNEL_STAMP` this module's kernels were compiled with."""
    return KERNEL_STAMP


drop_stale_cache(globals(), compiled_stamp)
