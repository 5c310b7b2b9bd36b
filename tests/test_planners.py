"""The planners: plan validity, collision-free tracking, replanning from any state, ORCA."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymapf.core import find_first_conflict

from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.maps import MOVINGAI_DIR, GridMap, load_map, random_map
from sb3_mapf.evaluation.evaluation import run_episode
from sb3_mapf.methods import make_planner_policy, planner_methods
from sb3_mapf.planners import plan_conflicts, solve
from sb3_mapf.planners.tracking import CENTRE_TOL, RecentreTable, check_geometry, plan_actions
from tests.bench_scripts import load

MOVINGAI = MOVINGAI_DIR
needs_movingai = pytest.mark.skipif(
    not (MOVINGAI / "random-32-32-10-random-1.scen").is_file(), reason=f"MovingAI files not in {MOVINGAI}"
)
OPEN = GridMap(np.zeros((6, 6), dtype=bool), name="open6")


def _instance(grid_map: GridMap, k: int, seed: int) -> dict:
    return load("planner_speed").random_instance(grid_map, k, seed)


def _play(method: str, grid_map: GridMap, inst: dict, max_steps: int = 400, **kwargs):
    env = mapf_v0.parallel_env(
        n_agents=len(inst["starts"]), map_name=grid_map, scenario=inst, max_steps=max_steps
    )
    policy = make_planner_policy(method, **kwargs)
    return run_episode(env, policy, 0), policy, env


# ---------------------------------------------------------------- the independent checker
def test_plan_conflicts_finds_each_kind_by_hand():
    blocked = np.zeros((3, 3), dtype=bool)
    blocked[1, 1] = True
    follow = np.array([[[0, 0], [1, 0]], [[1, 0], [2, 0]]])  # agent 0 moves into the cell agent 1 leaves
    assert plan_conflicts(follow, blocked) == []
    swap = np.array([[[0, 0], [1, 0]], [[1, 0], [0, 0]]])
    assert plan_conflicts(swap, blocked) == ["t=0->1: agents 0 and 1 swap (0, 0) <-> (1, 0)"]
    vertex = np.array([[[0, 0], [2, 0]], [[1, 0], [1, 0]]])
    assert plan_conflicts(vertex, blocked) == ["t=1: vertex conflict of agents [0, 1] at (1, 0)"]
    wall = np.array([[[1, 0]], [[1, 1]]])
    assert plan_conflicts(wall, blocked) == ["t=1: agent 0 at (1, 1) is on a blocked cell"]
    jump = np.array([[[0, 0]], [[1, 2]]])
    assert plan_conflicts(jump, blocked) == ["t=0->1: agent 0 jumps (0, 0) -> (1, 2)"]
    off = np.array([[[0, 0]], [[-1, 0]]])
    assert plan_conflicts(off, blocked) == ["t=1: agent 0 at (-1, 0) is off the 3x3 map"]


# ---------------------------------------------------------------- the tracking claim
def _min_distance(a_i, b_i, a_j, b_j, samples: int = 2001) -> float:
    s = np.linspace(0.0, 1.0, samples)[:, None]
    p_i = np.asarray(a_i) + s * (np.subtract(b_i, a_i))
    p_j = np.asarray(a_j) + s * (np.subtract(b_j, a_j))
    return float(np.hypot(*(p_i - p_j).T).min())


def test_tracking_pair_cases_by_hand():
    # straight follow: constant distance 1
    assert _min_distance((0, 0), (1, 0), (1, 0), (2, 0)) == pytest.approx(1.0)
    # one moves, the other waits beside its path
    assert _min_distance((0, 0), (1, 0), (1, 1), (1, 1)) == pytest.approx(1.0)
    # opposite moves on parallel lanes
    assert _min_distance((0, 0), (1, 0), (1, 1), (0, 1)) == pytest.approx(1.0)
    # perpendicular follow: j leaves (1, 0) upwards while i enters it from the left: 1/sqrt 2
    d = _min_distance((0, 0), (1, 0), (1, 0), (1, 1))
    assert d == pytest.approx(1 / math.sqrt(2), abs=1e-6)
    assert d - 2 * CENTRE_TOL >= 2 * 0.3  # the env's discs, with the re-centring tolerance
    # a swap is what the plans exclude: it would pass through distance 0
    assert _min_distance((0, 0), (1, 0), (1, 0), (0, 0)) == pytest.approx(0.0)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_conflict_free_random_plans_keep_discs_apart(seed):
    """Random valid one-step joint moves on a small grid: every pair stays >= 1/sqrt 2 apart."""
    rng = np.random.default_rng(seed)
    cells = [(c, r) for c in range(4) for r in range(4)]
    a = [cells[k] for k in rng.choice(16, 6, replace=False)]
    moves = [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)]
    b = [tuple(np.add(p, moves[rng.integers(5)])) for p in a]
    plan = np.array([a, b])
    if plan_conflicts(plan, np.zeros((4, 4), dtype=bool)):
        return
    for i in range(6):
        for j in range(i + 1, 6):
            assert _min_distance(a[i], b[i], a[j], b[j]) >= 1 / math.sqrt(2) - 1e-9


def test_plan_actions_by_hand():
    cells = np.array([[[0, 0]], [[1, 0]], [[1, 1]], [[1, 1]], [[0, 1]], [[0, 0]]])
    assert plan_actions(cells, 2)[:, 0].tolist() == [1, 1, 3, 3, 0, 0, 5, 5, 7, 7]


def test_recentre_table_counts():
    table = RecentreTable(0.5)
    got = table.moves_to(np.array([[0.0, 0.0], [0.5, 0.0], [-1.0, 0.5], [0.03, -0.02]]))
    assert got.tolist() == [0, 1, 3, 0]
    offsets = np.random.default_rng(0).uniform(-0.5, 0.5, (500, 2))
    assert table.moves_to(offsets).max() <= 11


def test_geometry_limits_are_clear_errors():
    check_geometry(0.3, 0.5, 0.3)
    with pytest.raises(ValueError, match="agent_radius=0.4"):
        check_geometry(0.4, 0.5, 0.3)
    with pytest.raises(ValueError, match="max_speed=0.3"):
        check_geometry(0.3, 0.3, 0.3)


def test_unknown_method_names_the_allowed_ones():
    with pytest.raises(ValueError, match=r"'astra'.*pibt, lacam, orca"):
        make_planner_policy("astra")
    assert planner_methods() == ("pibt", "lacam", "orca")


# ---------------------------------------------------------------- plans
@pytest.mark.parametrize("solver", ["pibt", "lacam", "pibt-pymapf"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_small_map_plans_are_valid(solver, seed):
    grid_map = random_map(8, 8, 0.2, seed=seed)
    inst = _instance(grid_map, 8, seed)
    plan = solve(solver, grid_map, np.array(inst["starts"]), np.array(inst["targets"]), seed=seed)
    assert plan_conflicts(plan.cells, grid_map.blocked) == []
    assert find_first_conflict(plan.as_paths()) is None
    assert (plan.cells[0] == inst["starts"]).all()
    if plan.complete:
        assert (plan.cells[-1] == inst["targets"]).all()


@needs_movingai
@pytest.mark.parametrize("solver", ["pibt", "lacam", "pibt-pymapf"])
def test_benchmark_map_k32_plan_is_valid(solver):
    grid_map = load_map(MOVINGAI / "random-32-32-10.map")
    inst = load("planner_speed").first_k_agents(
        MOVINGAI / "random-32-32-10-random-1.scen", 32, grid_map.height
    )
    plan = solve(solver, grid_map, np.array(inst["starts"]), np.array(inst["targets"]))
    assert plan.complete and plan.solver == solver
    assert plan_conflicts(plan.cells, grid_map.blocked) == []
    assert find_first_conflict(plan.as_paths()) is None


# ---------------------------------------------------------------- tracking in the env
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    size=st.integers(4, 8),
    density=st.floats(0.0, 0.3),
    k=st.integers(2, 8),
    seed=st.integers(0, 10_000),
    solver=st.sampled_from(["pibt", "lacam"]),
)
def test_tracking_never_collides(size, density, k, seed, solver):
    grid_map = random_map(size, size, density, seed=seed)
    if len(grid_map.free_cells) < k + 1:
        return
    rec, policy, _ = _play(solver, grid_map, _instance(grid_map, k, seed), max_steps=300)
    assert sum(rec.collisions) == 0
    assert policy.filter_waits == 0  # the claim: tracking a valid plan needs no correction
    plan = policy.plan
    # a complete plan is followed to its end when the step limit allows it (LaCAM's first solution
    # can be long on a crowded tiny map: 3 561 grid steps for 4 agents on a 5x5 map with seed 120)
    if solver == "lacam" and plan is not None and plan.complete and 2 * (len(plan.cells) - 1) <= 300:
        assert all(rec.on_target)


@pytest.mark.parametrize("solver", ["pibt", "lacam"])
def test_success_on_small_open_map(solver):
    rec, policy, env = _play(solver, OPEN, _instance(OPEN, 12, 3))
    assert all(rec.on_target) and sum(rec.collisions) == 0
    # makespan of the grid plan at 2 env steps per grid step, then done
    assert rec.steps == 2 * (len(policy.plan.cells) - 1)
    assert policy.n_plans == 1


def test_replans_from_a_state_another_policy_left():
    """Random actions scatter the robots off-centre; the planner re-centres and finishes, no collision."""
    grid_map = random_map(8, 8, 0.15, seed=5)
    inst = _instance(grid_map, 6, 5)
    env = mapf_v0.parallel_env(n_agents=6, map_name=grid_map, scenario=inst, max_steps=500)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(15):
        env.step({a: int(rng.integers(9)) for a in env.agents})
    world = env.world
    assert not np.allclose(world.pos % 1.0, 0.5)  # off-centre
    policy = make_planner_policy("lacam")
    policy.reset(env, 0)
    before = None
    for _ in range(480):
        first = policy.act(world)
        assert np.array_equal(policy.act(world), first)  # asking twice changes nothing
        _, _, term, trunc, infos = env.step({a: int(first[i]) for i, a in enumerate(env.agents)})
        if before is None:
            before = {a: infos[a]["collisions"] for a in infos}
            first_step = {a: infos[a]["collisions"] for a in infos}
        if all(term.values()) or all(trunc.values()):
            break
    assert all(term.values()), "did not reach every target after the perturbation"
    assert {a: infos[a]["collisions"] for a in infos} == first_step
    assert policy.recentre_steps > 0 and policy.n_plans >= 1


def test_act_at_any_reachable_state_is_safe():
    """From many scattered states, one planner step never collides (the safety filter's guarantee)."""
    grid_map = random_map(7, 7, 0.2, seed=2)
    inst = _instance(grid_map, 8, 2)
    env = mapf_v0.parallel_env(n_agents=8, map_name=grid_map, scenario=inst, max_steps=1000)
    env.reset(seed=0)
    policy = make_planner_policy("pibt")
    policy.reset(env, 0)
    rng = np.random.default_rng(1)
    for _ in range(60):
        env.step({a: int(rng.integers(9)) for a in env.agents})
        acts = policy.act(env.world)
        _, _, _, _, infos = env.step({a: int(acts[i]) for i, a in enumerate(env.agents)})
        assert not env.world.agent_hit.any() and not env.world.wall_hit.any()


@needs_movingai
@pytest.mark.slow
@pytest.mark.parametrize("solver", ["pibt", "lacam"])
def test_benchmark_k64_succeeds_without_collisions(solver):
    grid_map = load_map(MOVINGAI / "random-32-32-10.map")
    inst = load("planner_speed").first_k_agents(
        MOVINGAI / "random-32-32-10-random-1.scen", 64, grid_map.height
    )
    rec, policy, _ = _play(solver, grid_map, inst, max_steps=600)
    assert all(rec.on_target) and sum(rec.collisions) == 0 and policy.filter_waits == 0


# ---------------------------------------------------------------- orca
def test_orca_reaches_targets_on_an_empty_map():
    empty = GridMap(np.zeros((10, 10), dtype=bool), name="empty10")
    # one robot against two on parallel lanes: it must weave between them
    inst = {"starts": [(1, 2), (8, 5), (1, 7)], "targets": [(8, 2), (1, 5), (8, 8)]}
    env = mapf_v0.parallel_env(n_agents=3, map_name=empty, scenario=inst, max_steps=200)
    rec = run_episode(env, make_planner_policy("orca"), 0)
    assert all(rec.on_target) and sum(rec.collisions) == 0
    assert rec.steps < 30  # alone, each needs about 7 / 0.5 = 14 steps


def test_orca_obstacles_cover_blocked_cells_and_border():
    from sb3_mapf.planners.orca import obstacle_rectangles

    blocked = np.zeros((2, 3), dtype=bool)
    blocked[0, 1] = True
    rects = obstacle_rectangles(GridMap(blocked))
    covered = {(x, y) for x0, y0, x1, y1 in rects for x in range(x0, x1) for y in range(y0, y1)}
    ring = {(x, y) for x in range(-1, 4) for y in range(-1, 3)} - {(x, y) for x in range(3) for y in range(2)}
    assert covered == ring | {(1, 0)}


# ---------------------------------------------------------------- the benchmark script
@needs_movingai
def test_planner_speed_quick_runs(capsys):
    load("planner_speed").main(["--quick", "--no-tracking"])
    out = capsys.readouterr().out
    assert out.count("ours ok, pymapf's ok; solved") == 6 and "INVALID" not in out
    # the peer (pymapf's own classes, its pure-Python tables) makes the very same plans as the
    # pymapf solvers with compiled distances; the compiled PIBT is set beside pymapf's PIBT
    assert out.count(", same plan") == 4
    assert out.count("pymapf pibt / compiled pibt: x") == 2
