"""Fuzzing mapf_v0 with random and adversarial actions on every built-in map and random maps.

100 800 env steps in total (built-in maps: 6 maps x 5 team sizes x 6 policies x 280 steps; random
maps: 84 maps x 600 steps, 1-16 agents); after every step: no exception, every
observation and reward finite, observations inside the observation space, and the world invariants
of :mod:`sb3_mapf.envs.world`: no agent's square in a wall or outside the map, no two discs overlapping.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sb3_mapf.envs import ACTION_OFFSETS, BUILTIN_MAPS, GridMap, get_map, mapf_v0, random_map
from sb3_mapf.envs.guides.astar import expert_actions

EPS = 1e-7
STEPS_PER_CASE = 280


def _policy(kind: str, env, rng: np.random.Generator, t: int) -> np.ndarray:
    """Actions for all agents: random, adversarial or the expert's."""
    world = env.unwrapped.world
    n = env.n_agents
    if kind == "random":
        return rng.integers(0, 9, size=n)
    if kind == "walls":  # into a blocked neighbour cell if there is one, else towards the nearest border
        padded = np.pad(world.grid_map.blocked, 1, constant_values=True)
        col, row = (np.floor(world.pos).astype(int) + 1).T
        blocked = padded[row[:, None] + ACTION_OFFSETS[1:, 1], col[:, None] + ACTION_OFFSETS[1:, 0]]  # (N, 8)
        pick = np.argmax(blocked + rng.random(blocked.shape) * 0.5, axis=1) + 1  # a random blocked one
        w, h = world.grid_map.width, world.grid_map.height
        border = np.array((1, 3, 5, 7))[np.argmin(np.stack([w - col, h - row, col, row], axis=1), axis=1)]
        return np.where(blocked.any(axis=1), pick, border)
    if kind == "converge":  # everybody towards one cell (the first agent's target)
        goal = world.target_pos[0]
        d = goal - world.pos
        scores = d @ ACTION_OFFSETS[1:].T.astype(float)
        return np.argmax(scores, axis=1) + 1
    if kind == "oscillate":  # back and forth along a random axis, period 2
        base = rng.integers(1, 9, size=n) if t == 0 else env._fuzz_base
        env._fuzz_base = base
        return base if t % 2 == 0 else ((base - 1 + 4) % 8) + 1
    if kind == "expert":
        return expert_actions(world)
    if kind == "stop":
        return np.zeros(n, dtype=int)
    raise ValueError(kind)


def _check_world(env) -> None:
    world = env.unwrapped.world
    grid: GridMap = world.grid_map
    r = world.radius
    pos = world.pos
    assert np.all(np.isfinite(pos))
    assert np.all(pos - r >= -EPS) and np.all(pos[:, 0] + r <= grid.width + EPS)
    assert np.all(pos[:, 1] + r <= grid.height + EPS)
    # the agent's square [x-r, x+r] x [y-r, y+r] (2r < 1: at most 2 x 2 cells) touches no blocked cell
    lo = np.floor(pos - r + EPS).astype(int)
    hi = np.ceil(pos + r - EPS).astype(int) - 1
    b = grid.blocked
    inside = b[lo[:, 1], lo[:, 0]] | b[lo[:, 1], hi[:, 0]] | b[hi[:, 1], lo[:, 0]] | b[hi[:, 1], hi[:, 0]]
    assert not inside.any(), f"agents {np.flatnonzero(inside)} at {pos[inside]} overlap a wall"
    if len(pos) > 1:
        d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
        d[np.eye(len(pos), dtype=bool)] = np.inf
        assert d.min() >= 2 * r - 1e-6, f"discs overlap: min distance {d.min()} < {2 * r}"


def _run_case(grid, n_agents: int, kind: str, seed: int, steps: int = STEPS_PER_CASE) -> int:
    rng = np.random.default_rng(seed)
    env = mapf_v0.parallel_env(n_agents=n_agents, map_name=grid, max_steps=50)
    space = env.observation_space("agent_0")
    obs, infos = env.reset(seed=seed)
    done_steps = 0
    t = 0
    for _ in range(steps):
        acts = _policy(kind, env, rng, t)
        obs, rewards, terms, truncs, infos = env.step({a: int(acts[i]) for i, a in enumerate(env.agents)})
        t += 1
        done_steps += 1
        stacked = np.stack(list(obs.values()))
        assert np.all(np.isfinite(stacked)), f"non-finite observation ({kind}, seed {seed})"
        assert np.all(stacked >= space.low - 1e-6) and np.all(stacked <= space.high + 1e-6), (
            "obs outside its space"
        )
        assert all(math.isfinite(r) for r in rewards.values()), f"non-finite reward ({kind}, seed {seed})"
        for info in infos.values():
            assert all(math.isfinite(v) for v in info["reward_terms"].values())
            assert info["collisions"] == info["collisions_agents"] + info["collisions_walls"] >= 0
        _check_world(env)
        if any(terms.values()) or any(truncs.values()):
            obs, infos = env.reset(seed=int(rng.integers(2**31)))
            t = 0
    return done_steps


KINDS = ("random", "walls", "converge", "oscillate", "expert", "stop")


@pytest.mark.slow
@pytest.mark.parametrize("map_name", BUILTIN_MAPS)
def test_fuzz_builtin_maps(map_name):
    grid = get_map(map_name)
    total = 0
    for k, n_agents in enumerate((1, 2, 4, 8, 16)):
        for j, kind in enumerate(KINDS):
            total += _run_case(grid, n_agents, kind, seed=1000 * k + j)
    assert total == 5 * len(KINDS) * STEPS_PER_CASE  # 8400 per map, 50 400 on the six maps


@pytest.mark.slow
@pytest.mark.parametrize("block", range(4))
def test_fuzz_random_maps(block):
    rng = np.random.default_rng(block)
    total = 0
    for case in range(21):  # 21 x 600 steps per block: 50 400 steps on 84 random maps
        w, h = int(rng.integers(3, 25)), int(rng.integers(3, 25))
        grid = random_map(w, h, obstacle_density=float(rng.uniform(0, 0.45)), seed=int(rng.integers(2**31)))
        free = int((~grid.blocked).sum())
        n_agents = int(rng.integers(1, 17))
        n_agents = max(1, min(n_agents, free // 2))  # distinct starts and targets
        try:
            env = mapf_v0.parallel_env(n_agents=n_agents, map_name=grid)
        except ValueError as exc:  # too crowded to place: must be said clearly, not crash later
            assert "place" in str(exc)
            continue
        env.close()
        total += _run_case(grid, n_agents, KINDS[case % len(KINDS)], seed=case + 100 * block, steps=600)
    assert total > 0
