"""The cell buckets change the cost of a step, not its result.

Random rollouts of ``mapf_v0`` (random maps, dense and sparse teams of up to 64, both guides,
fast and fat discs) run twice: once with the frozen all-pairs kernels of
``tests/reference_kernels.py`` (what the env computed before it had cell buckets) and once with
the env's own kernels, forced onto the bucket path and onto the pairwise path. Positions,
velocities, collision flags, guide actions, observations, rewards and infos must be identical,
bit for bit, at every step.
"""

from __future__ import annotations

import numpy as np
import pytest
import reference_kernels as ref
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sb3_mapf.envs import mapf_v0, random_map
from sb3_mapf.envs import observation as observation_module
from sb3_mapf.envs.actions import ACTION_OFFSETS
from sb3_mapf.envs.world import World


class ReferenceWorld(World):
    """A world whose physics and yield guide are the all-pairs reference kernels."""

    def step(self, actions: np.ndarray) -> None:
        n = self.n_agents
        new, vel = np.empty((n, 2)), np.empty((n, 2))
        wall_hit, agent_hit, on_target = (np.empty(n, dtype=bool) for _ in range(3))
        t = self.tables
        ref.physics_step(
            self.pos, actions, self.moves, t.padded, t.pad, self.radius, self.target_cells,
            self.goal_tolerance, new, vel, wall_hit, agent_hit, on_target,
        )  # fmt: skip
        self.pos, self.vel, self.last_action = new, vel, actions
        self.wall_hit, self.agent_hit, self.on_target = wall_hit, agent_hit, on_target

    def yield_actions(self, expert, backoff=0.8, backoff_range=2.5):
        out = np.empty(self.n_agents, dtype=np.int64)
        t = self.tables
        ref.yield_actions(
            self.pos, self.vel, self.on_target, np.ascontiguousarray(expert, dtype=np.int64), self.field_nbr,
            ACTION_OFFSETS, self.moves, t.padded, t.pad, self.radius, self.max_speed, float(backoff),
            float(backoff_range), out,
        )  # fmt: skip
        return out


def reference_observations(world: World, expert: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n, t = world.n_agents, world.tables
    obs = np.empty((n, 279), dtype=np.float32)
    min_gap = np.empty(n)
    ref.observe(
        world.pos, world.vel, world.last_action, world.target_cells, world.on_target, expert,
        world.field_dist, world.field_path, t.windows, t.win_dx, t.win_dy, t.ray_runs,
        observation_module._DIRECTIONS, t.size, t.diag, world.max_speed, world.radius, obs, min_gap,
    )  # fmt: skip
    return obs, min_gap


def rollout(case: dict, mode: str, monkeypatch: pytest.MonkeyPatch) -> list:
    """Everything the env returns and its world holds, step by step, under one implementation."""
    env = mapf_v0.parallel_env(
        n_agents=case["n"], map_name=case["map"], guide=case["guide"], max_speed=case["speed"],
        agent_radius=case["radius"], max_steps=case["steps"] + 1,
    )  # fmt: skip
    with monkeypatch.context() as patch:
        if mode == "reference":
            w = env.world
            env.world = ReferenceWorld(w.grid_map, w.n_agents, w.max_speed, w.radius, w.goal_tolerance)
            patch.setattr(mapf_v0, "build_observations", reference_observations)
        else:
            patch.setattr(World, "pairwise_max_agents", 10**9 if mode == "pairwise" else 0)
        obs, infos = env.reset(seed=case["seed"])
        record = [(obs, infos, env.world.pos.copy())]
        rng = np.random.default_rng(case["seed"])
        for _ in range(case["steps"]):
            if not env.agents:  # all on target
                break
            # Mostly the guide's moves (they drive agents into each other's way), some random.
            guide = env._expert
            acts = np.where(rng.random(case["n"]) < case["random_share"], rng.integers(0, 9, case["n"]), guide)
            out = env.step(dict(zip(env.agents, acts.tolist(), strict=True)))
            w = env.world
            record.append((*out, w.pos.copy(), w.vel.copy(), w.agent_hit.copy(), w.wall_hit.copy(), env._expert))
    return record


def assert_identical(a, b, where: str = "") -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            assert_identical(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_identical(x, y, f"{where}[{k}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert np.array_equal(a, b, equal_nan=True), f"{where}: first difference at {np.argwhere(a != b)[:3]}"
    else:
        assert type(a) is type(b) and (a == b or (a != a and b != b)), f"{where}: {a!r} != {b!r}"


cases = st.fixed_dictionaries(
    {
        "n": st.integers(2, 64),
        "side": st.integers(6, 24),
        "density": st.sampled_from([0.0, 0.1, 0.25]),
        "map_seed": st.integers(0, 2**16),
        "seed": st.integers(0, 2**16),
        "guide": st.sampled_from(["astar", "yield"]),
        "speed": st.sampled_from([0.5, 0.9]),
        "radius": st.sampled_from([0.3, 0.45]),
        "random_share": st.sampled_from([0.2, 1.0]),
        "steps": st.just(25),
    }
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=cases)
def test_buckets_and_pairwise_match_the_all_pairs_reference(case: dict, monkeypatch) -> None:
    grid = random_map(case["side"], case["side"], case["density"], seed=case["map_seed"])
    free = int((~grid.blocked).sum())
    case = {**case, "map": grid, "n": min(case["n"], free // 2)}  # dense, but placeable
    if case["n"] < 1:
        return
    expected = rollout(case, "reference", monkeypatch)
    for mode in ("buckets", "pairwise"):
        assert_identical(rollout(case, mode, monkeypatch), expected, mode)


def test_a_jam_chains_back_through_the_rounds(monkeypatch) -> None:
    """A row of 40 agents all pushing east into a wall: each undone move undoes the next one."""
    grid = random_map(44, 3, 0.0, seed=0)
    starts = [(c, 1) for c in range(1, 41)]
    targets = [(c, 0) for c in range(1, 41)]
    case = dict(n=40, guide="astar", speed=0.9, radius=0.45, steps=6, seed=0, random_share=0.0)
    env = mapf_v0.parallel_env(
        n_agents=40, map_name=grid, scenario={"starts": starts, "targets": targets}, max_speed=0.9,
        agent_radius=0.45, max_steps=10,
    )  # fmt: skip
    records = {}
    for mode in ("reference", "buckets"):
        with monkeypatch.context() as patch:
            if mode == "reference":
                w = env.world
                env.world = ReferenceWorld(w.grid_map, w.n_agents, w.max_speed, w.radius, w.goal_tolerance)
                patch.setattr(mapf_v0, "build_observations", reference_observations)
            else:
                env.world = World(grid, 40, 0.9, 0.45, 0.3)
                patch.setattr(World, "pairwise_max_agents", 0)
            env.reset(seed=0)
            steps = [env.step(dict.fromkeys(env.agents, 1)) for _ in range(case["steps"])]
            records[mode] = (steps, env.world.pos.copy(), env.world.agent_hit.copy())
    assert_identical(records["buckets"], records["reference"])
    # Hand-checked: the row moves 0.9 east per step; at step 4 the border (x = 44) stops the leader
    # 0.45 short of its follower, so both go back, and so does every agent behind, in a chain.
    pos, hit = records["buckets"][1], records["buckets"][2]
    assert pos[:, 0] == pytest.approx(np.arange(1.5, 41.5) + 3 * 0.9)
    assert hit.all()
