"""The optional observation channels (``mapf_v0(obs_extras=...)``), appended after the paper's 279 values.

Each is a 9x9 map in the lattice's cell order (``extra[i, j]`` is the cell ``(col + j - 4, row + i - 4)``
of the agent's cell ``(col, row)``, **i counts upward**) at the slice the layout names
(:func:`sb3_mapf.envs.layout.obs_layout`; the parts and their bounds are declared there):

* ``cost_to_go``: ``(d(cell) - d(own cell)) / COST_TO_GO_SCALE`` clipped to [-1, 1], with ``d`` the
  agent's own distance field to its target (the octile path length the guide follows); a cell that is
  blocked, outside the map or cut off reads 1. Negative = nearer the target than where the agent is.
  The lattice shows only the next cells of one shortest path; this shows every alternative.
* ``neighbour_motion``: 1 at the cells that held the centre of another agent in view (its centre now
  within ``NEIGHBOUR_RANGE`` on both axes) one step before, i.e. at its position minus its last
  displacement; with ``lattice_agents`` (where they are now) it shows where each is heading.

Both use only what the agent's own observation already rests on (its field, and the positions and
last displacements of the agents it sees), nothing of a planner or of other robots' private state.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sb3_mapf.envs.constants import KERNEL_STAMP, drop_stale_cache
from sb3_mapf.envs.field_kernels import field_distance
from sb3_mapf.envs.layout import (
    COST_TO_GO_SCALE,
    NEIGHBOUR_RANGE,
    WINDOW_CELLS,
    WINDOW_RADIUS,
    WINDOW_SIZE,
    ObsLayout,
)
from sb3_mapf.envs.world import World

__all__ = ["extend_observations"]


@njit(cache=True)
def cost_to_go(pos, fields, cell_index, scale, obs, start):
    """Fill ``obs[:, start:start + WINDOW_CELLS]`` with each agent's ``cost_to_go`` channel."""
    h, w = cell_index.shape
    for i in range(pos.shape[0]):
        c = int(math.floor(pos[i, 0]))
        rw = int(math.floor(pos[i, 1]))
        own = field_distance(fields[i], cell_index[rw, c])
        for k in range(WINDOW_CELLS):
            rr = rw + k // WINDOW_SIZE - WINDOW_RADIUS
            cc = c + k % WINDOW_SIZE - WINDOW_RADIUS
            value = 1.0
            if 0 <= rr < h and 0 <= cc < w:
                d = field_distance(fields[i], cell_index[rr, cc])
                if d < np.inf and own < np.inf:
                    value = min(max((d - own) / scale, -1.0), 1.0)
            obs[i, start + k] = value


@njit(cache=True)
def neighbour_motion(pos, vel, obs, start):
    """Fill ``obs[:, start:start + WINDOW_CELLS]`` with each agent's ``neighbour_motion`` channel.

    All pairs: the option is for the team sizes a learner trains with (tens of agents).
    """
    n = pos.shape[0]
    for i in range(n):
        for k in range(WINDOW_CELLS):
            obs[i, start + k] = 0.0
        c = math.floor(pos[i, 0])
        rw = math.floor(pos[i, 1])
        for j in range(n):
            if (
                j == i
                or abs(pos[j, 0] - pos[i, 0]) >= NEIGHBOUR_RANGE
                or abs(pos[j, 1] - pos[i, 1]) >= NEIGHBOUR_RANGE
            ):
                continue
            dc = int(math.floor(pos[j, 0] - vel[j, 0]) - c)
            dr = int(math.floor(pos[j, 1] - vel[j, 1]) - rw)
            if abs(dc) <= WINDOW_RADIUS and abs(dr) <= WINDOW_RADIUS:
                obs[i, start + (dr + WINDOW_RADIUS) * WINDOW_SIZE + dc + WINDOW_RADIUS] = 1.0


def extend_observations(world: World, obs: np.ndarray, layout: ObsLayout) -> np.ndarray:
    """``obs`` ``(N, 279)`` of :func:`~sb3_mapf.envs.observation.build_observations` with the optional
    channels of ``layout`` appended: a fresh ``(N, layout.size)`` float32 array.

    :param world: the world the observations were built from
    :param obs: the paper's observations of all agents
    :param layout: the env's layout (:func:`~sb3_mapf.envs.layout.obs_layout`)
    """
    out = np.empty((obs.shape[0], layout.size), dtype=np.float32)
    out[:, : obs.shape[1]] = obs
    if layout.cost_to_go is not None:
        tables = world.tables
        cost_to_go(
            world.pos, world.field_moves, tables.cell_index, COST_TO_GO_SCALE, out, layout.cost_to_go.start
        )
    if layout.neighbour_motion is not None:
        neighbour_motion(world.pos, world.vel, out, layout.neighbour_motion.start)
    return out


@njit(cache=True)
def compiled_stamp():
    """The :data:`~sb3_mapf.envs.constants.KERNEL_STAMP` this module's kernels were compiled with."""
    return KERNEL_STAMP


drop_stale_cache(globals(), compiled_stamp)
