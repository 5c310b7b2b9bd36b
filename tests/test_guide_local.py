"""The ``local-astar`` guide: by-hand cases on tiny maps, its equality with the blind expert when
nobody is in view, and the property that it never moves into a cell a visible agent covers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.actions import ACTION_OFFSETS
from sb3_mapf.envs.guides import guide_actions
from sb3_mapf.envs.guides.astar import expert_actions
from sb3_mapf.envs.guides.local_astar import local_actions
from sb3_mapf.envs.layout import WINDOW_RADIUS
from sb3_mapf.envs.maps import parse_map, random_map
from sb3_mapf.envs.world import World

STOP, E, NE, N, NW, W, SW, S, SE = range(9)
R = 0.3  # the env's default disc radius (cells)

#: 5 rows x 12 columns, all free
OPEN = parse_map("type octile\nheight 5\nwidth 12\nmap\n" + "............\n" * 5, name="open5x12")
#: one row of 12 free cells
CORRIDOR = parse_map("type octile\nheight 1\nwidth 12\nmap\n............\n", name="corridor12")


def world(grid, starts, targets) -> World:
    w = World(grid, len(starts), max_speed=0.5, agent_radius=R, goal_tolerance=0.3)
    w.reset(np.array(starts, dtype=np.float64), np.array(targets, dtype=np.int64))
    return w


def test_no_robot_in_view_is_the_blind_expert():
    # agent 1 is 9 columns away, outside agent 0's window (and agent 0 outside agent 1's)
    w = world(OPEN, [(1.5, 2.5), (10.5, 4.5)], [(10, 2), (1, 0)])
    # agent 1: 5 W and 4 SW moves in any order, ties to the lowest action
    assert expert_actions(w).tolist() == [E, W]
    assert local_actions(w).tolist() == [E, W]


def test_a_robot_on_the_blind_path_is_gone_around():
    # agent 1 stands on the cell east of agent 0: E is covered, and NE and SE pass its corner; N and S
    # cost the same (ties to the lowest action); agent 1's target is its own cell: it is on target
    w = world(OPEN, [(1.5, 2.5), (2.5, 2.5)], [(10, 2), (2, 2)])
    assert expert_actions(w).tolist() == [E, STOP]
    assert local_actions(w).tolist() == [N, STOP]


def test_a_target_inside_the_window_ends_the_search():
    # target 2 cells east behind agent 1: around it without cutting its corners, N, E, E, S (4), the
    # same cost by the south
    w = world(OPEN, [(1.5, 2.5), (2.5, 2.5)], [(3, 2), (2, 2)])
    assert local_actions(w).tolist() == [N, STOP]
    # with (2, 3) also covered (agent 2) the way by the north is 6: the south (4) is taken
    w = world(OPEN, [(1.5, 2.5), (2.5, 2.5), (2.5, 3.5)], [(3, 2), (2, 2), (2, 3)])
    assert local_actions(w).tolist() == [S, STOP, STOP]


def test_a_robot_outside_the_window_is_ignored():
    # In a corridor, agent 1 blocks the way for good; agent 0 sees it only once its centre's cell is
    # within WINDOW_RADIUS columns: then no path is left and it stops.
    assert WINDOW_RADIUS == 4
    outside = world(CORRIDOR, [(1.5, 0.5), (6.5, 0.5)], [(10, 0), (6, 0)])
    assert local_actions(outside).tolist() == [E, STOP]
    inside = world(CORRIDOR, [(1.5, 0.5), (5.5, 0.5)], [(10, 0), (5, 0)])
    assert expert_actions(inside).tolist() == [E, STOP]
    assert local_actions(inside).tolist() == [STOP, STOP]


def test_blocked_in_completely_stops():
    # agents 1 and 2 on both sides in the corridor
    w = world(CORRIDOR, [(3.5, 0.5), (2.5, 0.5), (4.5, 0.5)], [(10, 0), (0, 0), (11, 0)])
    assert expert_actions(w).tolist() == [E, W, E]
    assert local_actions(w).tolist() == [STOP, W, E]


def test_on_target_stops():
    w = world(OPEN, [(5.5, 2.5), (3.5, 2.5)], [(5, 2), (9, 2)])
    assert w.on_target.tolist() == [True, False]
    assert local_actions(w)[0] == STOP


def test_a_disc_covers_the_cells_it_overlaps():
    # agent 1 at (3.2, 2.5): its disc reaches 0.1 into cell (2, 2) east of agent 0, which is covered
    # (E, and NE past its corner, are out: N); at (3.3, 2.5) it only touches it: (2, 2) is free, and NE
    # (around (3, 2) without cutting its corner) is allowed again
    w = world(OPEN, [(1.5, 2.5), (3.2, 2.5)], [(10, 2), (3, 2)])
    assert local_actions(w)[0] == N
    w = world(OPEN, [(1.5, 2.5), (3.3, 2.5)], [(10, 2), (3, 2)])
    assert local_actions(w)[0] == NE


def test_env_shows_local_astar():
    env = mapf_v0.parallel_env(n_agents=4, map_name="env3", guide="local-astar", max_steps=30)
    obs, _ = env.reset(seed=1)
    for _ in range(30):
        want = local_actions(env.world)
        assert env._expert.tolist() == want.tolist() == guide_actions(env.world, "local-astar").tolist()
        obs, *_ = env.step(dict(zip(env.agents, want.tolist(), strict=True)))
        if not env.agents:
            break


@pytest.mark.parametrize("map_name", ["env1", "env2", "env3", "env4", "env5"])
def test_alone_it_is_the_blind_expert(map_name):
    """With one agent nothing is ever covered: the window's costs are the field's and every action
    the blind expert's, wherever the agent is (half expert, half random moves)."""
    env = mapf_v0.parallel_env(n_agents=1, map_name=map_name, max_steps=60)
    rng = np.random.default_rng(0)
    for seed in range(4):
        env.reset(seed=seed)
        while env.agents:
            blind = expert_actions(env.world)
            assert local_actions(env.world).tolist() == blind.tolist()
            a = int(blind[0]) if rng.random() < 0.5 else int(rng.integers(9))
            env.step({env.agents[0]: a})


def covered_by_visible(world: World, i: int, col: int, row: int) -> bool:
    """Plain reference: does an agent whose centre's cell is in i's window overlap cell (col, row)?"""
    c, rw = np.floor(world.seen_pos[i]).astype(int)
    if (col, row) == (c, rw):
        return False
    for j in range(world.n_agents):
        if j == i:
            continue
        x, y = world.seen_pos[j]
        if max(abs(math.floor(x) - c), abs(math.floor(y) - rw)) > WINDOW_RADIUS:
            continue
        gx = max(col - x, x - col - 1.0, 0.0)
        gy = max(row - y, y - row - 1.0, 0.0)
        if math.hypot(gx, gy) < R - 1e-9:
            return True
    return False


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n_agents=st.integers(2, 10),
    density=st.floats(0.0, 0.3),
    size=st.tuples(st.integers(4, 14), st.integers(4, 14)),
)
def test_never_moves_into_a_covered_cell(seed, n_agents, density, size):
    grid = random_map(size[0], size[1], density, seed=seed)
    if len(grid.free_cells) < 2 * n_agents + 2:
        return
    env = mapf_v0.parallel_env(n_agents=n_agents, map_name=grid, max_steps=25)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    while env.agents:
        world = env.world
        actions = local_actions(world)
        for i, a in enumerate(actions.tolist()):
            c, rw = np.floor(world.seen_pos[i]).astype(int)
            dc, dr = ACTION_OFFSETS[a]
            assert a == STOP or not covered_by_visible(world, i, c + dc, rw + dr), (i, a)
        # half the agents follow it, the others move at random, so that crowds form
        mixed = np.where(rng.random(n_agents) < 0.5, actions, rng.integers(0, 9, n_agents))
        env.step(dict(zip(env.agents, mixed.tolist(), strict=True)))


def test_no_diagonal_past_a_covered_cell():
    # agent 1 on the cell east of agent 0, target NE of agent 0: the diagonal NE would pass agent 1's
    # cell, as past a wall corner; N then E (cost 2) is left, while the blind expert cuts it (sqrt 2)
    w = world(OPEN, [(1.5, 2.5), (2.5, 2.5)], [(2, 3), (2, 2)])
    assert expert_actions(w).tolist() == [NE, STOP]
    assert local_actions(w).tolist() == [N, STOP]
    # the same corner from the north: agent 1 on the cell north of agent 0, E then N is left
    w = world(OPEN, [(1.5, 2.5), (1.5, 3.5)], [(2, 3), (1, 3)])
    assert local_actions(w).tolist() == [E, STOP]


def test_the_cell_a_robot_heads_to_is_blocked():
    # agent 1 at (2.5, 3.3) overlaps (2, 3) only (it touches (2, 2)); at rest agent 0 goes E under it
    w = world(OPEN, [(1.5, 2.5), (2.5, 3.3)], [(10, 2), (2, 3)])
    assert local_actions(w)[0] == E
    # moving south by 0.5 per step it heads to (2, 2), east of agent 0: E is out, and so are NE and SE
    # past its corner; around by the south (S, E, E, NE, ...) is shorter than by the north
    w.vel = np.array([[0.0, 0.0], [0.0, -0.5]])
    assert local_actions(w)[0] == S
    # moving north it heads to (2, 3), which it already covers: E again
    w.vel = np.array([[0.0, 0.0], [0.0, 0.5]])
    assert local_actions(w)[0] == E
