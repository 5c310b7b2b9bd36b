"""Wall time of evaluation episodes with big teams: the learned actor, the guides and the planners.

Run: ``python benchmarks/eval_speed.py [--agents 32 128] [--episodes 10] [--map random-32-32-10]``.
For each team size K it plays ``--episodes`` evaluation episodes (the first K agents of the shipped
scenario ``random-32-32-10-random-1`` and then seeded random instances, as ``sb3-mapf benchmark``
does) with each method and prints the seconds per episode, the env steps per episode and the
agent-steps per second, and, for the learned actor, the estimate for 100 episodes beside the
target (100 episodes × 128 agents ≤ 1 minute on one core).

The learned actor is a MADDPG model with the recipe's actor (128-128, Gumbel-softmax) built on the
env, untrained: the forward cost does not depend on the weights, but its episodes run to the time
limit (it reaches no target), which makes its figure an upper bound of a trained actor's. All
agents of a step go through one batched forward pass (:func:`sb3_mapf.predict_actions`).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch as th  # noqa: E402

from sb3_mapf import MADDPG, make_vec_env  # noqa: E402
from sb3_mapf.envs import mapf_v0  # noqa: E402
from sb3_mapf.evaluation.evaluation import as_policy, episode_options, run_episode  # noqa: E402
from sb3_mapf.methods import get_method  # noqa: E402

SCEN = "random-32-32-10-random-1"
TARGET_S_PER_100 = 60.0  # 100 episodes x 128 agents of the learned actor, one core


def learned_actor(map_name: str) -> MADDPG:
    """An untrained MADDPG with the recipe's networks (the cost of a forward pass is what is measured)."""
    venv = make_vec_env("mapf_v0", n_envs=1, n_agents=2, map_name=map_name, max_steps=8)
    model = MADDPG(
        "MlpPolicy",
        venv,
        action_scheme="gumbel_softmax",
        policy_kwargs={"net_arch": {"pi": [128, 128], "qf": [256, 256]}},
        buffer_size=100,
        device="cpu",
    )
    venv.close()
    return model


def time_method(policy, map_name: str, k: int, episodes: int, max_steps) -> tuple[float, float]:
    """Seconds and env steps per episode of ``policy`` with ``k`` agents."""
    env = mapf_v0.parallel_env(n_agents=k, map_name=map_name, max_steps=max_steps, guide="yield")
    steps, start = 0, time.perf_counter()
    for e in range(episodes):
        steps += run_episode(env, policy, 20_000 + e, episode_options(SCEN, k, e)).steps
    env.close()
    return (time.perf_counter() - start) / episodes, steps / episodes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[32, 128])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--map", default="random-32-32-10")
    parser.add_argument("--methods", nargs="+", default=["learned", "astar", "yield", "pibt", "lacam"])
    parser.add_argument("--max-steps", default="auto", help="env step limit (default: auto, from the map)")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    max_steps = args.max_steps if args.max_steps == "auto" else int(args.max_steps)
    model = learned_actor(args.map) if "learned" in args.methods else None
    print(f"map {args.map}, {args.episodes} episodes per row, one core (torch threads 1)")
    print(
        f"{'method':>8} {'K':>5} {'s/episode':>10} {'steps/ep':>9} {'agent-steps/s':>14} {'100 ep (s)':>11}"
    )
    for k in args.agents:
        for name in args.methods:
            policy = model if name == "learned" else get_method(name).make_policy(0)
            seconds, steps = time_method(as_policy(policy), args.map, k, args.episodes, max_steps)
            rate = k * steps / seconds if seconds > 0 else float("inf")
            print(f"{name:>8} {k:>5} {seconds:>10.3f} {steps:>9.0f} {rate:>14,.0f} {100 * seconds:>11.1f}")
    if model is not None and 128 in args.agents:
        print(f"target: learned actor, 100 episodes x 128 agents <= {TARGET_S_PER_100:.0f} s (row '100 ep')")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
