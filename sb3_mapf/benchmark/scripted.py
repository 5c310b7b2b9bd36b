"""Scripted policies of the comparison: no learning, evaluated through the same path as the models.

* ``astar``: the A* expert followed blindly: the first move of each agent's own shortest path,
  ignoring the other agents (what the observation's expert one-hot shows with the env's default
  ``guide="astar"``).
* ``yield``: the yield guide followed: that move made safe against the agents each agent sees
  (:func:`~sb3_mapf.envs.guides.yield_guide.yield_actions`; the one-hot with ``guide="yield"``).
* ``local-astar``: the local A* expert followed: A* around the robots each robot sees, replanned
  every step (the paper's expert, :mod:`~sb3_mapf.envs.guides.local_astar`; the one-hot with
  ``guide="local-astar"``).
* ``random``: uniformly random actions (seeded per episode).

Each is registered in :data:`sb3_mapf.methods.METHODS` by its factory ``make_policy(seed)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_mapf.envs.guides import GUIDES, guide_actions
from sb3_mapf.envs.observation import OBS_LAYOUT

__all__ = ["ExpertPolicy", "RandomPolicy", "astar_policy", "local_astar_policy", "yield_policy"]

# Where the expert's one-hot action sits in the observation (sb3_mapf.envs.layout).
EXPERT_SLICE = OBS_LAYOUT.expert


class ExpertPolicy:
    """Follow a guide: the A* expert blindly, or the yield guide.

    After ``reset(env, seed)`` on a ``mapf_v0`` env the actions come from the env's world,
    whatever guide its observations show; without it (another env, or no reset hook) they are
    the one-hot of the observation (``OBS_LAYOUT.expert``), i.e. the env's own guide.

    :param guide: one of :data:`~sb3_mapf.envs.guides.GUIDES`: ``"astar"`` (the first move of each
        agent's own shortest path), ``"yield"`` or ``"local-astar"``
    """

    def __init__(self, guide: str = "astar") -> None:
        if guide not in GUIDES:
            raise ValueError(f"guide must be one of {list(GUIDES)}, got {guide!r}")
        self.guide = self.name = guide
        self.world: Any = None
        self.agents: list[str] = []

    def reset(self, env: Any, seed: int) -> None:
        raw = env.unwrapped if hasattr(env, "unwrapped") else env
        self.world = getattr(raw, "world", None)
        self.agents = list(getattr(raw, "possible_agents", []))

    def __call__(self, obs: dict[str, np.ndarray]) -> dict[str, int]:
        if self.world is None:
            return {a: int(np.argmax(np.asarray(o)[EXPERT_SLICE])) for a, o in obs.items()}
        actions = guide_actions(self.world, self.guide)
        return {a: int(actions[i]) for i, a in enumerate(self.agents) if a in obs}


class RandomPolicy:
    """Uniformly random actions over ``n_actions``; reseeded at every episode for reproducibility.

    :param seed: base seed; episode reset with seed ``s`` draws from ``default_rng([seed, s])``
    :param n_actions: size of the Discrete action space
    """

    name = "random"

    def __init__(self, seed: int = 0, n_actions: int = 9) -> None:
        self.seed = seed
        self.n_actions = n_actions
        self.rng = np.random.default_rng(seed)

    def reset(self, env: Any, seed: int) -> None:
        self.rng = np.random.default_rng([self.seed, seed])

    def __call__(self, obs: dict[str, np.ndarray]) -> dict[str, int]:
        return {a: int(self.rng.integers(self.n_actions)) for a in obs}


def astar_policy(seed: int = 0) -> ExpertPolicy:
    """The ``astar`` method: the A* expert followed blindly (deterministic, ``seed`` unused)."""
    return ExpertPolicy("astar")


def yield_policy(seed: int = 0) -> ExpertPolicy:
    """The ``yield`` method: the yield guide followed (deterministic, ``seed`` unused)."""
    return ExpertPolicy("yield")


def local_astar_policy(seed: int = 0) -> ExpertPolicy:
    """The ``local-astar`` method: the local A* expert followed (deterministic, ``seed`` unused)."""
    return ExpertPolicy("local-astar")
