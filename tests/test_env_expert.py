"""The expert: exact distance fields vs brute force, and expert moves that reach the target."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.envs import BUILTIN_MAPS, GridMap, distance_field, get_map, mapf_v0, target_field
from sb3_mapf.envs.actions import ACTION_OFFSETS, ACTION_STEP_COST


def brute_force_distances(blocked: np.ndarray, target: tuple[int, int]) -> np.ndarray:
    """Bellman-Ford relaxation to a fixed point, with the move rule written out independently."""
    h, w = blocked.shape

    def free(c, r):
        return 0 <= c < w and 0 <= r < h and not blocked[r, c]

    dist = np.full((h, w), math.inf)
    dist[target[1], target[0]] = 0.0
    changed = True
    while changed:
        changed = False
        for r in range(h):
            for c in range(w):
                if not free(c, r):
                    continue
                for dx in (-1, 0, 1):
                    for dy in (-1, 0, 1):
                        if (dx, dy) == (0, 0) or not free(c + dx, r + dy):
                            continue
                        if dx and dy and not (free(c + dx, r) and free(c, r + dy)):
                            continue  # no corner cutting
                        cand = dist[r + dy, c + dx] + (math.sqrt(2) if dx and dy else 1.0)
                        if cand < dist[r, c] - 1e-12:
                            dist[r, c] = cand
                            changed = True
    return dist


@settings(max_examples=40, deadline=None)
@given(
    w=st.integers(1, 7),
    h=st.integers(1, 7),
    density=st.floats(0.0, 0.5),
    seed=st.integers(0, 2**31 - 1),
)
def test_distance_field_matches_brute_force(w, h, density, seed):
    rng = np.random.default_rng(seed)
    blocked = rng.random((h, w)) < density
    free = np.argwhere(~blocked)
    if len(free) == 0:
        return
    row, col = free[rng.integers(len(free))]
    gm = GridMap(blocked)
    got = distance_field(gm, (col, row))
    want = brute_force_distances(blocked, (col, row))
    assert np.array_equal(np.isinf(got), np.isinf(want))
    np.testing.assert_allclose(got[np.isfinite(want)], want[np.isfinite(want)], rtol=0, atol=1e-9)
    # The expert action of every reachable cell descends the field by exactly its step cost.
    field = target_field(gm, (col, row))
    for r, c in np.argwhere(np.isfinite(want)):
        a = field.action[r, c]
        if (c, r) == (col, row):
            assert a == 0
            continue
        dx, dy = ACTION_OFFSETS[a]
        assert a != 0
        assert abs(want[r + dy, c + dx] + ACTION_STEP_COST[a] - want[r, c]) < 1e-9


def test_corner_cutting_forbidden():
    # Diagonal from (0, 0) to (1, 1) with (1, 0) blocked must go around: 0,0 -> 0,1 -> 1,1.
    blocked = np.array([[False, True], [False, False]])
    assert distance_field(GridMap(blocked), (1, 1))[0, 0] == 2.0
    assert distance_field(GridMap(np.zeros((2, 2), bool)), (1, 1))[0, 0] == math.sqrt(2)


def test_field_cache_reuses_objects():
    gm = get_map("env3")
    assert target_field(gm, (1, 1)) is target_field(gm, (1, 1))


def test_expert_policy_reaches_target_on_every_map():
    """Following the expert's (continuous-aware) action always reaches the target in time."""
    for name in BUILTIN_MAPS:
        env = mapf_v0.parallel_env(n_agents=1, map_name=name, max_steps=400)
        for ep in range(12):
            env.reset(seed=ep)
            shortest = env._shortest[0]
            steps = 0
            for steps in range(1, 401):  # noqa: B007 - steps is read after the loop
                _, _, term, trunc, info = env.step({"agent_0": int(env._expert[0])})
                if term["agent_0"] or trunc["agent_0"]:
                    break
            assert term["agent_0"], f"{name} episode {ep}: expert did not reach the target"
            # never slower than 1.5x the grid path at max speed (+ homing steps)
            assert steps <= 1.5 * shortest / env.max_speed + 4
            assert info["agent_0"]["collisions_walls"] == 0
