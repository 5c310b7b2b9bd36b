"""Which discrete relaxation learns better: the paper's Gaussian-noise argmax or Gumbel-softmax?

    python benchmarks/discrete_relaxation.py [--steps 15000] [--seeds 0 1 2]

MADDPG on mapf_v0 ``env1`` (open map), 2 agents, start-target distance 1-3 cells, 30-step episodes,
4 env copies, batch 256, actor [64, 64], critic [128, 128] (small, so that it runs on 2 CPU cores).
After ``--steps`` agent-steps, the greedy policy is evaluated on the same 30 fixed episodes for every
run; the figure is the share of agents on their target at the end of the episode. A uniformly random
policy is the floor.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th

from sb3_mapf import MADDPG, make_vec_env
from sb3_mapf.benchmark.scripted import RandomPolicy
from sb3_mapf.evaluation import evaluate

ENV = dict(n_agents=2, map_name="env1", start_target_range=(1, 3), max_steps=30)


def on_target_rate(model, episodes: int = 30, random_policy: bool = False) -> float:
    """Share of agents on their target at the end of ``episodes`` fixed episodes (greedy policy)."""
    policy = RandomPolicy(seed=123) if random_policy else model
    result = evaluate(
        policy,
        maps=[ENV["map_name"]],
        n_agents=ENV["n_agents"],
        episodes=episodes,
        seed=1000,
        **{k: v for k, v in ENV.items() if k not in ("map_name", "n_agents")},
    )
    return result.get(ENV["map_name"], ENV["n_agents"]).aggregates["on_target_share"]


def train(scheme: str, seed: int, steps: int) -> tuple[float, float]:
    venv = make_vec_env("mapf_v0", n_envs=4, seed=seed, **ENV)
    model = MADDPG(
        "MlpPolicy",
        venv,
        batch_size=256,
        learning_starts=1000,
        action_scheme=scheme,
        policy_kwargs=dict(net_arch=dict(pi=[64, 64], qf=[128, 128])),
        seed=seed,
        device="cpu",
    )
    t = time.perf_counter()
    model.learn(steps)
    seconds = time.perf_counter() - t
    venv.close()
    return on_target_rate(model), seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=15_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    print(f"random policy: on-target rate {on_target_rate(None, random_policy=True):.3f}")
    for scheme in ("gaussian_argmax", "gumbel_softmax"):
        rates = []
        for seed in args.seeds:
            rate, seconds = train(scheme, seed, args.steps)
            rates.append(rate)
            print(f"{scheme:16} seed {seed}: on-target rate {rate:.3f} ({seconds:.0f} s)", flush=True)
        print(
            f"{scheme:16} mean {np.mean(rates):.3f} +- {np.std(rates):.3f} over {len(rates)} seeds",
            flush=True,
        )


if __name__ == "__main__":
    main()
