"""The ``yield`` guide: each agent's expert move made safe against the agents it sees.

A decentralized rule (docstring of :func:`yield_actions`): under it, agents that all follow it never
collide. The env shows it as the guide (``guide="yield"``) and executes it as a shield
(``shield="yield"``, the agents' own actions as the proposed moves).
"""

from __future__ import annotations

import math

import numpy as np

from sb3_mapf.envs.actions import ACTION_OFFSETS
from sb3_mapf.envs.guides import yield_kernels
from sb3_mapf.envs.world import World

__all__ = ["YIELD_BACKOFF", "YIELD_BACKOFF_RANGE", "yield_actions"]

#: Back-off weight and range (cells) of the ``yield`` guide (measured in
#: docs/journal/2026-12-13-yield-guide-recipe.md).
YIELD_BACKOFF = 0.8
YIELD_BACKOFF_RANGE = 2.5


def yield_actions(
    world: World,
    expert: np.ndarray,
    backoff: float = YIELD_BACKOFF,
    backoff_range: float = YIELD_BACKOFF_RANGE,
) -> np.ndarray:
    """The expert's moves made safe against the other agents each agent sees (the ``yield`` guide).

    A decentralized rule: agent ``i`` uses only its own expert move and distance field and the
    positions and last displacements of the agents inside its 9x9 window, all of which its
    observation holds. Pairs are ranked by position (the one further right, then further up,
    has priority), which both agents of a pair see alike. Agent ``i`` may end its step at
    ``p'`` only if no wall shortens the move and, for every visible agent ``j`` at ``p_j``,
    ``|p' - p_j| >= 2 r + m`` with ``m = max_speed`` when ``j`` has priority and moved last step
    (it may come closer by that much) or when ``j`` does not and ``i`` itself stood still
    (a restarting agent gives way), else ``m = 0``. Staying is always allowed. If every agent
    follows the rule no two discs ever overlap (the pair cases are checked in the tests), so
    there is no collision of any kind. An agent takes its expert move when that is allowed;
    otherwise the allowed move (or stay) of least potential ``min_n |p' - centre(n)| + distance(n)``
    where an off-target agent subtracts ``backoff`` x the distance from ``p'`` to the nearest
    agent of priority within ``backoff_range`` cells, so that in a head-on meeting the lower
    one backs out of the way instead of both waiting for ever.

    **With robot dynamics** (:attr:`World.dynamic`: an acceleration limit or a delay) a choice acts
    late and a ``stop`` does not stop at once, so the rule compares futures instead of end
    positions: the *future* of an action (:meth:`World.futures`) is the agent's positions at the ends
    of the next :attr:`World.horizon` steps when it executes its queued actions, then the action, then
    ``stop`` until it stands still; its *fallback* is the future of ``stop``. Of each pair, one
    agent, the *carrier*, may choose an action only if its future keeps ``2 r`` from all 9
    futures of the other at every step end; the other only if its future keeps ``2 r`` from the
    carrier's fallback. The carrier is the lower agent while the higher one is under way (its
    drive moves or its queue holds a move), else the higher one. No wall may shorten a
    future. Invariant: no two fallbacks ever come within ``2 r`` (true at rest at the start),
    and every allowed choice keeps it, so under the rule no two discs overlap and no wall is hit,
    whatever the delays and the limit: the margin is the stopping distance
    ``v^2 / (2 max_accel)`` and the delay's ``d * v`` of both agents, computed, not bounded. The
    rule then reads, besides positions, the neighbours' drive velocities and queued commands
    (what robots that broadcast their commands share). The expert move it starts from is the
    one at the position where the choice will act (:meth:`World.acting_positions`), and the potential
    is taken there too.

    :param world: the world at the current state
    :param expert: ``(N,)`` the proposed moves: the expert actions at the current positions
        (:func:`~sb3_mapf.envs.guides.astar.expert_actions`), or a shield's proposed actions
    :param backoff: weight of the back-off term (0 turns it off)
    :param backoff_range: cells within which an agent of priority counts for the back-off term
    :return: ``(N,)`` int64 actions
    """
    out = np.empty(world.n_agents, dtype=np.int64)
    tables = world.tables
    expert = np.ascontiguousarray(expert, dtype=np.int64)
    if world.dynamic:
        fut, wall = world.futures()
        busy = (world.drive_vel != 0.0).any(axis=1) | (
            (world.queue != 0) & (np.arange(world.queue.shape[1]) < world.delays[:, None])
        ).any(axis=1)
        # two futures can meet only within 2 r + both agents' travel (at most sqrt 2 s per step)
        reach = 2.0 * world.radius + 2.0 * math.sqrt(2.0) * world.max_speed * world.horizon
        yield_kernels.yield_actions_dynamic(
            world.seen_pos,
            busy,
            world.on_target,
            expert,
            fut,
            wall,
            world.delays,
            world.field_moves,
            tables.cell_index,
            tables.move_mask,
            ACTION_OFFSETS,
            world.radius,
            reach,
            float(backoff),
            float(backoff_range),
            *world.buckets,
            world.grid_map.width,
            world.pairwise,
            out,
        )
        return out
    yield_kernels.yield_actions(
        world.seen_pos,
        world.vel,
        world.on_target,
        expert,
        world.field_moves,
        tables.cell_index,
        tables.move_mask,
        ACTION_OFFSETS,
        world.moves,
        tables.padded,
        tables.pad,
        world.radius,
        world.max_speed,
        float(backoff),
        float(backoff_range),
        *world.buckets,
        world.pairwise,
        out,
    )
    return out
