"""Episode set-up: random placement (reliable on full maps), the step limit, reset and action errors."""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.envs import GridMap, distance_field, get_map, mapf_v0
from sb3_mapf.envs.mapf_v0 import AUTO_MIN_STEPS, AUTO_STEPS_PER_PATH, auto_max_steps
from sb3_mapf.envs.maps import BUILTIN_MAPS
from sb3_mapf.envs.placement import place_random


def _valid(grid_map, starts, targets, n, rng_range=None):
    lo, hi = rng_range if rng_range is not None else (0.0, math.inf)
    assert starts.shape == targets.shape == (n, 2)
    assert len({tuple(s) for s in starts.tolist()}) == n and len({tuple(t) for t in targets.tolist()}) == n
    for s, t in zip(starts.tolist(), targets.tolist(), strict=True):
        d = distance_field(grid_map, tuple(t))[s[1], s[0]]
        assert math.isfinite(d) and max(lo, 1.0) <= d <= hi


def test_team_that_fills_a_corridor_is_placed_on_every_seed():
    # 3 agents on a 3-cell corridor: the greedy draw used to get stuck on 58 of 200 seeds.
    corridor = GridMap(np.zeros((1, 3), dtype=bool), name="corridor")
    env = mapf_v0.parallel_env(n_agents=3, map_name=corridor, max_steps=5)
    for seed in range(200):
        env.reset(seed=seed)
        _valid(corridor, (env.world.pos - 0.5).astype(np.int64), env.world.target_cells, 3)


def test_agents_never_get_a_target_in_another_region():
    # Two regions of 2 cells: with "any distance" the old draw paired cells across the wall.
    blocked = np.ones((3, 5), dtype=bool)
    blocked[1, 0:2] = False
    blocked[1, 3:5] = False
    two = GridMap(blocked, name="two")
    env = mapf_v0.parallel_env(n_agents=2, map_name=two, max_steps=5)
    for seed in range(50):
        env.reset(seed=seed)
        assert np.isfinite(env._shortest).all()


def _brute_force_feasible(grid_map, n, lo, hi):
    cells = [tuple(c) for c in grid_map.free_cells.tolist()]
    dist = {t: distance_field(grid_map, t) for t in cells}
    ok = {
        (t, s)
        for t in cells
        for s in cells
        if math.isfinite(dist[t][s[1], s[0]]) and max(lo, 1.0) <= dist[t][s[1], s[0]] <= hi
    }
    for targets in itertools.combinations(cells, n):
        for starts in itertools.permutations(cells, n):
            if all((t, s) in ok for t, s in zip(targets, starts, strict=True)):
                return True
    return False


@settings(max_examples=60, deadline=None)
@given(
    w=st.integers(1, 4),
    h=st.integers(1, 3),
    density=st.floats(0.0, 0.5),
    map_seed=st.integers(0, 1000),
    n=st.integers(1, 4),
    lo=st.sampled_from([0.0, 1.0, 1.5, 2.0, 3.0]),
    width=st.sampled_from([0.0, 0.5, 1.0, math.inf]),
    seed=st.integers(0, 1000),
)
def test_placement_succeeds_exactly_when_a_placement_exists(w, h, density, map_seed, n, lo, width, seed):
    blocked = np.random.default_rng(map_seed).random((h, w)) < density
    if blocked.all() or int((~blocked).sum()) > 6:
        return
    gm = GridMap(blocked)
    if n > int((~blocked).sum()):
        return
    rng_range = (lo, lo + width)
    feasible = _brute_force_feasible(gm, n, *rng_range)
    if feasible:
        starts, targets = place_random(gm, n, rng_range, np.random.default_rng(seed))
        _valid(gm, starts, targets, n, rng_range)
    else:
        with pytest.raises(ValueError, match="cannot place"):
            place_random(gm, n, rng_range, np.random.default_rng(seed))


def test_impossible_range_is_refused_at_construction():
    # path length exactly 2 on a 3-cell corridor: only the two ends pair up, so 2 agents fit, not 3
    corridor = GridMap(np.zeros((1, 3), dtype=bool))
    mapf_v0.parallel_env(n_agents=2, map_name=corridor, start_target_range=(2, 2)).reset(seed=4)
    with pytest.raises(ValueError, match="cannot place 3 agents.*at most 2 agents fit"):
        mapf_v0.parallel_env(n_agents=3, map_name=corridor, start_target_range=(2, 2))


def test_placement_draws_are_unchanged_where_the_greedy_draw_succeeds():
    # On maps with room the random stream is the one the env always used: same seeds, same episodes.
    env = mapf_v0.parallel_env(n_agents=4, map_name="env3")
    env.reset(seed=12)
    a = (env.world.pos.copy(), env.world.target_cells.copy())
    env.reset(seed=12)
    assert np.array_equal(a[0], env.world.pos) and np.array_equal(a[1], env.world.target_cells)


# ---------------------------------------------------------------------------------------------- step limit
@pytest.mark.parametrize("name", BUILTIN_MAPS)
def test_auto_step_limit_is_the_papers_200_on_every_builtin_episode(name):
    gm = get_map(name)
    cells = [tuple(c) for c in gm.free_cells.tolist()]
    diameter = max(float(np.max(distance_field(gm, c)[~gm.blocked])) for c in cells)
    assert auto_max_steps([diameter], 0.5) == AUTO_MIN_STEPS == 200
    env = mapf_v0.parallel_env(n_agents=4, map_name=name)  # default max_steps: "auto"
    for seed in range(5):
        env.reset(seed=seed)
        assert env.max_steps == 200


def test_auto_step_limit_follows_a_long_map_and_truncates_there():
    gm = get_map("maze-31-31-1-s0")
    far = [tuple(c) for c in gm.free_cells.tolist()]
    dist = distance_field(gm, far[0])
    end = np.unravel_index(np.argmax(np.where(np.isfinite(dist), dist, -1)), dist.shape)
    longest = float(dist[end])
    env = mapf_v0.parallel_env(
        n_agents=1, map_name=gm, scenario={"starts": [(int(end[1]), int(end[0]))], "targets": [far[0]]}
    )
    env.reset(seed=0)
    expected = math.ceil(AUTO_STEPS_PER_PATH * longest / 0.5)
    assert expected > 200 and env.max_steps == expected
    steps = 0
    while env.agents:
        _, _, term, trunc, _ = env.step({"agent_0": 0})
        steps += 1
    assert steps == expected and trunc["agent_0"] and not term["agent_0"]


def test_explicit_step_limit_wins_and_none_means_auto():
    assert mapf_v0.parallel_env(max_steps=37, map_name="random-64-64-10").max_steps_setting == 37
    env = mapf_v0.parallel_env(max_steps=37, map_name="random-64-64-10")
    env.reset(seed=0)
    assert env.max_steps == 37
    assert mapf_v0.parallel_env(max_steps=None).max_steps_setting == "auto"
    with pytest.raises(ValueError, match="max_steps must be an integer >= 1, 'auto' or None, got 'long'"):
        mapf_v0.parallel_env(max_steps="long")


# ---------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("seed", [-1, 1.5, True, "3"])
def test_reset_seed_error_names_the_seed_and_what_is_allowed(seed):
    env = mapf_v0.parallel_env(n_agents=2)
    with pytest.raises(
        ValueError, match=re.escape(f"reset seed must be None or an integer >= 0, got {seed!r}")
    ):
        env.reset(seed=seed)


@pytest.mark.parametrize("action", [2**70, 2**63, np.uint64(2**64 - 1), -(2**70), 9])
def test_huge_actions_get_a_clear_error(action):
    env = mapf_v0.parallel_env(n_agents=2)
    env.reset(seed=0)
    with pytest.raises(
        ValueError, match=re.escape(f"action for agent_0 must be an integer in [0, 8], got {action!r}")
    ):
        env.step({"agent_0": action, "agent_1": 0})
