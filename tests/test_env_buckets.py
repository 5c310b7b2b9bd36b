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
from sb3_mapf.envs.guides import yield_guide
from sb3_mapf.envs.guides.astar import expert_actions
from sb3_mapf.envs.guides.yield_guide import YIELD_BACKOFF, YIELD_BACKOFF_RANGE
from sb3_mapf.envs.world import World


class ReferenceWorld(World):
    """A world whose physics is the reference kernel (the guide: :func:`reference_yield_actions`)."""

    def _physics(self, actions: np.ndarray, moves: np.ndarray) -> None:
        # World.step keeps its bookkeeping (executed actions, seen positions); only the kernel differs
        n = self.n_agents
        new, vel = np.empty((n, 2)), np.empty((n, 2))
        wall_hit, agent_hit, on_target = (np.empty(n, dtype=bool) for _ in range(3))
        t = self.tables
        ref.physics_step(
            self.pos, actions, moves, t.padded, t.pad, self.radius, self.target_cells,
            self.goal_tolerance, new, vel, wall_hit, agent_hit, on_target,
        )  # fmt: skip
        self.pos, self.vel = new, vel
        self.wall_hit, self.agent_hit, self.on_target = wall_hit, agent_hit, on_target


def reference_yield_actions(world: World, expert, backoff=YIELD_BACKOFF, backoff_range=YIELD_BACKOFF_RANGE):
    """The yield guide of the all-pairs reference kernel."""
    out = np.empty(world.n_agents, dtype=np.int64)
    t, field_nbr = world.tables, ref.dense_fields(world)[2]
    ref.yield_actions(
        world.pos, world.vel, world.on_target, np.ascontiguousarray(expert, dtype=np.int64), field_nbr,
        ACTION_OFFSETS, world.moves, t.padded, t.pad, world.radius, world.max_speed, float(backoff),
        float(backoff_range), out,
    )  # fmt: skip
    return out


def reference_observations(world: World, expert: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n, t = world.n_agents, world.tables
    obs = np.empty((n, 279), dtype=np.float32)
    min_gap = np.empty(n)
    field_dist, field_path, _ = ref.dense_fields(world)
    windows, win_dx, win_dy = ref.dense_windows(world.grid_map)
    ref.observe(
        world.pos, world.vel, world.last_action, world.target_cells, world.on_target, expert,
        field_dist, field_path, windows, win_dx, win_dy, t.ray_runs,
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
            patch.setattr(yield_guide, "yield_actions", reference_yield_actions)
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
            explore = rng.random(case["n"]) < case["random_share"]
            acts = np.where(explore, rng.integers(0, 9, case["n"]), guide)
            out = env.step(dict(zip(env.agents, acts.tolist(), strict=True)))
            w = env.world
            record.append((*out, w.pos.copy(), w.vel.copy(), w.agent_hit.copy(), w.wall_hit.copy()))
            record.append(env._expert)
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
                patch.setattr(yield_guide, "yield_actions", reference_yield_actions)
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


def random_state(side: int, density: float, n: int, seed: int, radius: float, speed: float) -> World | None:
    """A world with ``n`` non-overlapping discs at random continuous positions (``None``: no room)."""
    rng = np.random.default_rng(seed)
    grid = random_map(side, side, density, seed=seed)
    rows, cols = np.nonzero(~grid.blocked)
    if len(rows) < n:
        return None
    world = World(grid, n, speed, radius, 0.3)
    cells = rng.choice(len(rows), n, replace=False)
    free = np.stack([cols, rows], axis=1)
    world.reset(free[cells] + 0.5, free[cells[::-1]])
    pos = np.empty((n, 2))
    for i in range(n):  # somewhere in a free cell, the square inside it, no overlap with the ones before
        for _ in range(100):
            k = rng.integers(len(rows))
            p = np.array([cols[k], rows[k]]) + rng.uniform(radius, 1 - radius, 2)
            if i == 0 or np.min(np.hypot(*(pos[:i] - p).T)) >= 2 * radius:
                pos[i] = p
                break
        else:
            return None
    world.pos = pos
    world.vel = rng.uniform(-speed, speed, (n, 2)) * rng.integers(0, 2, (n, 1))
    world.last_action = rng.integers(0, 9, n)
    world.on_target = rng.random(n) < 0.2
    return world


@settings(max_examples=150, deadline=None)
@given(
    side=st.integers(4, 40),
    density=st.sampled_from([0.0, 0.1, 0.3]),
    n=st.one_of(st.integers(1, 6), st.integers(1, 80)),  # sparse teams search far
    seed=st.integers(0, 2**16),
    radius=st.sampled_from([0.3, 0.45]),
    speed=st.sampled_from([0.5, 0.9]),
    backoff=st.sampled_from([0.8, 3.0]),
    backoff_range=st.sampled_from([2.5, 7.3]),
)
def test_kernels_match_the_reference_on_random_states(
    side, density, n, seed, radius, speed, backoff, backoff_range
):
    """Any state, not only those a rollout reaches: sparse teams on open maps make the observation
    search far for the nearest disc, dense ones make long chains of undone moves."""
    world = random_state(side, density, n, seed, radius, speed)
    if world is None:
        return
    rng = np.random.default_rng(seed + 1)
    expert = rng.integers(0, 9, n)
    acts = rng.integers(0, 9, n)
    want_obs = reference_observations(world, expert)
    want_yield = reference_yield_actions(world, expert, backoff, backoff_range)
    start = (world.pos, world.vel, world.last_action, world.on_target)
    reference = ReferenceWorld.__new__(ReferenceWorld)
    reference.__dict__.update(world.__dict__)
    reference.step(acts)
    want_step = (reference.pos, reference.vel, reference.wall_hit, reference.agent_hit, reference.on_target)
    for limit in (0, 10**9):  # buckets, pairwise
        world.pairwise_max_agents = limit
        world.pos, world.vel, world.last_action, world.on_target = start
        assert_identical(observation_module.build_observations(world, expert), want_obs, f"observe {limit}")
        assert_identical(
            yield_guide.yield_actions(world, expert, backoff, backoff_range), want_yield, f"yield {limit}"
        )
        world.step(acts)
        got = (world.pos, world.vel, world.wall_hit, world.agent_hit, world.on_target)
        assert_identical(got, want_step, f"physics {limit}")


def _open_world(pos: list[tuple[float, float]], targets: list[tuple[int, int]]) -> World:
    world = World(random_map(30, 30, 0.0, seed=0), len(pos), 0.5, 0.3, 0.3)
    world.reset(np.floor(pos) + 0.5, targets)
    world.pos = np.array(pos)
    return world


@pytest.mark.parametrize("limit", [0, 10**9])
def test_the_gap_search_goes_past_the_ring_of_the_first_disc_found(limit) -> None:
    """Agent 0 at (10.9, 10.5), no wall in view: agent 1 is 6 rings up at distance 6.45, agent 2
    7 rings right but nearer, at 6.15. The gap is 6.15 - 2 * 0.3 = 5.55, not 5.85."""
    world = _open_world([(10.9, 10.5), (10.9, 16.95), (17.05, 10.5)], [(1, 1), (2, 2), (3, 3)])
    world.pairwise_max_agents = limit
    expert = np.zeros(3, dtype=np.int64)
    obs, gap = observation_module.build_observations(world, expert)
    assert gap[0] == pytest.approx(5.55)
    assert_identical((obs, gap), reference_observations(world, expert))


@pytest.mark.parametrize("limit", [0, 10**9])
def test_the_back_off_sees_past_the_window(limit) -> None:
    """Agent 0 (target due north) is blocked by agent 1, which is left of it (lower priority) and
    1.1 would be needed. With back-off 3 and range 7.3 the only agent of priority in range is agent 2,
    7.2 cells east (8 cells out): moving away from it (SW) beats the way round (NE) that agent 0
    takes without agent 2."""
    pos = [(10.9, 10.5), (10.0, 11.2), (18.1, 10.5)]
    targets = [(10, 28), (1, 1), (2, 2)]
    for world, want in ((_open_world(pos, targets), 6), (_open_world(pos[:2], targets[:2]), 2)):
        world.pairwise_max_agents = limit
        expert = expert_actions(world)
        got = yield_guide.yield_actions(world, expert, backoff=3.0, backoff_range=7.3)
        assert expert[0] == 3 and got[0] == want
        assert_identical(got, reference_yield_actions(world, expert, backoff=3.0, backoff_range=7.3))
