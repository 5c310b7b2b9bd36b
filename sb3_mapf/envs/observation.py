"""The 279-value observation: 36 personal values + three 9x9 lattice maps (paper §4, Fig. 6).

Personal vector (indices into the observation):

====== ==============================================================================
index  content
====== ==============================================================================
0-1    position (x, y) / (map width, map height)
2-3    velocity = last step's actual displacement / max_speed
4-5    vector to own target centre / map diagonal
6      distance to own target centre / map diagonal
7-15   expert action, one-hot over the 9 actions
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

from sb3_mapf.envs.actions import ACTION_DIRECTIONS, N_ACTIONS
from sb3_mapf.envs.world import RAY_CAP, WINDOW_RADIUS, WINDOW_SIZE, World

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

_CH_AGENTS = PERSONAL_SIZE + LATTICE_CELLS
_CH_TARGET = PERSONAL_SIZE + 2 * LATTICE_CELLS
_ONE_HOT = np.eye(N_ACTIONS)


def build_observations(world: World, expert: np.ndarray) -> np.ndarray:
    """Observations of all agents, ``(N, 279)`` float32 (a fresh array each call).

    :param world: the world after the step (or reset)
    :param expert: ``(N,)`` expert actions at the current positions
    """
    n = world.n_agents
    tables = world.tables
    diag = tables.diag
    speed = world.max_speed
    cells = world.cells
    col, row = cells[:, 0], cells[:, 1]
    obs = np.zeros((n, OBS_SIZE), dtype=np.float32)

    personal = np.empty((n, PERSONAL_SIZE))
    personal[:, 0:2] = world.pos / tables.size
    personal[:, 2:4] = world.vel / speed
    personal[:, 4:6] = world.to_target / diag
    personal[:, 6] = world.target_dist / diag
    personal[:, 7:16] = _ONE_HOT[expert]
    personal[:, 16] = world.path_to_go() / diag
    personal[:, 17:19] = ACTION_DIRECTIONS[world.last_action]
    personal[:, 19] = world.on_target
    personal[:, 20:28] = world.ray_distances() / RAY_CAP
    personal[:, 28:36] = ABSENT_NEIGHBOUR * 2
    if n > 1:
        delta = world.pair_delta
        visible = (np.abs(delta) < NEIGHBOUR_RANGE).all(axis=2)
        visible[world._eye] = False
        if visible.any():
            dist = np.where(visible, world.pair_dist, np.inf)
            order = np.argsort(dist, axis=1, kind="stable")[:, :2]
            for k in range(min(2, n - 1)):
                j = order[:, k]
                seen = visible[world._arange, j]
                if seen.any():
                    i = np.nonzero(seen)[0]
                    jj = j[i]
                    base = 28 + 4 * k
                    personal[i, base : base + 2] = delta[i, jj] / NEIGHBOUR_RANGE
                    personal[i, base + 2 : base + 4] = (world.vel[jj] - world.vel[i]) / speed
    obs[:, :PERSONAL_SIZE] = personal

    # Lattice channel 0: obstacles, straight from the per-cell window table.
    obs[:, PERSONAL_SIZE:_CH_AGENTS] = tables.windows[row, col]
    r = WINDOW_RADIUS
    # Channel 1: other agents' cells.
    if n > 1:
        cd = cells[None, :, :] - cells[:, None, :]  # [i, j] = cell_j - cell_i
        inwin = (np.abs(cd) <= r).all(axis=2)
        inwin[world._eye] = False
        ii, jj = np.nonzero(inwin)
        if len(ii):
            obs[ii, _CH_AGENTS + (cd[ii, jj, 1] + r) * WINDOW_SIZE + cd[ii, jj, 0] + r] = 1.0
    # Channel 2: expert path (0.5) then own target (1.0, projected onto the border).
    width = world.grid_map.width
    path = world.field_path[world._arange, row * width + col]  # (N, K) flat cells
    dr = path // width - row[:, None]
    dc = path % width - col[:, None]
    inside = (np.abs(dr) <= r) & (np.abs(dc) <= r)
    pi, pk = np.nonzero(inside)
    obs[pi, _CH_TARGET + (dr[pi, pk] + r) * WINDOW_SIZE + dc[pi, pk] + r] = 0.5
    toff = world.target_cells - cells
    reach = np.abs(toff).max(axis=1)
    far = reach > r
    if far.any():
        scaled = np.rint(toff[far] * (r / reach[far])[:, None]).astype(np.intp)
        toff = toff.copy()
        toff[far] = scaled
    obs[world._arange, _CH_TARGET + (toff[:, 1] + r) * WINDOW_SIZE + toff[:, 0] + r] = 1.0
    return obs
