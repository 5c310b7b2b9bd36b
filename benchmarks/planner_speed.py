"""Planning time of pymapf's PIBT and LaCAM on MovingAI maps, and what the tracked plans achieve.

Part 1 (planning): the first K agents of a MovingAI scenario (``random-32-32-10-random-1.scen``,
K = 8 ... 128) and seeded random instances on ``random-64-64-10`` (K = 128 ... 512), solved on the
grid; printed per K: seconds, sum of costs, makespan, and whether pymapf's own check and the
independent one (:func:`sb3_mapf.planners.plan_conflicts`) pass, PIBT and LaCAM side by side.

Part 2 (tracking, ``--episodes N``): the same scenario instances played in the continuous env by
``pibt``, ``lacam`` and ``orca`` through :func:`sb3_mapf.evaluation.evaluation.run_episode`, and N
seeded random episodes per K; printed: success rate, collisions, steps.

    python benchmarks/planner_speed.py            # full
    python benchmarks/planner_speed.py --quick    # K = 8, 16 only, a few seconds
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from pymapf.core import find_first_conflict  # noqa: E402

from sb3_mapf.envs import mapf_v0  # noqa: E402
from sb3_mapf.envs.maps import MOVINGAI_DIR, load_map  # noqa: E402
from sb3_mapf.envs.scenario import load_scenario  # noqa: E402
from sb3_mapf.evaluation.evaluation import run_episode  # noqa: E402
from sb3_mapf.methods import make_planner_policy  # noqa: E402
from sb3_mapf.planners import plan_conflicts, solve  # noqa: E402

MOVINGAI = MOVINGAI_DIR  # the benchmark files shipped in the package


def first_k_agents(scen: str | Path, k: int, height: int) -> dict[str, list[tuple[int, int]]]:
    """The first ``k`` agents of a MovingAI ``.scen`` as an explicit env scenario (the env's reader)."""
    scenario = load_scenario(scen)
    grid_map = load_map(MOVINGAI / scenario.agents[0].map_file)
    assert grid_map.height == height, (grid_map.height, height)
    starts, targets = scenario.cells(grid_map, k)
    return {"starts": [tuple(map(int, c)) for c in starts], "targets": [tuple(map(int, c)) for c in targets]}


def random_instance(grid_map, k: int, seed: int) -> dict[str, list[tuple[int, int]]]:
    """``k`` distinct random starts and distinct random targets in the largest free component."""
    labels = grid_map.components()
    big = np.argmax(np.bincount(labels[labels >= 0]))
    rows, cols = np.nonzero(labels == big)
    rng = np.random.default_rng(seed)
    s = rng.choice(len(rows), k, replace=False)
    t = rng.choice(len(rows), k, replace=False)
    return {
        "starts": list(zip(cols[s].tolist(), rows[s].tolist(), strict=True)),
        "targets": list(zip(cols[t].tolist(), rows[t].tolist(), strict=True)),
    }


def plan_row(grid_map, inst, solver: str) -> str:
    starts, goals = np.array(inst["starts"]), np.array(inst["targets"])
    t = time.perf_counter()
    plan = solve(solver, grid_map, starts, goals, time_limit=60.0)
    dt = time.perf_counter() - t
    cells = plan.cells
    soc = int(
        sum((cells[:, i] != goals[i]).any(axis=1).nonzero()[0].max(initial=-1) + 1 for i in range(len(goals)))
    )
    ours = "ok" if not plan_conflicts(cells, grid_map.blocked) else "INVALID"
    theirs = "ok" if find_first_conflict(plan.as_paths()) is None else "INVALID"
    ok = f"check: ours {ours}, pymapf's {theirs};"
    done = "solved" if plan.complete else f"partial ({plan.solver})"
    return f"{dt:7.3f} s  soc {soc:6d}  makespan {len(cells) - 1:4d}  {ok} {done}"


def part_planning(quick: bool) -> None:
    print("== planning time on the grid (pymapf 0.9.0, pure Python; one core) ==")
    m32 = load_map(MOVINGAI / "random-32-32-10.map")
    scen = MOVINGAI / "random-32-32-10-random-1.scen"
    for k in (8, 16) if quick else (8, 16, 32, 64, 128):
        inst = first_k_agents(scen, k, m32.height)
        for solver in ("pibt", "lacam"):
            print(f"random-32-32-10 random-1  K={k:4d}  {solver:5s}  {plan_row(m32, inst, solver)}")
    if quick:
        return
    m64 = load_map(MOVINGAI / "random-64-64-10.map")
    for k in (128, 256, 512):
        inst = random_instance(m64, k, seed=k)
        for solver in ("pibt", "lacam"):
            print(f"random-64-64-10 seed={k:<4d} K={k:4d}  {solver:5s}  {plan_row(m64, inst, solver)}")


def play(method: str, map_path: Path, inst, max_steps: int, seed: int):
    k = len(inst["starts"])
    env = mapf_v0.parallel_env(n_agents=k, map_name=str(map_path), scenario=inst, max_steps=max_steps)
    policy = make_planner_policy(method)
    t = time.perf_counter()
    rec = run_episode(env, policy, seed)
    return rec, time.perf_counter() - t


def part_tracking(quick: bool, episodes: int, max_steps: int) -> None:
    print(f"\n== in the continuous env (max_steps={max_steps}) ==")
    path = MOVINGAI / "random-32-32-10.map"
    m32 = load_map(path)
    scen = MOVINGAI / "random-32-32-10-random-1.scen"
    for k in (8, 16) if quick else (16, 32, 64, 128):
        for method in ("pibt", "lacam", "orca"):
            rec, dt = play(method, path, first_k_agents(scen, k, m32.height), max_steps, 0)
            line = (
                f"random-1 K={k:4d} {method:5s}  success {int(all(rec.on_target))}  on target "
                f"{sum(rec.on_target):4d}/{k}  collisions {sum(rec.collisions):4d}  steps {rec.steps:4d}  "
                f"{dt:6.2f} s"
            )
            wins, coll, on = 0, 0, 0
            for e in range(episodes):
                rec, _ = play(method, path, random_instance(m32, k, seed=1000 + e), max_steps, e)
                wins += all(rec.on_target)
                coll += sum(rec.collisions)
                on += sum(rec.on_target)
            if episodes:
                line += (
                    f"  | {episodes} random: success {wins / episodes:6.1%}  on target "
                    f"{on / (episodes * k):6.1%}  collisions {coll}"
                )
            print(line, flush=True)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="K = 8, 16 only (smoke run)")
    parser.add_argument("--episodes", type=int, default=0, help="seeded random episodes per K in part 2")
    parser.add_argument("--max-steps", type=int, default=600)
    parser.add_argument("--no-tracking", action="store_true", help="planning times only")
    parser.add_argument("--no-planning", action="store_true", help="the tracking part only")
    args = parser.parse_args(argv)
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}")
    if not args.no_planning:
        part_planning(args.quick)
    if not args.no_tracking:
        part_tracking(args.quick, args.episodes, args.max_steps)


if __name__ == "__main__":
    main()
