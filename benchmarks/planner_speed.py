"""Planning time of the compiled PIBT, and of pymapf's PIBT and LaCAM (compiled distances), on MovingAI
maps, beside pymapf's own classes (pure-Python distance tables), and what the tracked plans achieve.

Part 1 (planning): the first K agents of a MovingAI scenario (``random-32-32-10-random-1.scen``,
K = 8 ... 128), then seeded random instances of the env's own placement
(:func:`sb3_mapf.envs.placement.place_random`, each agent's start and target in one connected
component) on ``random-64-64-10`` (K = 128 ... 512) and ``Berlin_1_256`` (K = 256, 512, 1 024),
solved on the grid by the solvers ``pibt-pymapf`` (pymapf's PIBT), ``pibt`` (the compiled PIBT) and
``lacam``; printed per K and solver: seconds of :func:`sb3_mapf.planners.solve` (its distance tables
built afresh, the cache cleared first), sum of costs, makespan, the plan checks
(:func:`sb3_mapf.planners.plan_conflicts` always, pymapf's own O(T N^2) ``find_first_conflict`` up
to K = 128). For ``pibt``: its seconds again with the tables cached, and the ratio of
``pibt-pymapf``'s seconds to its own (both with tables built). For ``pibt-pymapf`` and ``lacam``:
the peer, pymapf's own ``PIBT`` / ``LaCAM`` on the same instance with the same seed, in a child
process stopped after ``--peer-seconds`` (no time limit of its own: pymapf's would count its table
building); its seconds, the ratio, and whether it made the same plan.

Part 2 (tracking, ``--episodes N``): the same scenario instances played in the continuous env by
``pibt``, ``lacam`` and ``orca`` through :func:`sb3_mapf.evaluation.evaluation.run_episode`, and N
seeded random episodes per K; printed: success rate, collisions, steps.

    python benchmarks/planner_speed.py --no-tracking   # part 1, about 12 minutes of one core
    python benchmarks/planner_speed.py --quick         # K = 8, 16 only, a few seconds
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from pymapf.algorithms import PIBT, LaCAM  # noqa: E402
from pymapf.core import find_first_conflict  # noqa: E402

from sb3_mapf.envs import mapf_v0  # noqa: E402
from sb3_mapf.envs.maps import MOVINGAI_DIR, get_map, load_map  # noqa: E402
from sb3_mapf.envs.placement import place_random  # noqa: E402
from sb3_mapf.envs.scenario import load_scenario  # noqa: E402
from sb3_mapf.evaluation.evaluation import run_episode  # noqa: E402
from sb3_mapf.methods import make_planner_policy  # noqa: E402
from sb3_mapf.planners import plan_conflicts, solve  # noqa: E402
from sb3_mapf.planners.distances import clear_cache  # noqa: E402
from sb3_mapf.planners.solvers import pymapf_problem, solution_cells  # noqa: E402

MOVINGAI = MOVINGAI_DIR  # the benchmark files shipped in the package
#: LaCAM's time limit here (both ours and the peer).
TIME_LIMIT = 60.0
#: pymapf's own check is all pairs x all steps in Python: run up to this team size.
PYMAPF_CHECK_MAX_K = 128
#: The grid solvers of part 1, in their order on each instance; the peer class of those pymapf runs.
SOLVERS = ("pibt-pymapf", "pibt", "lacam")
PEERS = {"pibt-pymapf": PIBT, "lacam": LaCAM}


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


def env_instance(grid_map, k: int, seed: int) -> dict[str, list[tuple[int, int]]]:
    """``k`` agents placed as the env places them (:func:`~sb3_mapf.envs.placement.place_random`)."""
    starts, targets = place_random(grid_map, k, None, np.random.default_rng(seed))
    return {"starts": [tuple(map(int, c)) for c in starts], "targets": [tuple(map(int, c)) for c in targets]}


def sum_of_costs(cells: np.ndarray, goals: np.ndarray) -> int:
    """pymapf's sum of costs: per agent, the steps until it rests on its goal for good."""
    away = (cells != goals[None]).any(axis=2)  # (T + 1, N)
    return int(sum(np.nonzero(away[:, i])[0].max(initial=-1) + 1 for i in range(len(goals))))


def _peer_child(conn, grid_map, starts, goals, solver: str) -> None:
    started = time.perf_counter()
    problem = pymapf_problem(grid_map, starts, goals)
    # no time limit: pymapf's would count its table building too; the parent stops the child instead
    engine = PIBT(seed=0, time_limit=None) if PEERS[solver] is PIBT else LaCAM(time_limit=None, seed=0)
    solution = engine.solve(problem)
    seconds = time.perf_counter() - started
    conn.send((seconds, None if solution is None else solution_cells(solution, len(starts))))
    conn.close()


def peer_solve(grid_map, starts, goals, solver: str, limit: float) -> tuple[float, np.ndarray | None] | None:
    """pymapf's own solver (its pure-Python distance tables) in a child process: ``(seconds, cells or
    None when it failed)``, or ``None`` when it ran past ``limit`` seconds and was stopped."""
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_peer_child, args=(child, grid_map, starts, goals, solver), daemon=True)
    proc.start()
    child.close()
    result = parent.recv() if parent.poll(limit) else None
    if proc.is_alive():
        proc.kill()
    proc.join()
    return result


def plan_row(
    grid_map, inst, solver: str, peer_seconds: float, pymapf_pibt: float | None
) -> tuple[str, float]:
    """One row and our seconds: the solve's seconds, cost, makespan and checks, then for ``pibt`` its
    seconds with cached tables and ``pymapf_pibt / seconds``, for the others the peer's seconds and plan.
    """
    starts, goals = np.array(inst["starts"]), np.array(inst["targets"])
    clear_cache()  # every row pays for its own distance tables
    t = time.perf_counter()
    plan = solve(solver, grid_map, starts, goals, time_limit=TIME_LIMIT)
    dt = time.perf_counter() - t
    cells = plan.cells
    ours = "ok" if not plan_conflicts(cells, grid_map.blocked) else "INVALID"
    if len(goals) <= PYMAPF_CHECK_MAX_K:
        theirs = "ok" if find_first_conflict(plan.as_paths()) is None else "INVALID"
    else:
        theirs = "-"
    done = "solved" if plan.complete else f"partial ({plan.solver})"
    row = (
        f"{dt:7.3f} s  soc {sum_of_costs(cells, goals):6d}  makespan {len(cells) - 1:4d}  "
        f"check: ours {ours}, pymapf's {theirs}; {done}"
    )
    if solver not in PEERS:
        t = time.perf_counter()
        solve(solver, grid_map, starts, goals, time_limit=TIME_LIMIT)
        cached = time.perf_counter() - t
        row += f"  | tables cached {cached:7.3f} s"
        if pymapf_pibt is not None:
            row += f"  | pymapf pibt / compiled pibt: x {pymapf_pibt / dt:5.1f}"
        return row, dt
    if peer_seconds <= 0:
        return row, dt
    peer = peer_solve(grid_map, starts, goals, solver, peer_seconds)
    if peer is None:
        return row + f"  | old tables > {peer_seconds:.0f} s (stopped), x > {peer_seconds / dt:.0f}", dt
    seconds, peer_cells = peer
    same = (
        "failed"
        if peer_cells is None
        else ("same plan" if np.array_equal(peer_cells, cells) else "OTHER plan")
    )
    return row + f"  | old tables {seconds:7.3f} s, x {seconds / dt:5.1f}, {same}", dt


def _instance_rows(label: str, grid_map, inst, peer_seconds: float) -> None:
    seconds: dict[str, float] = {}
    for solver in SOLVERS:
        row, seconds[solver] = plan_row(grid_map, inst, solver, peer_seconds, seconds.get("pibt-pymapf"))
        print(f"{label}  {solver:11s}  {row}", flush=True)


def part_planning(quick: bool, peer_seconds: float) -> None:
    print("== planning time on the grid (compiled PIBT; pymapf 0.9.0 search, compiled distances; 1 core) ==")
    print("(| old tables: pymapf's own PIBT / LaCAM on the same instance; x: its time / ours)")
    m32 = load_map(MOVINGAI / "random-32-32-10.map")
    scen = MOVINGAI / "random-32-32-10-random-1.scen"
    warm = first_k_agents(scen, 2, m32.height)  # load the compiled kernels before any timing
    solve("pibt", m32, np.array(warm["starts"]), np.array(warm["targets"]))
    for k in (8, 16) if quick else (8, 16, 32, 64, 128):
        inst = first_k_agents(scen, k, m32.height)
        _instance_rows(f"random-32-32-10 random-1  K={k:4d}", m32, inst, peer_seconds)
    if quick:
        return
    for name, ks in (("random-64-64-10", (128, 256, 512)), ("Berlin_1_256", (256, 512, 1024))):
        grid_map = get_map(name)
        for k in ks:
            inst = env_instance(grid_map, k, seed=k)
            _instance_rows(f"{name:15s} seed={k:<4d} K={k:4d}", grid_map, inst, peer_seconds)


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
    parser.add_argument(
        "--peer-seconds",
        type=float,
        default=90.0,
        help="stop pymapf's own solver (the peer) after this many seconds; 0: no peer column",
    )
    args = parser.parse_args(argv)
    if not args.peer_seconds >= 0:
        parser.error(f"--peer-seconds must be >= 0 (0: no peer), got {args.peer_seconds}")
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}")
    if not args.no_planning:
        part_planning(args.quick, args.peer_seconds)
    if not args.no_tracking:
        part_tracking(args.quick, args.episodes, args.max_steps)


if __name__ == "__main__":
    main()
