"""Throughput of two source trees side by side in one run: env, update and evaluation speed.

A refactor must not slow the package down. This script times the same four figures with the code of
two checkouts (``--before``, e.g. a ``git worktree`` of an older commit, and ``--after``, default this
one), alternating the trees round by round so that a shared machine's load falls on both alike, and
prints the median of each figure per tree, their ratio and the spread of the rounds (the noise)::

    git worktree add /tmp/before 4ca5419
    python benchmarks/before_after.py --before /tmp/before --rounds 5

Figures (each measured in a fresh process that imports only the tree it times):

* ``env``: agent-steps/s of one ``mapf_v0`` ParallelEnv (random actions, ``--agents`` robots on
  ``random-32-32-10``);
* ``vec env``: agent-steps/s of ``make_vec_env`` (4 copies, SuperSuit's parameter sharing);
* ``update``: milliseconds per MADDPG gradient step at the paper's sizes (batch 1024, actor 64-64,
  critic 1024-512-256) with ``--agents`` robots;
* ``eval``: seconds per evaluation episode of 32 robots acting through ``predict_actions``.

Only public API that both trees have is used. Ratios near 1 (``after / before`` for speeds, the
inverse for times) mean no change; the machine's noise shows in the spread between rounds.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The timing run in each tree's process: prints one JSON object of figures.
WORKER = r"""
import json, os, sys, time
sys.path.insert(0, sys.argv[1])
os.environ.setdefault("OMP_NUM_THREADS", "1")
import numpy as np, torch as th
th.set_num_threads(1)
from sb3_mapf import MADDPG, make_vec_env, predict_actions
from sb3_mapf.envs import mapf_v0
n_agents, steps, updates, quick = int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5] == "1"
out = {}
env = mapf_v0.parallel_env(n_agents=n_agents, map_name="random-32-32-10", max_steps=10**6)
env.reset(seed=0)
rng = np.random.default_rng(0)
acts = lambda: {a: int(rng.integers(9)) for a in env.agents}
for _ in range(20):
    env.step(acts())
t = time.perf_counter()
for _ in range(steps):
    env.step(acts())
out["env agent-steps/s"] = n_agents * steps / (time.perf_counter() - t)
venv = make_vec_env("mapf_v0", n_envs=4, seed=0, n_agents=n_agents, map_name="random-32-32-10")
venv.reset()
batch = lambda: rng.integers(9, size=venv.num_envs)
for _ in range(5):
    venv.step(batch())
t = time.perf_counter()
for _ in range(steps // 4):
    venv.step(batch())
out["vec env agent-steps/s"] = venv.num_envs * (steps // 4) / (time.perf_counter() - t)
size = dict(pi=[16], qf=[16]) if quick else dict(pi=[64, 64], qf=[1024, 512, 256])
model = MADDPG("MlpPolicy", venv, learning_starts=10**9, batch_size=64 if quick else 1024, seed=0,
               device="cpu", buffer_size=20_000, policy_kwargs=dict(net_arch=size))
model.learn(2_000 if not quick else 400)
model.train(gradient_steps=1, batch_size=model.batch_size)
t = time.perf_counter()
model.train(gradient_steps=updates, batch_size=model.batch_size)
out["update ms"] = 1000 * (time.perf_counter() - t) / updates
eval_env = mapf_v0.parallel_env(n_agents=8 if quick else 32, map_name="random-32-32-10", guide="yield")
t, episodes = time.perf_counter(), 1 if quick else 3
for e in range(episodes):
    obs, _ = eval_env.reset(seed=e)
    while eval_env.agents:
        obs, *_ = eval_env.step(predict_actions(model, obs))
out["eval s/episode"] = (time.perf_counter() - t) / episodes
print(json.dumps(out))
"""

#: Figures where more is better (speeds); the others are times.
SPEEDS = ("env agent-steps/s", "vec env agent-steps/s")


def measure(tree: Path, args: argparse.Namespace) -> dict[str, float]:
    """One round of the figures with the package of ``tree``."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(
        [sys.executable, "-c", WORKER, str(tree), str(args.agents), str(args.steps), str(args.updates),
         "1" if args.quick else "0"],
        capture_output=True, text=True, env=env, cwd=tree, timeout=3600,
    )  # fmt: skip
    if done.returncode != 0:
        raise SystemExit(f"timing {tree} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", type=Path, required=True, help="checkout of the older code")
    parser.add_argument("--after", type=Path, default=ROOT, help="checkout of the newer code (default: this)")
    parser.add_argument("--rounds", type=int, default=3, help="rounds per tree, alternating")
    parser.add_argument("--agents", type=int, default=8, help="robots of the env and update figures")
    parser.add_argument("--steps", type=int, default=2_000, help="env steps per env figure")
    parser.add_argument("--updates", type=int, default=10, help="gradient steps per update figure")
    parser.add_argument("--quick", action="store_true", help="tiny sizes, for a smoke test")
    args = parser.parse_args()
    trees = {"before": args.before.resolve(), "after": args.after.resolve()}
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
    for r in range(args.rounds):
        for name in ("before", "after") if r % 2 == 0 else ("after", "before"):
            runs[name].append(measure(trees[name], args))
    print(f"before: {trees['before']}\nafter:  {trees['after']}")
    print(f"{args.rounds} rounds each, alternating; medians")
    print(f"{'figure':24s} {'before':>12s} {'after':>12s} {'speed after/before':>19s} {'spread':>14s}")
    for key in runs["before"][0]:
        b = statistics.median(r[key] for r in runs["before"])
        a = statistics.median(r[key] for r in runs["after"])
        ratio = a / b if key in SPEEDS else b / a
        print(f"{key:24s} {b:12.4g} {a:12.4g} {ratio:19.2f} {_spread(runs, key):>14s}")


def _spread(runs: dict[str, list[dict[str, float]]], key: str) -> str:
    """(max - min) / median of the rounds of each tree, in percent: the machine's noise on that figure."""
    parts = []
    for name in ("before", "after"):
        values = [r[key] for r in runs[name]]
        parts.append(f"{100 * (max(values) - min(values)) / statistics.median(values):.0f}%")
    return " / ".join(parts)


if __name__ == "__main__":
    main()
