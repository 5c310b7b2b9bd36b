"""The 279-value observation: 36 personal values + three 9x9 lattice maps (paper §4, Fig. 6).

The layout has one home, :mod:`sb3_mapf.envs.layout` (``OBS_LAYOUT.<part>`` is each part's slice);
this table is generated from it (``layout.personal_table()``, a test keeps them equal).

Personal vector (indices into the observation):

===== =================== ============================================================================
index part                content
===== =================== ============================================================================
0-1   position            position (x, y) / (map width, map height)
2-3   velocity            velocity = last step's actual displacement / max_speed
4-5   target_vector       vector to own target centre / map diagonal
6     target_distance     distance to own target centre / map diagonal
7-15  expert              the env's ``guide`` action (blind A* or yield), one-hot over the 9 actions
16    path_to_go          expert path length to go (cells, from the agent's cell) / map diagonal
17-18 commanded_direction last *commanded* direction (unit vector; differs from velocity when blocked)
19    on_target           on-target flag (1.0 / 0.0)
20-27 rays                free run along the moves E, NE, N, NW, W, SW, S, SE, capped at 4 cells, / 4
28-31 neighbour_1         nearest visible other agent: (dx, dy) / 4.5, (dvx, dvy) / max_speed
32-35 neighbour_2         second nearest visible other agent, same layout
===== =================== ============================================================================

"Visible" = centre within 4.5 cells on both axes (the lattice window); an absent
neighbour reads ``(1, 1, 0, 0)``, which a visible one cannot (its |dx| / 4.5 < 1).

Lattice ``(3, 9, 9)`` centred on the agent's cell, ``lattice[c, i, j]`` is the cell
``(col + j - 4, row + i - 4)``: **i counts upward** (row 0 of the lattice is the bottom,
like the grid), so flip vertically to display. Channels (``OBS_LAYOUT.lattice_obstacles``,
``lattice_agents``, ``lattice_target``): 0 obstacles (outside the map = 1); 1 cells holding
another agent's centre; 2 own target (1.0; when outside the window it is projected onto the
window border along the line to it) and the next cells of the expert path inside the window (0.5).
"""

from __future__ import annotations

import numpy as np

from sb3_mapf.envs.actions import ACTION_DIRECTIONS
from sb3_mapf.envs.layout import OBS_LAYOUT, OBS_SIZE, PERSONAL_SIZE, ObsLayout
from sb3_mapf.envs.observation import kernels
from sb3_mapf.envs.world import World

__all__ = ["OBS_LAYOUT", "OBS_SIZE", "PERSONAL_SIZE", "ObsLayout", "build_observations"]

_DIRECTIONS = np.ascontiguousarray(ACTION_DIRECTIONS)


def build_observations(world: World, expert: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Observations of all agents and their clearances (fresh arrays each call).

    :param world: the world after the step (or reset)
    :param expert: ``(N,)`` int64 expert actions at the current positions
    :return: ``obs`` ``(N, OBS_SIZE)`` float32 and ``min_gap`` ``(N,)``: the smallest surface-to-surface
        gap (cells) between each disc and the nearest other disc (anywhere on the map) or the
        nearest blocked cell / border cell within the 9x9 window (``inf`` when there is neither),
        which the collision-force reward uses
    """
    n = world.n_agents
    tables = world.tables
    obs = np.empty((n, OBS_SIZE), dtype=np.float32)
    min_gap = np.empty(n)
    kernels.observe(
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
        *world.buckets,
        world.pairwise,
        obs,
        min_gap,
    )
    return obs, min_gap
