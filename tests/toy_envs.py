"""Tiny homogeneous PettingZoo ParallelEnvs for the algorithm and vec-env tests.

``ToyParallelEnv``: N agents on a line, each must reach its own target. Observation (float32)::

    [tag, agent_index, step, position, target, 0 ...]   (obs_dim >= 5)

``tag`` is a plain attribute settable through the vec env (``set_attr("tag", c)``) so tests can make
observations say which copy and which agent they come from. Rewards are per agent:
``-|position - target|`` (plus 1 on the step an agent reaches its target). The episode terminates for
all when every agent is within 0.5 of its target, and is truncated at ``max_steps``.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv


class ToyParallelEnv(ParallelEnv):
    metadata = {"name": "toy_v0", "render_modes": []}

    def __init__(
        self,
        n_agents: int = 3,
        obs_dim: int = 6,
        action: str = "discrete",
        max_steps: int = 8,
        terminate: bool = True,
        drop_agent_at: int | None = None,
        render_mode: str | None = None,
    ):
        self.n_agents = n_agents
        self.obs_dim = obs_dim
        self.action = action
        self.max_steps = max_steps
        self.terminate = terminate
        self.drop_agent_at = drop_agent_at
        self.render_mode = render_mode
        self.possible_agents = [f"agent_{i}" for i in range(n_agents)]
        self.agents: list[str] = []
        self.tag = 0.0
        self.configured: dict = {}
        self.reset_count = 0
        self.np_random = np.random.default_rng()

    @functools.cache  # noqa: B019 - spaces must be the same object per agent
    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-100.0, 100.0, shape=(self.obs_dim,), dtype=np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space:
        if self.action == "discrete":
            return spaces.Discrete(3)  # 0 left, 1 stay, 2 right
        return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def configure(self, **kwargs) -> dict:
        self.configured.update(kwargs)
        return dict(self.configured)

    def _obs(self, i: int) -> np.ndarray:
        obs = np.zeros(self.obs_dim, dtype=np.float32)
        obs[:5] = (self.tag, i, self.t, self.pos[i], self.target[i])
        return obs

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        self.reset_count += 1
        self.last_options = options
        self.agents = list(self.possible_agents)
        self.t = 0
        self.pos = self.np_random.integers(-3, 4, size=self.n_agents).astype(np.float64)
        self.target = self.np_random.integers(-3, 4, size=self.n_agents).astype(np.float64)
        obs = {a: self._obs(i) for i, a in enumerate(self.agents)}
        return obs, {a: {} for a in self.agents}

    def step(self, actions: dict):
        self.t += 1
        rewards = {}
        for i, agent in enumerate(self.agents):
            act = actions[agent]
            move = (
                float(int(act) - 1)
                if self.action == "discrete"
                else float(np.clip(np.asarray(act)[0], -1, 1))
            )
            was_far = abs(self.pos[i] - self.target[i]) >= 0.5
            self.pos[i] += move
            dist = abs(self.pos[i] - self.target[i])
            rewards[agent] = -dist + (1.0 if was_far and dist < 0.5 else 0.0)
        all_there = bool(np.all(np.abs(self.pos - self.target) < 0.5))
        terminated = self.terminate and all_there
        truncated = (not terminated) and self.t >= self.max_steps
        obs = {a: self._obs(i) for i, a in enumerate(self.agents)}
        terms = {a: terminated for a in self.agents}
        truncs = {a: truncated for a in self.agents}
        infos = {a: {"dist": float(abs(self.pos[i] - self.target[i]))} for i, a in enumerate(self.agents)}
        if self.drop_agent_at is not None and self.t >= self.drop_agent_at:
            self.agents = self.agents[1:]
            obs.pop(self.possible_agents[0])
        elif terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos


class HeterogeneousEnv(ToyParallelEnv):
    """Agent 1 observes one value more than the others: not parameter-shareable."""

    def observation_space(self, agent: str) -> spaces.Box:
        extra = 1 if agent == "agent_1" else 0
        return spaces.Box(-100.0, 100.0, shape=(self.obs_dim + extra,), dtype=np.float32)


def toy_env(**kwargs) -> ToyParallelEnv:
    return ToyParallelEnv(**kwargs)
