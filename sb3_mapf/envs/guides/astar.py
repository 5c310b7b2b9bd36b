"""The ``astar`` guide: the first move of each agent's own shortest path, blind to the other agents."""

from __future__ import annotations

import numpy as np

from sb3_mapf.envs.actions import ACTION_OFFSETS
from sb3_mapf.envs.guides import astar_kernels
from sb3_mapf.envs.world import World

__all__ = ["expert_actions"]


def expert_actions(world: World, at: np.ndarray | None = None) -> np.ndarray:
    """The expert's action for each agent where its choice will act (:meth:`World.acting_positions`:
    where it is seen, :attr:`World.seen_pos`, unless its actions are delayed), or at ``at`` ``(N, 2)``
    (on target judged there too).

    The grid expert's move from the agent's cell (``TargetField.action``) when the agent's
    square can make it. Otherwise (the square pokes into a neighbouring row or column
    beside a wall, or the agent is in its target cell but not yet on target) the action
    whose wall-resolved result minimises the continuous potential
    ``min_n |p - centre(n)| + distance(n)`` over the cell and its allowed neighbours
    (ties: lowest action index), among the moves no wall shortens; a wall-sliding move
    only when no free move makes progress. ``0`` once on target.

    :param world: the world at the current state
    :param at: ``(N, 2)`` positions to judge from instead (``None``: where the choices will act)
    :return: ``(N,)`` int64 actions
    """
    out = np.empty(world.n_agents, dtype=np.int64)
    tables = world.tables
    on_target = world.on_target
    if at is None and world.action_delay[1] > 0:
        at = world.acting_positions()
    if at is None:
        at = world.seen_pos
    else:
        at = np.ascontiguousarray(at, dtype=np.float64)
        d = world.target_pos - at
        on_target = (d * d).sum(axis=1) <= world.goal_tolerance**2
    astar_kernels.expert_actions(
        at,
        world.target_cells,
        on_target,
        world.field_moves,
        tables.cell_index,
        tables.move_mask,
        ACTION_OFFSETS,
        world.moves,
        tables.padded,
        tables.pad,
        world.radius,
        out,
    )
    return out
