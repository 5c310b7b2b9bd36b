"""World physics: exact hand-computed moves, and invariants under random actions (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.envs import BUILTIN_MAPS, get_map, mapf_v0

R = 0.3


def scenario_env(starts, targets, map_name="env1", **kw):
    env = mapf_v0.parallel_env(
        n_agents=len(starts), map_name=map_name, scenario={"starts": starts, "targets": targets}, **kw
    )
    env.reset(seed=0)
    return env


def act(env, *actions):
    return env.step({a: x for a, x in zip(env.agents, actions, strict=True)})


def test_straight_and_diagonal_moves_have_max_speed():
    env = scenario_env([(5, 5), (9, 9)], [(0, 15), (15, 0)])
    act(env, 1, 2)
    np.testing.assert_allclose(env.world.pos[0], (6.0, 5.5))
    np.testing.assert_allclose(env.world.pos[1], (9.5 + 0.5 / math.sqrt(2), 9.5 + 0.5 / math.sqrt(2)))
    assert env.world.wall_hit.tolist() == [False, False]


def test_border_stops_at_face_and_counts_wall_collision():
    env = scenario_env([(0, 0), (9, 9)], [(5, 5), (15, 0)])
    _, _, _, _, info = act(env, 5, 0)  # west into the border
    np.testing.assert_allclose(env.world.pos[0], (R, 0.5))
    assert info["agent_0"]["collisions_walls"] == 1 and info["agent_0"]["collisions"] == 1
    _, _, _, _, info = act(env, 6, 0)  # south-west: both axes blocked
    np.testing.assert_allclose(env.world.pos[0], (R, R))
    assert info["agent_0"]["collisions_walls"] == 2
    _, _, _, _, info = act(env, 1, 0)  # free move: no new collision
    assert info["agent_0"]["collisions_walls"] == 2
    assert info["agent_0"]["path_length"] == pytest.approx(0.2 + 0.2 + 0.5)


def test_wall_cell_stops_square_at_face():
    gm = get_map("env2")  # (7, 13) and (8, 13) are blocked (file line 3 from the top of 16 rows)
    assert gm.blocked[13, 7] and not gm.blocked[12, 7]
    env = scenario_env([(7, 12), (0, 0)], [(0, 12), (1, 0)], map_name="env2")
    act(env, 3, 0)  # north: square top edge at 13 + ... stops at y = 13 - R
    np.testing.assert_allclose(env.world.pos[0], (7.5, 13 - R))
    assert env.world.wall_hit.tolist() == [True, False]


def test_a_world_of_soft_walls_is_seen_held_out_of_them():
    """A physics that lets a disc into a wall (``soft_walls``: the particle world, MuJoCo robots) is seen,
    by observations and guides, where the wall rule holds it; hard walls see the truth."""
    env = scenario_env([(7, 12), (0, 0)], [(0, 12), (1, 0)], map_name="env2")  # (7, 13) is blocked
    world = env.world
    world.pos = world.pos + np.array([[0.0, 0.4], [0.0, 0.0]])  # agent 0's square 0.2 into the wall
    assert world.seen_pos[0, 1] == pytest.approx(12.9)  # hard walls: pos itself
    world.soft_walls = True
    world.seen_pos = world.perceive()
    np.testing.assert_allclose(world.seen_pos, [[7.5, 13 - R], [0.5, 0.5]])
    np.testing.assert_allclose(world.pos[0], (7.5, 12.9))  # the truth is untouched


def test_agent_contact_is_undone_for_both():
    env = scenario_env([(2, 2), (3, 2)], [(10, 10), (12, 12)])
    _, _, _, _, info = act(env, 1, 0)  # agent_0 would come 0.5 from agent_1 (< 2R)
    np.testing.assert_allclose(env.world.pos, [(2.5, 2.5), (3.5, 2.5)])
    assert [info[a]["collisions_agents"] for a in env.possible_agents] == [1, 1]
    assert [info[a]["collisions_walls"] for a in env.possible_agents] == [0, 0]


def test_chain_of_undone_moves():
    # agent_1 moves into agent_2 and is undone; agent_0 moved into agent_1's old place -> undone too.
    env = scenario_env([(2, 2), (3, 2), (4, 2)], [(10, 10), (12, 12), (14, 14)])
    env.world.pos[:, 0] = [2.5, 3.2, 3.9]
    act(env, 1, 1, 0)
    np.testing.assert_allclose(env.world.pos[:, 0], [2.5, 3.2, 3.9])
    assert env.world.agent_hit.tolist() == [True, True, True]


def _square_is_clear(gm, x, y):
    eps = 1e-7
    for c in range(math.floor(x - R + eps), math.ceil(x + R - eps)):
        for r in range(math.floor(y - R + eps), math.ceil(y + R - eps)):
            if not gm.is_free(c, r):
                return False
    return True


@pytest.mark.parametrize("map_name", BUILTIN_MAPS)
@settings(max_examples=8, deadline=None)
@given(
    n=st.integers(1, 6),
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(st.integers(0, 8), min_size=30, max_size=120),
)
def test_invariants_under_random_actions(map_name, n, seed, actions):
    env = mapf_v0.parallel_env(n_agents=n, map_name=map_name, max_steps=1000)
    env.reset(seed=seed)
    gm = env.grid_map
    rng = np.random.default_rng(seed)
    prev_coll = np.zeros(n)
    for a0 in actions:
        acts = {a: (a0 if i == 0 else int(rng.integers(9))) for i, a in enumerate(env.agents)}
        start = env.world.pos.copy()
        obs, rew, term, trunc, info = env.step(acts)
        pos = env.world.pos
        assert np.isfinite(pos).all()
        step = np.hypot(*(pos - start).T)
        assert (step <= env.max_speed + 1e-9).all()
        for i in range(n):
            x, y = pos[i]
            assert R - 1e-9 <= x <= gm.width - R + 1e-9 and R - 1e-9 <= y <= gm.height - R + 1e-9
            assert _square_is_clear(gm, x, y), f"agent_{i} inside a wall at {(x, y)}"
        if n > 1:
            d = np.hypot(*(pos[:, None] - pos[None]).transpose(2, 0, 1))
            d[np.eye(n, dtype=bool)] = np.inf
            assert d.min() >= 2 * R - 1e-9
        coll = np.array([info[a]["collisions"] for a in env.possible_agents])
        assert (coll >= prev_coll).all() and (coll <= prev_coll + 2).all()
        prev_coll = coll
        for a in env.possible_agents:
            assert env.observation_space(a).contains(obs[a])
            assert math.isfinite(rew[a])
            assert rew[a] == pytest.approx(sum(info[a]["reward_terms"].values()))
        if not env.agents:
            break
