"""The compiled grid PIBT (the ``pibt`` shield's step on 4-connected candidates): hand-made plans,
PIBT's rules (follow, rotation, no swap, priorities), its success beside pymapf's PIBT, its errors."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_mapf.envs.maps import MOVINGAI_DIR, GridMap, load_map, random_map
from sb3_mapf.envs.placement import place_random
from sb3_mapf.planners import plan_conflicts, solve
from sb3_mapf.planners.field_solvers import FieldPIBT
from sb3_mapf.planners.grid_pibt import GridPIBT, base_priorities, default_max_steps, pibt_plan
from sb3_mapf.planners.solvers import pymapf_problem
from tests.bench_scripts import load

# a corridor of 5 cells (row 0) with a pocket below its middle cell (2, 1)
_POCKET = np.ones((2, 5), dtype=bool)
_POCKET[0, :] = False
_POCKET[1, 2] = False
POCKET = GridMap(_POCKET, name="pocket")


def _plan(grid_map, starts, goals, **kwargs):
    cells, complete = pibt_plan(grid_map, np.array(starts), np.array(goals), **kwargs)
    assert plan_conflicts(cells, grid_map.blocked) == []
    return cells.tolist(), complete


def test_corridor_follow():
    # robot 1 (higher base priority) leads, robot 0 follows into each cell it leaves
    corridor = GridMap(np.zeros((1, 5), dtype=bool), name="corridor")
    cells, complete = _plan(corridor, [(0, 0), (1, 0)], [(3, 0), (4, 0)])
    assert complete
    assert cells == [[[0, 0], [1, 0]], [[1, 0], [2, 0]], [[2, 0], [3, 0]], [[3, 0], [4, 0]]]


def test_rotation_of_four_in_one_step():
    # each robot's goal is the next cell of the 2x2 square: a cycle of follows, no one waits
    square = GridMap(np.zeros((2, 2), dtype=bool), name="square")
    starts = [(0, 0), (1, 0), (1, 1), (0, 1)]
    goals = starts[1:] + starts[:1]
    cells, complete = _plan(square, starts, goals)
    assert complete and cells == [[list(c) for c in starts], [list(c) for c in goals]]


def test_push_into_the_pocket_and_back():
    # robot 1 sits on its goal in robot 0's way; asked to make room it steps into the pocket (seed 0
    # breaks its tie with (3, 0) that way), then returns
    cells, complete = _plan(POCKET, [(0, 0), (2, 0)], [(4, 0), (2, 0)], seed=0)
    assert complete
    assert cells == [
        [[0, 0], [2, 0]],
        [[1, 0], [2, 0]],
        [[2, 0], [2, 1]],
        [[3, 0], [2, 0]],
        [[4, 0], [2, 0]],
    ]


def test_pibt_livelock_ends_at_the_step_limit_and_solve_falls_back_to_a_window():
    # seed 2 breaks the tie the other way: robot 1 is pushed along the corridor to its end, where
    # robot 0 (always the higher priority) cannot pass; PIBT is incomplete, the plan stays valid
    cells, complete = _plan(POCKET, [(0, 0), (2, 0)], [(4, 0), (2, 0)], seed=2, max_steps=30)
    assert not complete and len(cells) == 31 and cells[-1] == [[3, 0], [4, 0]]
    plan = solve("pibt", POCKET, np.array([(0, 0), (2, 0)]), np.array([(4, 0), (2, 0)]), seed=2, window=8)
    assert plan.solver == "pibt-window" and not plan.complete and len(plan.cells) == 9


def test_no_swap_in_a_two_cell_corridor():
    pair = GridMap(np.zeros((1, 2), dtype=bool), name="pair")
    cells, complete = _plan(pair, [(0, 0), (1, 0)], [(1, 0), (0, 0)], max_steps=5)
    assert not complete and all(row == [[0, 0], [1, 0]] for row in cells)


def test_priorities_and_held_robots_of_the_one_step_planner():
    corridor = GridMap(np.zeros((1, 4), dtype=bool), name="corridor4")
    pibt = GridPIBT(corridor, np.array([(3, 0), (1, 0)]), seed=0)
    assert pibt.priority.tolist() == base_priorities(2).tolist() == [0.0, 1 / 3]
    # robot 1 holds its cell (1, 0): robot 0 cannot enter it and waits
    nxt = pibt.step(np.array([(0, 0), (1, 0)]), hold=np.array([False, True]))
    assert nxt.tolist() == [[0, 0], [1, 0]]
    assert pibt.priority.tolist() == [1.0, 1 / 3]  # off its goal +1; on its goal back to the base
    # not held, robot 1 is pushed ahead of robot 0 (no swap: never back into robot 0's cell)
    nxt = pibt.step(np.array([(0, 0), (1, 0)]))
    assert nxt.tolist() == [[1, 0], [2, 0]] and pibt.priority.tolist() == [2.0, 1 + 1 / 3]
    assert pibt.steps == 2


def test_seeded_plans_repeat_and_seeds_break_ties_differently():
    grid_map = random_map(10, 10, 0.1, seed=4)
    starts, goals = place_random(grid_map, 30, None, np.random.default_rng(4))
    plans = [pibt_plan(grid_map, starts, goals, seed=s)[0] for s in (0, 0, 1)]
    assert np.array_equal(plans[0], plans[1])
    assert not (plans[0].shape == plans[2].shape and np.array_equal(plans[0], plans[2]))
    full = solve("pibt", grid_map, starts, goals, seed=0)
    assert full.solver == "pibt" and full.complete and np.array_equal(full.cells, plans[0])


def test_complete_solve_success_beside_pymapfs_pibt():
    # the 30 crowded 6x6 instances of tests/test_planner_distances.py (14 agents): PIBT livelocks on
    # about a third; the compiled PIBT solved 20, pymapf's 21 when this was written
    ours = theirs = 0
    for seed in range(30):
        grid_map = random_map(6, 6, 0.15, seed=seed)
        try:
            starts, goals = place_random(grid_map, 14, None, np.random.default_rng(seed))
        except ValueError:
            continue
        cells, complete = pibt_plan(grid_map, starts, goals, seed=seed)
        assert plan_conflicts(cells, grid_map.blocked) == [] and (cells[0] == starts).all()
        if complete:
            assert (cells[-1] == goals).all()
        ours += complete
        theirs += FieldPIBT(grid_map, seed=seed).solve(pymapf_problem(grid_map, starts, goals)) is not None
    assert ours >= 18 and ours >= theirs - 3, (ours, theirs)


@pytest.mark.skipif(not (MOVINGAI_DIR / "random-32-32-10-random-1.scen").is_file(), reason="no MovingAI")
def test_benchmark_instance_plan_is_pinned():
    # the compiled planner's own plan on the first 16 agents of random-32-32-10-random-1 (pymapf's
    # PIBT, another tie-breaking, has sum of costs 463 and makespan 56 there)
    grid_map = load_map(MOVINGAI_DIR / "random-32-32-10.map")
    speed = load("planner_speed")
    inst = speed.first_k_agents(MOVINGAI_DIR / "random-32-32-10-random-1.scen", 16, grid_map.height)
    goals = np.array(inst["targets"])
    plan = solve("pibt", grid_map, np.array(inst["starts"]), goals, solver_check=True)
    assert plan.complete and len(plan.cells) - 1 == 53 and speed.sum_of_costs(plan.cells, goals) == 430


def test_bad_inputs_name_the_value():
    open4 = GridMap(np.zeros((4, 4), dtype=bool), name="open4")
    walled = GridMap(np.eye(4, dtype=bool), name="eye4")
    with pytest.raises(ValueError, match=r"start cell \[4, 0\] is off the 4x4 map"):
        pibt_plan(open4, np.array([(4, 0)]), np.array([(0, 0)]))
    with pytest.raises(ValueError, match=r"goal cell \[1, 1\] is blocked on 'eye4'"):
        pibt_plan(walled, np.array([(1, 0)]), np.array([(1, 1)]))
    with pytest.raises(ValueError, match="goal cells must be distinct, got 1 repeated"):
        GridPIBT(open4, np.array([(0, 0), (0, 0)]))
    with pytest.raises(ValueError, match="2 starts but 1 goals"):
        pibt_plan(open4, np.array([(0, 0), (1, 0)]), np.array([(0, 0)]))
    with pytest.raises(ValueError, match="max_steps must be >= 0, got -1"):
        pibt_plan(open4, np.array([(0, 0)]), np.array([(1, 0)]), max_steps=-1)
    with pytest.raises(ValueError, match="GridPIBT plans 1 robots, given 2 cells"):
        GridPIBT(open4, np.array([(0, 0)])).step(np.array([(0, 0), (1, 0)]))
    assert default_max_steps(walled, 3) == 12 + 12 + 8


def test_unreachable_goal_is_an_incomplete_plan_without_a_step():
    split = np.zeros((3, 3), dtype=bool)
    split[:, 1] = True
    cells, complete = pibt_plan(GridMap(split, name="split"), np.array([(0, 0)]), np.array([(2, 0)]))
    assert not complete and cells.tolist() == [[[0, 0]]]
