"""The ``yield`` guide (World.yield_actions): its safety rule, by hand and as a property, and in the env."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.benchmark.scripted import EXPERT_SLICE, ExpertPolicy
from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.actions import ACTION_DIRECTIONS
from sb3_mapf.envs.guides import yield_kernels
from sb3_mapf.envs.guides.astar import expert_actions
from sb3_mapf.envs.guides.yield_guide import yield_actions
from sb3_mapf.envs.maps import parse_map, random_map

#: How an error message lists the guides (the regular expression's brackets escaped).
ALL_GUIDES = r"\['astar', 'yield', 'local-astar'\]"
R, V = 0.3, 0.5  # the env's default disc radius and speed (cells)


def safe(i, target, pos, moving):
    pos = np.asarray(pos, dtype=np.float64)
    others = np.array([j for j in range(len(pos)) if j != i], dtype=np.int64)
    moving = np.asarray(moving)
    return yield_kernels.yield_move_safe(i, target[0], target[1], pos, moving, R, V, others, len(others))


def test_margins_by_hand():
    # j is right of i: j has priority. If j moved last step it may come 0.5 closer: keep 2r + v = 1.1.
    pos = [(0.0, 0.0), (1.6, 0.0)]
    assert safe(0, (0.45, 0.0), pos, [False, True])  # gap 1.15
    assert not safe(0, (0.55, 0.0), pos, [False, True])  # gap 1.05 < 1.1
    # j stood still: 2r = 0.6 is enough (a restarting j gives way itself)
    assert safe(0, (0.95, 0.0), pos, [False, False])  # gap 0.65
    assert not safe(0, (1.05, 0.0), pos, [False, False])  # gap 0.55
    # i has priority over j (j is left): 2r if i moved last step, 2r + v if i restarts
    assert safe(1, (0.65, 0.0), pos, [False, True])  # gap 0.65
    assert not safe(1, (0.65, 0.0), pos, [False, False])  # restarting: needs 1.1
    assert safe(1, (1.15, 0.0), pos, [False, False])  # gap 1.15
    # same column: the one further up has priority
    pos = [(0.0, 0.0), (0.0, 1.6)]
    assert not safe(0, (0.0, 0.55), pos, [False, True])
    assert safe(1, (0.0, 0.65), pos, [False, True])
    # agents outside the 9x9 window are not seen (and cannot be reached in one step anyway)
    assert safe(0, (0.5, 0.0), [(0.0, 0.0), (4.6, 0.0)], [False, True])


moves = st.integers(0, 8)


@settings(max_examples=400, deadline=None)
@given(
    x=st.floats(-2.0, 2.0),
    y=st.floats(-2.0, 2.0),
    moving=st.tuples(st.booleans(), st.booleans()),
    a=moves,
    b=moves,
)
def test_two_agents_following_the_rule_never_overlap(x, y, moving, a, b):
    """The pair cases of the rule's proof: whatever both choose among allowed moves, no overlap."""
    if math.hypot(x, y) < 2 * R + 1e-9:
        return  # starts never overlap
    pos = np.array([[0.0, 0.0], [x, y]])
    new = [pos[k] + ACTION_DIRECTIONS[m] * V for k, m in ((0, a), (1, b))]
    allowed = [m == 0 or safe(k, new[k], pos, moving) for k, m in ((0, a), (1, b))]
    if all(allowed):
        assert np.linalg.norm(new[0] - new[1]) >= 2 * R - 1e-9


def run(env, policy, seed=0):
    obs, infos = env.reset(seed=seed)
    policy.reset(env, seed)
    actions = []
    while env.agents:
        act = policy(obs)
        actions.append(tuple(act.values()))
        obs, _, _, _, infos = env.step(act)
    return actions, infos


OPEN = parse_map("type octile\nheight 3\nwidth 9\nmap\n" + ".........\n" * 3, name="open3")


def test_head_on_by_hand():
    """Two agents swap ends of a 3-row room: the blind expert pushes into the other for ever."""
    scenario = {"starts": [(0, 1), (8, 1)], "targets": [(8, 1), (0, 1)]}
    kwargs = {"n_agents": 2, "map_name": OPEN, "max_steps": 60, "scenario": scenario}
    actions, infos = run(mapf_v0.parallel_env(guide="astar", **kwargs), ExpertPolicy("astar"))
    assert actions[6] == (1, 5) and infos["agent_0"]["collisions_agents"] > 40
    assert not any(i["on_target"] for i in infos.values())
    actions, infos = run(mapf_v0.parallel_env(guide="yield", **kwargs), ExpertPolicy("yield"))
    # Steps 1-7: both go straight (E, W), gaps 7 -> 1.0: agent 1 has priority (further right),
    # at gap 2.0 both moving: agent 0 keeps 1.1 from agent 1 (1.5 after its move), agent 1 keeps
    # 0.6 from agent 0 (1.5): allowed. At gap 1.0 neither straight move is allowed: both turn off.
    assert actions[:7] == [(1, 5)] * 7
    assert actions[7][0] != 1 and actions[7][1] != 5
    assert all(i["on_target"] and i["collisions"] == 0 for i in infos.values())
    assert len(actions) < 60


@pytest.mark.parametrize("map_name", ["env1", "env2", "env3", "env4", "env5", "unknown"])
def test_following_the_yield_guide_never_collides(map_name):
    env = mapf_v0.parallel_env(n_agents=8, map_name=map_name, max_steps=100, guide="yield")
    policy = ExpertPolicy("yield")
    for seed in range(5):
        _, infos = run(env, policy, seed)
        assert all(i["collisions"] == 0 for i in infos.values()), (map_name, seed)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n_agents=st.integers(2, 10),
    density=st.floats(0.0, 0.35),
    size=st.tuples(st.integers(5, 14), st.integers(5, 14)),
)
def test_following_the_yield_guide_never_collides_on_random_maps(seed, n_agents, density, size):
    grid = random_map(size[0], size[1], density, seed=seed)
    if len(grid.free_cells) < 2 * n_agents + 2:
        return
    env = mapf_v0.parallel_env(n_agents=n_agents, map_name=grid, max_steps=40, guide="yield")
    _, infos = run(env, ExpertPolicy("yield"), seed)
    assert all(i["collisions"] == 0 for i in infos.values())


def test_observation_shows_the_guide():
    for guide in ("astar", "yield"):
        env = mapf_v0.parallel_env(n_agents=6, map_name="env2", max_steps=30, guide=guide)
        obs, _ = env.reset(seed=3)
        world = env.unwrapped.world
        for _ in range(30):
            expert = expert_actions(world)
            want = yield_actions(world, expert) if guide == "yield" else expert
            got = [int(np.argmax(obs[a][EXPERT_SLICE])) for a in env.agents]
            assert got == want.tolist()
            obs, *_ = env.step({a: int(want[i]) for i, a in enumerate(env.agents)})
            if not env.agents:
                break


def test_astar_policy_stays_blind_on_a_yield_env():
    """The scripted baselines read the world, not the env's guide: 'astar' is the paper's expert."""
    env = mapf_v0.parallel_env(n_agents=4, map_name="env1", guide="yield")
    obs, _ = env.reset(seed=0)
    policy = ExpertPolicy("astar")
    policy.reset(env, 0)
    assert list(policy(obs).values()) == expert_actions(env.unwrapped.world).tolist()
    with pytest.raises(ValueError, match=rf"guide must be one of {ALL_GUIDES}, got 'nope'"):
        ExpertPolicy("nope")


def test_bad_guide():
    with pytest.raises(ValueError, match=rf"guide must be one of {ALL_GUIDES}, got 'A\*'"):
        mapf_v0.parallel_env(guide="A*")
