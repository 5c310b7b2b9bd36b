"""The guides: what the observation's expert one-hot shows, and the shields that make actions safe.

* ``"astar"`` (:mod:`~sb3_mapf.envs.guides.astar`): the first move of the agent's own shortest path,
  blind to the other agents (the paper).
* ``"yield"`` (:mod:`~sb3_mapf.envs.guides.yield_guide`): that move made safe against the agents the
  agent sees, a decentralized rule under which agents that all follow it never collide.
* ``"local-astar"`` (:mod:`~sb3_mapf.envs.guides.local_astar`): the first move of a shortest path
  replanned every step inside the agent's 9x9 window around the agents it sees, the static field
  beyond (the paper's "best local path planning").

A shield executes proposed actions made safe: ``"yield"`` is the yield rule with the agents' own
actions as the proposed moves; ``"pibt"`` (:mod:`~sb3_mapf.envs.guides.pibt_shield`) turns each agent's
action or per-action scores into a ranking of its moves and lets PIBT pick grid moves the robots run
from cell centre to cell centre. A new guide or shield is one module here and one entry below.
"""

from __future__ import annotations

import numpy as np

from sb3_mapf.envs.guides import astar, local_astar, yield_guide
from sb3_mapf.envs.guides.pibt_shield import PhysicsOptions, PibtShield
from sb3_mapf.envs.world import World

__all__ = ["GUIDES", "SHIELDS", "guide_actions", "shield_actions", "shield_state"]

#: Values of ``mapf_v0``'s ``guide`` argument (what the observation's expert one-hot shows).
GUIDES = ("astar", "yield", "local-astar")
#: Safety shields understood by ``mapf_v0(shield=...)``.
SHIELDS = ("yield", "pibt")


def guide_actions(world: World, guide: str) -> np.ndarray:
    """The guide's action per agent at the world's current state (what the observation shows).

    :param world: the world
    :param guide: one of :data:`GUIDES`
    """
    # module attributes, looked up per call: a test can put a reference implementation in their place
    if guide == "local-astar":
        return local_astar.local_actions(world)
    expert = astar.expert_actions(world)
    if guide == "yield":
        return yield_guide.yield_actions(world, expert)
    return expert


def shield_state(shield: str | None, physics: PhysicsOptions) -> PibtShield | None:
    """The state a stateful shield keeps across the steps of an episode (``reset`` it with the world),
    ``None`` for a stateless one.

    :param shield: ``None`` or one of :data:`SHIELDS`
    :param physics: the env's physics options, which the shield may refuse
    :raises ValueError: when the shield cannot guarantee safety under that physics
    """
    return PibtShield(physics) if shield == "pibt" else None


def shield_actions(
    world: World,
    shield: str,
    actions: np.ndarray,
    scores: np.ndarray | None = None,
    state: PibtShield | None = None,
) -> np.ndarray:
    """The ``actions`` ``(N,)`` the shield lets the agents execute, from the state before the move.

    :param world: the world
    :param shield: one of :data:`SHIELDS`
    :param actions: the proposed int64 actions (``-1`` where ``scores`` propose instead)
    :param scores: ``(N, 9)`` per-action scores, for a shield whose state is ``scored``
    :param state: the shield's :func:`shield_state`, for a stateful shield
    """
    if shield == "yield":
        return yield_guide.yield_actions(world, actions)
    if shield == "pibt":
        if state is None:
            raise ValueError("shield='pibt' keeps a state across steps: pass state=shield_state('pibt', ...)")
        return state.actions(world, actions, scores)
    raise ValueError(f"shield must be None or one of {list(SHIELDS)}, got {shield!r}")
