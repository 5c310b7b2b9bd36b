"""The 279-value observation: 36 personal values + three 9x9 lattice maps (paper §4, Fig. 6).

Personal vector (indices into the observation):

====== ==============================================================================
index  content
====== ==============================================================================
0-1    position (x, y) / (map width, map height)
2-3    velocity = last step's actual displacement / max_speed
4-5    vector to own target centre / map diagonal
6      distance to own target centre / map diagonal
7-15   expert action, one-hot over the 9 actions (the env's ``guide``: blind A* or yield)
16     expert path length to go (cells, from the agent's cell) / map diagonal
17-18  last *commanded* direction (unit action vector; differs from 2-3 when blocked)
19     on-target flag (1.0 / 0.0)
20-27  free distance along the 8 move directions E, NE, N, NW, W, SW, S, SE, capped at 4 cells, / 4
28-31  nearest visible other agent: (dx, dy) / 4.5, (dvx, dvy) / max_speed
32-35  second nearest visible other agent, same layout
====== ==============================================================================

"Visible" = centre within 4.5 cells on both axes (the lattice window); an absent
neighbour reads ``(1, 1, 0, 0)``, which a visible one cannot (its |dx| / 4.5 < 1).

Lattice ``(3, 9, 9)`` centred on the agent's cell, ``lattice[c, i, j]`` is the cell
``(col + j - 4, row + i - 4)``: **i counts upward** (row 0 of the lattice is the bottom,
like the grid), so flip vertically to display. Channels: 0 obstacles (outside the map = 1);
1 cells holding another agent's centre; 2 own target (1.0; when outside the window it is
projected onto the window border along the line to it) and the next cells of the expert
path inside the window (0.5).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sb3_mapf.envs import _kernels
from sb3_mapf.envs.actions import ACTION_DIRECTIONS
from sb3_mapf.envs.world import WINDOW_RADIUS, WINDOW_SIZE, World

PERSONAL_SIZE = 36
LATTICE_CHANNELS = 3
LATTICE_CELLS = WINDOW_SIZE * WINDOW_SIZE
OBS_SIZE = PERSONAL_SIZE + LATTICE_CHANNELS * LATTICE_CELLS
NEIGHBOUR_RANGE = WINDOW_RADIUS + 0.5
ABSENT_NEIGHBOUR = (1.0, 1.0, 0.0, 0.0)


class ObsLayout(NamedTuple):
    """Where the parts of an observation live.

    :param personal: slice of the 36 personal values
    :param lattice: slice of the 243 lattice values
    :param lattice_shape: ``(channels, rows, cols)`` for ``obs[lattice].reshape(lattice_shape)``
    """

    personal: slice
    lattice: slice
    lattice_shape: tuple[int, int, int]


OBS_LAYOUT = ObsLayout(
    personal=slice(0, PERSONAL_SIZE),
    lattice=slice(PERSONAL_SIZE, OBS_SIZE),
    lattice_shape=(LATTICE_CHANNELS, WINDOW_SIZE, WINDOW_SIZE),
)

_DIRECTIONS = np.ascontiguousarray(ACTION_DIRECTIONS)


def build_observations(world: World, expert: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Observations of all agents and their clearances (fresh arrays each call).

    :param world: the world after the step (or reset)
    :param expert: ``(N,)`` int64 expert actions at the current positions
    :return: ``obs`` ``(N, 279)`` float32 and ``min_gap`` ``(N,)``: the smallest surface-to-surface
        gap (cells) between each disc and another disc or a blocked cell / the border within the
        9x9 window (``inf`` when there is none), which the collision-force reward uses
    """
    n = world.n_agents
    tables = world.tables
    obs = np.empty((n, OBS_SIZE), dtype=np.float32)
    min_gap = np.empty(n)
    _kernels.observe(
        world.pos,
        world.vel,
        world.last_action,
        world.target_cells,
        world.on_target,
        expert,
        world.field_moves,
        tables.cell_index,
        tables.move_mask,
        tables.windows,
        tables.ray_runs,
        _DIRECTIONS,
        tables.size,
        tables.diag,
        world.max_speed,
        world.radius,
        obs,
        min_gap,
    )
    return obs, min_gap
