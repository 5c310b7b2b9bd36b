"""Env steps per second of mapf_v0 with the robot dynamics on, beside the kinematic world (its peer).

The yield guide plans with the dynamics (``World.futures``: 9 futures of ``horizon`` steps per agent,
9 x 9 per pair that meets), which is where the extra cost is. Random actions, 4 agents on env3 by
default, best of ``--repeats`` timings (the machine is shared): compare the ratios.

Usage: ``python benchmarks/dynamics_cost.py [--map env3] [--agents 4] [--steps 1500] [--quick]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sb3_mapf.envs import mapf_v0

#: (label, env options): the peer first
SETTINGS = (
    ("kinematic (peer)", {}),
    ("max_accel=1.0", {"max_accel": 1.0}),
    ("max_accel=1.0, action_delay=1", {"max_accel": 1.0, "action_delay": 1}),
    ("max_accel=1.0, obs_noise=0.05", {"max_accel": 1.0, "obs_noise": 0.05}),
)


def steps_per_second(env: mapf_v0.MAPFParallelEnv, steps: int, repeats: int) -> float:
    """Best rate of ``repeats`` timings of ``steps`` random-action steps (resets included)."""
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            if not env.agents:
                env.reset()
            env.step({a: int(rng.integers(9)) for a in env.agents})
        best = max(best, steps / (time.perf_counter() - start))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", default="env3", help="map name")
    parser.add_argument("--agents", type=int, default=4, help="team size")
    parser.add_argument("--steps", type=int, default=1500, help="env steps per timing")
    parser.add_argument("--repeats", type=int, default=3, help="timings per figure (best is kept)")
    parser.add_argument("--quick", action="store_true", help="a few steps: a smoke test")
    args = parser.parse_args()
    steps, repeats = (20, 1) if args.quick else (args.steps, args.repeats)
    print(f"{args.agents} agents on {args.map}, guide=yield, {steps} steps x {repeats}, best kept")
    peer = None
    for label, options in SETTINGS:
        env = mapf_v0.parallel_env(
            n_agents=args.agents, map_name=args.map, guide="yield", max_steps=100, **options
        )
        steps_per_second(env, 20, 1)  # the first steps compile the kernels: warm up before timing
        rate = steps_per_second(env, steps, repeats)
        peer = peer or rate
        print(f"{label:32s} {rate:8.0f} steps/s  {rate / peer:5.2f} x the kinematic world")


if __name__ == "__main__":
    main()
