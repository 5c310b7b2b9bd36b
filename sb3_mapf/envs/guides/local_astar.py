"""The ``local-astar`` guide: the paper's "A* ... the best local path planning", replanned every step.

Each agent plans on its own 9x9 window with the cells the agents it sees cover (and are heading to)
blocked and the rest of the team unknown; beyond the window it trusts the static distance field (the
``astar`` guide's).
"""

from __future__ import annotations

import numpy as np

from sb3_mapf.envs.guides import local_astar_kernels
from sb3_mapf.envs.world import World

__all__ = ["local_actions"]


def local_actions(world: World) -> np.ndarray:
    """The first move of each agent's best local path (the ``local-astar`` guide).

    Agent ``i`` knows its window only: the 9x9 cells around its own cell (the observation's lattice)
    and the agents whose centre's cell lies in it (the lattice's agent channel), at the positions
    the observations see (:attr:`World.seen_pos`). A visible agent *covers* every cell its disc
    overlaps by more than ``EPS``: its centre's cell and those of the 8 around it whose square is
    closer than ``agent_radius`` to its centre (at most 4 cells, as ``2 r < 1``), and, when it moved
    in the last step, the cell it is heading to: that of its seen centre plus its last displacement
    (:attr:`World.vel`, which the observation's neighbour velocity shows); ``i``'s own cell is never
    covered. The search is a shortest path (octile costs, the map's allowed moves: no corner
    cutting past walls, and the same rule for covered cells: a diagonal move only when neither
    orthogonal cell it passes is covered) from ``i``'s cell through the free, uncovered window cells
    to a goal: an open cell on the window's border, where leaving costs the static field's distance
    from that cell to the target, or the target cell at 0 when it lies in the window. The action is the first
    move of the best path (ties: lowest action), 0 when no path exists or on target. As in the
    ``astar`` guide (:func:`~sb3_mapf.envs.guides.astar.expert_actions`), when a wall would shorten
    that move or the agent is in its target cell but not on target, the action of least continuous
    potential is taken instead, with the window's path costs, never toward a covered cell nor
    diagonally past one.

    With nothing covered the window's costs are the static field's, bit for bit, and the action is
    the ``astar`` guide's. O(window) per agent and step, plus the visible agents. Like the ``astar``
    guide it judges each agent where its choice will act (:meth:`World.acting_positions`).

    :param world: the world at the current state
    :return: ``(N,)`` int64 actions
    """
    out = np.empty(world.n_agents, dtype=np.int64)
    tables = world.tables
    at = world.acting_positions() if world.action_delay[1] > 0 else world.seen_pos
    local_astar_kernels.local_actions(
        np.ascontiguousarray(at, dtype=np.float64),
        np.ascontiguousarray(world.seen_pos, dtype=np.float64),
        np.ascontiguousarray(world.vel, dtype=np.float64),
        world.target_cells,
        world.on_target,
        world.field_moves,
        tables.cell_index,
        tables.move_mask,
        world.moves,
        tables.padded,
        tables.pad,
        world.radius,
        *world.buckets,
        world.pairwise,
        out,
    )
    return out
