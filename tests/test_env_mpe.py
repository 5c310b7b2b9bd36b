"""The particle physics (``PhysicsOptions(model="mpe")``) against hand-computed MPE steps, and its
invariants under random actions (hypothesis).

The expected numbers are MPE's formulas (``core.py``) worked by hand with its constants: dt = 0.1,
damping = 0.25, sensitivity = 5, mass = 1, contact_force = 100, contact_margin = 0.001.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.config_sections import EnvConfig
from sb3_mapf.envs import BUILTIN_MAPS, GridMap, PhysicsOptions, get_map, mapf_v0
from sb3_mapf.envs.physics import mpe
from sb3_mapf.envs.physics.mpe import MPE, MPEWorld

R = 0.3
K = 1e-3  # contact margin
STOP, E, N, W = 0, 1, 3, 5


def open_world(starts, n_rows=10, n_cols=10, blocked=(), max_speed=0.5) -> MPEWorld:
    """An MPE world on an open map (``blocked``: (col, row) cells), discs at ``starts``, at rest."""
    grid = np.zeros((n_rows, n_cols), dtype=bool)
    for col, row in blocked:
        grid[row, col] = True
    world = MPEWorld(GridMap(grid, name=f"open-{len(blocked)}"), len(starts), max_speed, R, 0.3)
    targets = [(n_cols - 1 - i, n_rows - 1) for i in range(len(starts))]
    world.reset(np.array(starts, dtype=np.float64), np.array(targets))
    return world


def step(world: MPEWorld, *actions: int) -> None:
    world.step(np.array(actions, dtype=np.int64))


def softplus_penetration(gap: float) -> float:
    """MPE's ``np.logaddexp(0, -gap / k) * k``, written out as the formula."""
    return K * math.log(1.0 + math.exp(-gap / K))


def test_the_constants_are_mpes():
    assert (MPE.sensitivity, MPE.mass, MPE.damping, MPE.dt, MPE.substeps) == (5.0, 1.0, 0.25, 0.1, 1)
    assert (MPE.contact_force, MPE.contact_margin) == (100.0, 0.001)
    assert MPE.speed_cap(0.5) == pytest.approx(5.0)  # 0.5 cells per decision / 0.1 tu per decision
    assert math.exp(-MPE.cutoff_margins) == 0.0  # the skipped contacts are exactly MPE's zeros


def test_a_free_disc_accelerates_and_damps_as_mpe_integrates():
    world = open_world([(4.5, 4.5)])
    # v' = 0.75 v + 5 * 0.1 from rest; p moves first, with the velocity the step starts with
    want_v = [0.5, 0.875, 1.15625, 1.3671875]
    want_x = [4.5, 4.55, 4.6375, 4.753125]
    for v, x in zip(want_v, want_x, strict=True):
        step(world, E)
        assert world.p_vel[0] == pytest.approx((v, 0.0), abs=1e-12)
        assert world.pos[0] == pytest.approx((x, 4.5), abs=1e-12)
    # released: v *= 0.75 each step, p += v * 0.1
    x = 4.753125 + 0.13671875
    step(world, STOP)
    assert world.p_vel[0, 0] == pytest.approx(1.025390625, abs=1e-12)
    assert world.pos[0, 0] == pytest.approx(x, abs=1e-12)
    step(world, STOP)
    assert world.p_vel[0, 0] == pytest.approx(0.76904296875, abs=1e-12)
    assert world.pos[0, 0] == pytest.approx(x + 0.1025390625, abs=1e-12)
    assert world.vel[0, 0] == pytest.approx(0.1025390625, abs=1e-12)  # the observation's displacement


def test_the_contact_force_at_a_penetration_is_the_formula():
    world = open_world([(4.5, 4.5), (5.09, 4.5)])  # 0.59 apart: 0.01 cells of penetration
    step(world, STOP, STOP)
    # 0.1 * log(1 + e^10) = 0.1 * (10 + log1p(e^-10)) = 1 + 0.1 * 4.5398899e-5
    force = 100.0 * softplus_penetration(-0.01)
    assert force == pytest.approx(1.0000045398899, rel=1e-12)
    # the discs start at rest: v = force / mass * dt, along the line of centres, opposite
    assert world.p_vel[0] == pytest.approx((-force * 0.1, 0.0), abs=1e-12)
    assert world.p_vel[1] == pytest.approx((force * 0.1, 0.0), abs=1e-12)
    assert world.agent_hit.tolist() == [True, True]  # still overlapping: the positions moved with v = 0


def test_a_two_disc_contact_conserves_momentum_without_damping(monkeypatch):
    monkeypatch.setattr(mpe, "MPE", dataclasses.replace(MPE, damping=0.0))
    world = open_world([(4.5, 4.5), (4.9, 4.8)])  # 0.5 apart, overlapping
    world.p_vel = np.array([[0.3, 0.1], [-0.2, 0.0]])  # approaching, slowly enough for no speed cap
    total = world.p_vel.sum(axis=0)
    before = world.p_vel.copy()
    step(world, STOP, STOP)
    change = world.p_vel - before
    np.testing.assert_allclose(change[0], -change[1], atol=1e-15)  # equal and opposite
    assert np.abs(change).max() > 0.5  # a real push: 100 * 0.1 * 0.1 / 0.5 * (0.4, 0.3) per unit
    np.testing.assert_allclose(world.p_vel.sum(axis=0), total, atol=1e-14)
    # the push is along delta_pos = p0 - p1 = (-0.4, -0.3), |delta| = 0.5, penetration ~ 0.1
    push = 100.0 * softplus_penetration(0.5 - 0.6) * 0.1
    np.testing.assert_allclose(change[0], np.array([-0.4, -0.3]) / 0.5 * push, atol=1e-12)
    for _ in range(20):  # and on, through the contact and apart
        step(world, STOP, STOP)
        np.testing.assert_allclose(world.p_vel.sum(axis=0), total, atol=1e-12)


def test_a_wall_pushes_a_disc_out_and_only_the_disc_moves():
    world = open_world([(4.5, 0.29)])  # 0.01 cells into the border below
    step(world, STOP)
    force = 100.0 * softplus_penetration(-0.01)
    assert world.p_vel[0] == pytest.approx((0.0, force * 0.1), abs=1e-12)
    assert world.wall_hit.tolist() == [True]
    for _ in range(3):
        step(world, STOP)
    assert world.pos[0, 1] > 0.3 and world.wall_hit.tolist() == [False]

    world = open_world([(3.5, 4.5)], blocked=[(4, 4)])  # an interior blocked cell east of the disc
    world.pos = np.array([[3.75, 4.5]])  # 0.05 cells into it
    for _ in range(10):
        step(world, E)  # pushing into it: held at a small penetration, never through
        assert world.pos[0, 0] < 4.0
    assert world.wall_hit.tolist() == [True]
    for _ in range(10):
        step(world, STOP)
    assert world.pos[0, 0] <= 3.7 and world.wall_hit.tolist() == [False]


def test_the_speed_is_capped_at_max_speed():
    world = open_world([(4.5, 4.5)])
    world.p_vel = np.array([[30.0, 40.0]])  # 50 cells/tu
    step(world, STOP)
    # 50 * 0.75 = 37.5 > 5 = max_speed / dt: scaled back to 5 along (0.6, 0.8)
    assert world.p_vel[0] == pytest.approx((3.0, 4.0), abs=1e-12)
    world = open_world([(1.5, 4.5)], max_speed=0.1)  # cap 1 cell/tu, under the free 2 cells/tu
    for _ in range(30):
        step(world, E)
        assert np.hypot(*world.p_vel[0]) <= 1.0 + 1e-12
    assert world.vel[0] == pytest.approx((0.1, 0.0), abs=1e-12)  # max_speed cells per decision


def test_collisions_are_overlaps_after_the_step_and_reach_the_infos():
    env = mapf_v0.parallel_env(
        n_agents=2, map_name="env1", physics=PhysicsOptions(model="mpe"),
        scenario={"starts": [(5, 5), (6, 5)], "targets": [(0, 15), (15, 0)]},
    )  # fmt: skip
    env.reset(seed=0)
    counts = np.zeros(2, dtype=int)
    for _ in range(8):
        _, _, _, _, infos = env.step({"agent_0": E, "agent_1": W})
        overlap = np.linalg.norm(env.world.pos[0] - env.world.pos[1]) < 2 * R
        assert env.world.agent_hit.tolist() == [overlap, overlap]
        counts += overlap
    assert counts.min() > 0  # they met (and the soft contact bounced them apart)
    assert [infos[a]["collisions_agents"] for a in env.possible_agents] == counts.tolist()
    assert all(infos[a]["collisions_walls"] == 0 for a in env.possible_agents)


def test_the_same_seed_gives_the_same_run_and_the_physics_is_not_the_rigid_one():
    def run(model):
        env = mapf_v0.parallel_env(n_agents=6, map_name="env3", physics=PhysicsOptions(model=model))
        obs, _ = env.reset(seed=7)
        rng = np.random.default_rng(3)
        out = []
        for _ in range(40):
            obs, rewards, *_ = env.step({a: int(rng.integers(9)) for a in env.agents})
            out.append((env.world.pos.copy(), np.stack(list(obs.values())), list(rewards.values())))
        assert len(obs["agent_0"]) == 279
        return out

    first, second = run("mpe"), run("mpe")
    for (p1, o1, r1), (p2, o2, r2) in zip(first, second, strict=True):
        assert np.array_equal(p1, p2) and np.array_equal(o1, o2) and r1 == r2
    assert not np.array_equal(first[-1][0], run("rigid")[-1][0])


def test_buckets_and_all_pairs_give_the_same_step(monkeypatch):
    starts = [(2.5 + 0.55 * i, 4.5 + 0.1 * (i % 2)) for i in range(8)]
    worlds = [open_world(starts), open_world(starts)]
    monkeypatch.setattr(worlds[1], "pairwise_max_agents", 0)
    assert worlds[0].pairwise and not worlds[1].pairwise
    rng = np.random.default_rng(0)
    for _ in range(30):
        actions = rng.integers(9, size=8)
        for w in worlds:
            w.step(actions)
        assert np.array_equal(worlds[0].pos, worlds[1].pos)
        assert np.array_equal(worlds[0].p_vel, worlds[1].p_vel)


def test_max_accel_is_refused_and_the_config_reaches_the_env():
    with pytest.raises(ValueError, match="max_accel must be None, got 1.0"):
        mapf_v0.parallel_env(physics=PhysicsOptions(model="mpe", max_accel=1.0))
    kwargs = EnvConfig(physics="mpe", max_speed=0.4).env_kwargs()
    assert kwargs["physics"] == PhysicsOptions(model="mpe", max_speed=0.4) and "max_speed" not in kwargs
    assert isinstance(mapf_v0.parallel_env(**kwargs).world, MPEWorld)
    assert "physics" not in EnvConfig().env_kwargs()  # rigid configs build the env they always built
    with pytest.raises(ValueError, match="'rigid' or 'mpe'"):
        EnvConfig(physics="mujoco")


@settings(max_examples=15, deadline=None)
@given(
    map_name=st.sampled_from(sorted(BUILTIN_MAPS)),
    n_agents=st.integers(2, 8),
    seed=st.integers(0, 2**16),
    actions=st.lists(st.lists(st.integers(0, 8), min_size=8, max_size=8), min_size=1, max_size=60),
)
def test_positions_stay_finite_inside_the_map_and_out_of_walls(map_name, n_agents, seed, actions):
    env = mapf_v0.parallel_env(n_agents=n_agents, map_name=map_name, physics=PhysicsOptions(model="mpe"))
    env.reset(seed=seed)
    blocked = get_map(map_name).blocked
    for row in actions:
        if not env.agents:
            break
        env.step({a: row[i] for i, a in enumerate(env.agents)})
        pos = env.world.pos
        assert np.isfinite(pos).all() and np.isfinite(env.world.p_vel).all()
        assert (pos > 0).all() and (pos < env.world.tables.size).all()
        cells = np.floor(pos).astype(int)
        assert not blocked[cells[:, 1], cells[:, 0]].any()
