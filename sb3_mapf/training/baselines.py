"""Baselines for the side-by-side comparison, all evaluated through the same path.

* ``astar``: the A* expert followed blindly (scripted, no learning): the first move of each
  agent's own shortest path, ignoring the other agents (what ``personal[7:16]`` of the
  observation shows with the env's default ``guide="astar"``).
* ``yield``: the yield guide followed (scripted, no learning): that move made safe against the
  agents each agent sees (:meth:`~sb3_mapf.envs.world.World.yield_actions`; the one-hot of the
  observation with ``guide="yield"``).
* ``random``: uniformly random actions (seeded per episode).
* ``ppo`` / ``dqn``: SB3 PPO and DQN with parameter sharing through SuperSuit, the usual
  PettingZoo + SB3 recipe: one network for all agents, trained on the same vec env
  (every slot is an agent) with no central critic.
* ``ddpg`` / ``td3``: *independent* parameter-shared DDPG / TD3: exactly MADDPG / MATD3
  (same actor, same critic widths, same buffer and updates) except that each agent's
  critic sees only its own observation and action (:class:`IndependentCritic`).
* ``maddpg`` (paper scheme: Gaussian noise + argmax), ``maddpg_gumbel`` (Gumbel-softmax),
  ``matd3``: the central-critic algorithms.

Every learner gets the same ``total_timesteps``, which all of them count in agent-steps
(vec-env slots) on the same vec env, so the environment-step budgets are equal.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from sb3_mapf.envs.mapf_v0 import GUIDES
from sb3_mapf.envs.observation import OBS_LAYOUT
from sb3_mapf.maddpg.policies import CentralCritic, MATD3Policy

__all__ = [
    "ExpertPolicy",
    "IndependentCritic",
    "IndependentPolicy",
    "LEARNED_METHODS",
    "RandomPolicy",
    "SCRIPTED_METHODS",
    "load_model",
    "make_scripted_policy",
]

SCRIPTED_METHODS = ("astar", "yield", "random")
LEARNED_METHODS = ("ppo", "dqn", "ddpg", "td3", "maddpg", "maddpg_gumbel", "matd3")

# Where the expert's one-hot action sits in the observation (see sb3_mapf.envs.layout).
EXPERT_SLICE = OBS_LAYOUT.expert


class ExpertPolicy:
    """Follow a guide: the A* expert blindly, or the yield guide.

    After ``reset(env, seed)`` on a ``mapf_v0`` env the actions come from the env's world,
    whatever guide its observations show; without it (another env, or no reset hook) they are
    the one-hot of the observation (``personal[7:16]``), i.e. the env's own guide.

    :param guide: ``"astar"`` (the first move of each agent's own shortest path) or ``"yield"``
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
        actions = self.world.expert_actions()
        if self.guide == "yield":
            actions = self.world.yield_actions(actions)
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


def make_scripted_policy(name: str, seed: int = 0) -> Any:
    """``"astar"`` / ``"yield"`` → :class:`ExpertPolicy`, ``"random"`` → :class:`RandomPolicy`."""
    if name in GUIDES:
        return ExpertPolicy(name)
    if name == "random":
        return RandomPolicy(seed)
    raise ValueError(f"unknown scripted policy {name!r}; allowed: {', '.join(SCRIPTED_METHODS)}")


class IndependentCritic(CentralCritic):
    """Per-agent critic ``Q(o_i, a_i)``: same widths as the central critic, no other agent's input.

    Drop-in for :class:`~sb3_mapf.maddpg.policies.CentralCritic` (same call signature and
    ``(B, N)`` outputs), so the MADDPG/MATD3 update runs unchanged: that is what makes the
    comparison "central critic vs. not" and nothing else.
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        n_agents: int,
        net_arch: list[int],
        activation_fn: type[th.nn.Module] = th.nn.ReLU,
        n_critics: int = 2,
    ) -> None:
        # built as a 1-agent central critic: input obs_dim + action_dim
        super().__init__(obs_dim, action_dim, 1, net_arch, activation_fn, n_critics)
        self.n_agents = n_agents

    def joint_input(
        self, obs: th.Tensor, actions: th.Tensor, ego_actions: th.Tensor | None = None
    ) -> th.Tensor:
        """Each agent's own block only: ``(B, N, obs_dim + action_dim)``."""
        return th.cat([obs, actions if ego_actions is None else ego_actions], dim=-1)


class IndependentPolicy(MATD3Policy):
    """:class:`~sb3_mapf.maddpg.policies.MATD3Policy` with :class:`IndependentCritic` critics."""

    critic_class = IndependentCritic


def load_model(path: str | Path, algo: str | None = None) -> Any:
    """Load a saved model: MADDPG/MATD3 (``algo``, or each tried in turn), or SB3 PPO/DQN.

    :param path: the ``.zip``
    :param algo: ``maddpg``, ``matd3``, ``ppo``, ``dqn`` (also the benchmark's ``ddpg``, ``td3``,
        ``maddpg_gumbel``); ``None`` tries MADDPG then MATD3
    """
    from stable_baselines3 import DQN, PPO

    from sb3_mapf import MADDPG, MATD3

    classes: dict[str, Any] = {
        "maddpg": MADDPG,
        "maddpg_gumbel": MADDPG,
        "ddpg": MADDPG,
        "matd3": MATD3,
        "td3": MATD3,
        "ppo": PPO,
        "dqn": DQN,
    }
    if algo is not None:
        if algo not in classes:
            raise ValueError(f"unknown algorithm {algo!r}; allowed: {', '.join(classes)}")
        return classes[algo].load(str(path), device="cpu")
    errors = []
    for cls in (MADDPG, MATD3):
        try:
            return cls.load(str(path), device="cpu")
        except Exception as exc:  # noqa: BLE001 - report all attempts together below
            errors.append(f"{cls.__name__}: {exc}")
    raise ValueError(f"could not load {path} as MADDPG or MATD3 ({'; '.join(errors)}); pass --algo")
