"""Agent-steps per second of mapf_v0 under each physics (``PhysicsOptions.model``), the rigid world first.

Same map, team, random actions (one seeded stream per physics) and step count for every physics; the
timings alternate between the physics round by round and the best round of each is kept (the machine
is shared), so the ratio compares like with like. The particle physics should stay within 2x the rigid
world's cost (a ratio of at least 0.5).

Usage: ``python benchmarks/physics_cost.py [--map env3] [--agents 8] [--steps 2000] [--rounds 3] [--quick]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.options import PhysicsOptions
from sb3_mapf.envs.physics import PHYSICS


def timed_steps(env: mapf_v0.MAPFParallelEnv, rng: np.random.Generator, steps: int) -> float:
    """Seconds of ``steps`` random-action steps (resets included)."""
    start = time.perf_counter()
    for _ in range(steps):
        if not env.agents:
            env.reset()
        env.step({a: int(rng.integers(9)) for a in env.agents})
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", default="env3", help="map name")
    parser.add_argument("--agents", type=int, default=8, help="team size")
    parser.add_argument("--steps", type=int, default=2000, help="env steps per round")
    parser.add_argument("--rounds", type=int, default=3, help="timed rounds per physics (best is kept)")
    parser.add_argument("--quick", action="store_true", help="a few steps: a smoke test")
    args = parser.parse_args()
    steps, rounds = (20, 1) if args.quick else (args.steps, args.rounds)
    print(f"{args.agents} agents on {args.map}, {steps} steps x {rounds} rounds, best kept")
    envs, rngs, best = {}, {}, {}
    for model in PHYSICS:
        env = mapf_v0.parallel_env(
            n_agents=args.agents, map_name=args.map, max_steps=100, physics=PhysicsOptions(model=model)
        )
        env.reset(seed=0)
        timed_steps(env, np.random.default_rng(1), 20)  # the first steps compile the kernels
        envs[model], rngs[model], best[model] = env, np.random.default_rng(0), 0.0
    for _ in range(rounds):
        for model, env in envs.items():
            rate = steps * args.agents / timed_steps(env, rngs[model], steps)
            best[model] = max(best[model], rate)
    rigid = best["rigid"]
    for model, rate in best.items():
        print(f"{model:8s} {rate:10.0f} agent-steps/s  ratio {rate / rigid:5.2f} x rigid")


if __name__ == "__main__":
    main()
