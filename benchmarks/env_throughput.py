"""Agent-steps per second of mapf_v0, raw and through the SuperSuit SB3 pipeline, beside its peers.

For 3, 4, 6, 8 agents, in one run:

- ``mapf raw``: ``parallel_env.step`` in a loop (env1 and env5);
- ``mapf vec``: ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1(..., base_class="stable_baselines3")``
- ``mpe2 vec``: mpe2 ``simple_spread_v3`` (discrete actions) through the same pipeline;
- ``ceiling``: a do-nothing ParallelEnv with the same spaces through the same pipeline.

Random actions, auto-reset, best of ``--repeats`` timings (the machine is shared). Ratios
are what to compare; absolute figures depend on the machine.

Usage: ``python benchmarks/env_throughput.py [--steps 2000] [--copies 8] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import supersuit as ss
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sb3_mapf.envs import mapf_v0


class NullEnv(ParallelEnv):
    """Does nothing, with mapf_v0's spaces and episode length: the pipeline's ceiling."""

    metadata = {"name": "null_v0", "render_modes": []}

    def __init__(self, n_agents: int, max_steps: int = 200) -> None:
        self.possible_agents = [f"agent_{i}" for i in range(n_agents)]
        self.render_mode = None
        self.max_steps = max_steps
        self._obs_space = spaces.Box(-np.inf, np.inf, (279,), np.float32)
        self._act_space = spaces.Discrete(9)
        self._t = 0

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    def _obs(self):
        obs = np.zeros((len(self.possible_agents), 279), dtype=np.float32)
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def reset(self, seed=None, options=None):
        self.agents = list(self.possible_agents)
        self._t = 0
        return self._obs(), {a: {} for a in self.agents}

    def step(self, actions):
        self._t += 1
        done = self._t >= self.max_steps
        out = (
            self._obs(),
            dict.fromkeys(self.agents, 0.0),
            dict.fromkeys(self.agents, False),
            dict.fromkeys(self.agents, done),
            {a: {} for a in self.agents},
        )
        if done:
            self.agents = []
        return out


def vec_rate(make, copies: int, steps: int, repeats: int) -> float:
    venv = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(make()), copies, num_cpus=0, base_class="stable_baselines3"
    )
    venv.reset()
    rng = np.random.default_rng(0)
    actions = rng.integers(0, venv.action_space.n, size=(64, venv.num_envs))
    for k in range(50):  # warm-up (compiled kernels, distance-field cache)
        venv.step(actions[k % 64])
    best = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        for k in range(steps):
            venv.step(actions[k % 64])
        best = max(best, steps * venv.num_envs / (time.perf_counter() - t))
    venv.close()
    return best


def raw_rate(make, steps: int, repeats: int) -> float:
    env = make()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n = len(env.possible_agents)
    table = [dict(zip(env.possible_agents, row.tolist(), strict=True)) for row in rng.integers(0, 9, (64, n))]
    for k in range(50):
        if not env.agents:
            env.reset()
        env.step(table[k % 64])
    best = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        for k in range(steps):
            if not env.agents:
                env.reset()
            env.step(table[k % 64])
        best = max(best, steps * n / (time.perf_counter() - t))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="vec-env steps per timing")
    parser.add_argument("--copies", type=int, default=8, help="env copies in concat_vec_envs_v1")
    parser.add_argument("--repeats", type=int, default=3, help="timings per figure (best is kept)")
    parser.add_argument("--agents", type=int, nargs="+", default=[3, 4, 6, 8])
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from mpe2 import simple_spread_v3

    header = (
        f"{'N':>3} {'map':>5} {'mapf raw':>10} {'mapf vec':>10} {'mpe2 vec':>10} {'ceiling':>10} "
        f"{'vec/mpe2':>9} {'vec/ceil':>9}"
    )
    print(f"agent-steps/s, {args.copies} copies, best of {args.repeats} x {args.steps} steps")
    print(header)
    for n in args.agents:
        mpe = vec_rate(
            lambda n=n: simple_spread_v3.parallel_env(N=n, continuous_actions=False),
            args.copies,
            max(200, args.steps // 8),
            args.repeats,
        )
        ceiling = vec_rate(lambda n=n: NullEnv(n), args.copies, args.steps, args.repeats)
        for map_name in ("env1", "env5"):
            make = lambda n=n, m=map_name: mapf_v0.parallel_env(n_agents=n, map_name=m)  # noqa: E731
            raw = raw_rate(make, args.steps * 2, args.repeats)
            vec = vec_rate(make, args.copies, args.steps, args.repeats)
            print(
                f"{n:>3} {map_name:>5} {raw:>10.0f} {vec:>10.0f} {mpe:>10.0f} {ceiling:>10.0f} "
                f"{vec / mpe:>8.1f}x {100 * vec / ceiling:>8.0f}%",
                flush=True,
            )


if __name__ == "__main__":
    main()
