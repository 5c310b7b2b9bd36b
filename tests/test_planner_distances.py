"""The grid planners' compiled goal distances and the pymapf solvers that read them.

The tables must hold pymapf's own Dijkstra distances, and the subclasses must make the plans pymapf's
classes make (same seed, same paths, same expansions), including the instances where PIBT fails and
LaCAM has to search; at 1 024 agents on ``Berlin_1_256`` (slow) both return complete valid plans.
"""

from __future__ import annotations

import numpy as np
import pytest
from pymapf.algorithms import PIBT, LaCAM
from pymapf.algorithms.search import distance_table
from pymapf.core import MAPFProblem, find_first_conflict

from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.maps import GridMap, get_map, random_map
from sb3_mapf.envs.placement import place_random
from sb3_mapf.methods import make_planner_policy
from sb3_mapf.planners import distances, plan_conflicts, solve
from sb3_mapf.planners.distances import GoalDistances, distance_dtype, goal_distances
from sb3_mapf.planners.field_solvers import FieldLaCAM, FieldPIBT
from sb3_mapf.planners.solvers import pymapf_grid, pymapf_problem
from sb3_mapf.planners.teacher import TeacherWrapper


def _as_dict(table: np.ndarray) -> dict[tuple[int, int], int]:
    sentinel = np.iinfo(table.dtype).max
    rows, cols = np.nonzero(table != sentinel)
    return {(int(r), int(c)): int(table[r, c]) for r, c in zip(rows, cols, strict=True)}


@pytest.mark.parametrize("seed", range(6))
def test_tables_are_pymapfs_dijkstra(seed):
    # 35 % walls: several components, so unreachable cells are part of the comparison
    grid_map = random_map(12, 9, 0.35, seed=seed)
    grid = pymapf_grid(grid_map)
    free = grid_map.free_cells
    for col, row in free[:: max(1, len(free) // 7)]:
        table = goal_distances(grid_map, int(row), int(col))
        assert table.shape == (9, 12) and not table.flags.writeable
        assert _as_dict(table) == distance_table(grid, (int(row), int(col)))


def test_goal_distances_reads_like_pymapfs_oracle():
    blocked = np.zeros((3, 5), dtype=bool)
    blocked[:, 2] = True  # two halves
    grid_map = GridMap(blocked, name="halves")
    dist = GoalDistances(grid_map, {"a": (0, 0), "b": (2, 4)})
    assert dist("a", (2, 1)) == 3 and isinstance(dist("a", (2, 1)), int)
    assert dist("a", (0, 4)) == float("inf") and dist("a", (1, 2)) == float("inf")
    assert dist.reachable("b", (0, 3)) and not dist.reachable("b", (0, 0))
    assert distance_dtype(grid_map) == np.uint16


def test_goal_on_a_wall_or_off_the_map_is_refused():
    blocked = np.zeros((4, 4), dtype=bool)
    blocked[1, 2] = True
    grid_map = GridMap(blocked, name="w")
    with pytest.raises(ValueError, match=r"goal \(row=1, col=2\) must be a free cell of the 4x4 map 'w'"):
        goal_distances(grid_map, 1, 2)
    with pytest.raises(ValueError, match=r"row=4, col=0"):
        goal_distances(grid_map, 4, 0)


def test_cache_stays_within_its_byte_bound(monkeypatch):
    grid_map = random_map(16, 16, 0.1, seed=3)
    one = 16 * 16 * 2
    monkeypatch.setattr(distances, "_CACHE", type(distances._CACHE)())
    monkeypatch.setattr(distances, "_cached_bytes", 0)
    monkeypatch.setattr(distances, "CACHE_BYTES", 3 * one)
    cells = grid_map.free_cells[:5]
    first = goal_distances(grid_map, int(cells[0, 1]), int(cells[0, 0]))
    assert goal_distances(grid_map, int(cells[0, 1]), int(cells[0, 0])) is first  # a hit
    for col, row in cells[1:]:
        goal_distances(grid_map, int(row), int(col))
    assert len(distances._CACHE) == 3 and distances._cached_bytes == 3 * one
    assert goal_distances(grid_map, int(cells[0, 1]), int(cells[0, 0])) is not first  # evicted, rebuilt


@pytest.mark.parametrize("seed", range(30))
def test_same_plans_as_pymapfs_own_classes(seed):
    # 14 agents on a 6x6 map: PIBT fails on about a third of these seeds and LaCAM searches
    # (up to ~900 expansions), so the whole search of the subclasses is compared
    grid_map = random_map(6, 6, 0.15, seed=seed)
    try:
        starts, goals = place_random(grid_map, 14, None, np.random.default_rng(seed))
    except ValueError:
        pytest.skip("the map cannot place 14 agents")
    problem = pymapf_problem(grid_map, starts, goals)
    pairs = [
        (PIBT(seed=seed), FieldPIBT(grid_map, seed=seed)),
        (
            LaCAM(time_limit=None, max_expansions=3000, seed=seed),
            FieldLaCAM(grid_map, time_limit=None, max_expansions=3000, seed=seed),
        ),
    ]
    for theirs, ours in pairs:
        expected, got = theirs.solve(problem), ours.solve(problem)
        assert (expected is None) == (got is None)
        if got is not None:
            assert got.paths == expected.paths and got.expansions == expected.expansions
            assert got.algorithm == expected.algorithm


def test_anytime_lacam_uses_the_compiled_distances():
    grid_map = random_map(8, 8, 0.1, seed=1)
    starts, goals = place_random(grid_map, 10, None, np.random.default_rng(1))
    problem = pymapf_problem(grid_map, starts, goals)
    got = FieldLaCAM(grid_map, anytime=True, time_limit=0.3, seed=2).solve(problem)
    assert got is not None and find_first_conflict(got.paths) is None
    assert got.sum_of_costs <= FieldLaCAM(grid_map, seed=2).solve(problem).sum_of_costs


def test_observer_diagonals_and_another_map_are_refused():
    grid_map = random_map(6, 6, 0.0, seed=0)
    starts, goals = place_random(grid_map, 3, None, np.random.default_rng(0))
    problem = pymapf_problem(grid_map, starts, goals)
    with pytest.raises(ValueError, match="observer must be None"):
        FieldPIBT(grid_map).solve(problem, observer=print)
    diagonal = MAPFProblem(problem.grid, problem.agents, allow_diagonals=True)
    with pytest.raises(ValueError, match="allow_diagonals must be False"):
        FieldLaCAM(grid_map).solve(diagonal)
    other = random_map(7, 6, 0.0, seed=0)
    with pytest.raises(ValueError, match=r"problem's grid is 6x6, the distances' map .* is 6x7"):
        FieldPIBT(other).solve(problem)


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["pibt", "lacam"])
def test_berlin_1024_agents_plan_complete_and_valid(solver):
    grid_map = get_map("Berlin_1_256")
    starts, goals = place_random(grid_map, 1024, None, np.random.default_rng(1024))
    plan = solve(solver, grid_map, starts, goals, time_limit=120.0)
    assert plan.solver == solver and plan.complete
    assert plan_conflicts(plan.cells, grid_map.blocked) == []
    assert (plan.cells[0] == starts).all() and (plan.cells[-1] == goals).all()


@pytest.mark.slow
@pytest.mark.parametrize("method", ["pibt", "lacam"])
def test_policies_and_teacher_at_256_agents(method):
    # 40 steps of each planner policy on random-64-64-10, the same planner labelling as teacher
    env = TeacherWrapper(
        mapf_v0.parallel_env(n_agents=256, map_name="random-64-64-10", max_steps=40), teacher=method
    )
    policy = make_planner_policy(method)
    obs, infos = env.reset(seed=7)
    policy.reset(env, 7)
    steps = 0
    while env.agents:
        assert all(isinstance(infos[a]["teacher_action"], int) for a in env.agents)
        obs, _, terminations, truncations, infos = env.step(policy(obs))
        steps += 1
        if all(terminations[a] or truncations[a] for a in terminations):
            break
    assert steps == 40
    assert sum(infos[a]["collisions"] for a in infos) == 0 and policy.filter_waits == 0
    assert policy.n_plans >= 1 and policy.plan.complete and policy.plan.solver == method
    assert env._teacher.n_plans >= 1
