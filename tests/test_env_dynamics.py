"""Robot dynamics of the training env (sb3_mapf.envs.dynamics): acceleration limit, actuation delay,
observation noise, and the yield guide that stays collision-free under them."""

from __future__ import annotations

import math
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pettingzoo.test import parallel_api_test, parallel_seed_test

from sb3_mapf.benchmark.scripted import ExpertPolicy
from sb3_mapf.config import ConfigError, EnvConfig, load_config, save_config
from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.dynamics import accel_cells, accel_si
from sb3_mapf.envs.layout import OBS_LAYOUT
from sb3_mapf.envs.maps import parse_map, random_map

OPEN = parse_map("type octile\nheight 5\nwidth 12\nmap\n" + "............\n" * 5, name="open5x12")
E, N, W, STOP = 1, 3, 5, 0  # ACTION_NAMES


def one_robot(**kwargs):
    """One agent at the centre of cell (1, 2) of an open 12x5 room, its target far east."""
    env = mapf_v0.parallel_env(
        n_agents=1, map_name=OPEN, max_steps=50, scenario={"starts": [(1, 2)], "targets": [(11, 2)]}, **kwargs
    )
    env.reset(seed=0)
    return env


def drive(env, actions):
    """Step ``env`` with each of ``actions`` for agent_0; the x position and drive velocity after each."""
    xs, vs = [], []
    for a in actions:
        env.step({"agent_0": a})
        xs.append(env.world.pos[0, 0])
        vs.append(env.world.drive_vel[0, 0])
    return np.array(xs), np.array(vs)


def test_acceleration_limit_by_hand():
    # a = 0.2 cells/step^2 toward 0.5 cells/step: velocities 0.2, 0.4, then 0.5 reached half-way through
    # step 3 (displacement 0.5 * 0.5 * (0.4 + 0.5) + 0.5 * 0.5 = 0.475), then 0.5 per step.
    env = one_robot(max_accel=0.2)
    x, v = drive(env, [E, E, E, E])
    np.testing.assert_allclose(v, [0.2, 0.4, 0.5, 0.5], atol=1e-12)
    np.testing.assert_allclose(x - 1.5, np.cumsum([0.1, 0.3, 0.475, 0.5]), atol=1e-12)
    # The observation's velocity is the step's displacement, / max_speed.
    obs = env.step({"agent_0": STOP})[0]["agent_0"]
    # Stopping from 0.5: displacements 0.4, 0.2, then 0.1 -> 0 in half a step (0.025): 0.625 cells in
    # all, the stopping distance v^2 / (2 a) = 0.25 / 0.4.
    assert obs[OBS_LAYOUT.velocity][0] == pytest.approx(0.4 / 0.5)
    x2, v2 = drive(env, [STOP, STOP, STOP])
    np.testing.assert_allclose(v2, [0.1, 0.0, 0.0], atol=1e-12)
    assert x2[-1] - x[-1] == pytest.approx(0.25 / 0.4)


def test_diagonal_limits_each_axis():
    # NE commands (0.5, 0.5) / sqrt 2 = 0.354 per axis; with a = 0.2 each axis reaches 0.2 after one step.
    env = one_robot(max_accel=0.2)
    env.step({"agent_0": 2})
    np.testing.assert_allclose(env.world.drive_vel[0], [0.2, 0.2])
    np.testing.assert_allclose(env.world.pos[0], [1.6, 2.6])


def test_a_wall_stops_the_axis_it_shortens():
    env = one_robot(max_accel=0.2)
    # from x = 1.5: 1.4, 1.1, 0.625, then 0.125 would leave the border's 0.3 (the disc's half-side)
    x, _ = drive(env, [W, W, W, W])
    np.testing.assert_allclose(x, [1.4, 1.1, 0.625, 0.3])
    assert env.world.pos[0, 0] == pytest.approx(0.3)
    assert env.world.drive_vel[0, 0] == 0.0 and env.world.wall_hit[0]


def test_no_limit_is_the_kinematic_world_bit_for_bit():
    for limit in (None, math.inf):
        env, ref = one_robot(max_accel=limit), one_robot()
        assert env.max_accel is None
        for a in (E, E, N, STOP, W, 2):
            o1 = env.step({"agent_0": a})
            o2 = ref.step({"agent_0": a})
            assert np.array_equal(o1[0]["agent_0"], o2[0]["agent_0"]) and o1[1] == o2[1]


def test_unit_conversion_is_the_mujoco_default():
    # 1 cell/step^2 on 0.1 m cells and 0.01 s steps: 1 000 m/s^2, full speed (5 m/s) in half a step
    assert accel_si(1.0, 0.1, 0.01) == pytest.approx(1000.0)
    assert accel_cells(accel_si(0.37, 0.2, 0.02), 0.2, 0.02) == pytest.approx(0.37)


def test_delay_executes_the_action_of_d_steps_ago():
    env = one_robot(action_delay=2)
    positions = []
    for a in (E, N, W, STOP, STOP):
        env.step({"agent_0": a})
        positions.append(tuple(np.round(env.world.pos[0], 9)))
    # stop, stop (the queue's start), then E, N, W, chosen two steps before
    assert positions == [(1.5, 2.5), (1.5, 2.5), (2.0, 2.5), (2.0, 3.0), (1.5, 3.0)]
    # the observation's last commanded direction is the choice, not the executed action
    assert env.world.last_action[0] == STOP


def test_delay_with_acceleration():
    env = one_robot(max_accel=0.2, action_delay=1)
    x, v = drive(env, [E, E, STOP])
    np.testing.assert_allclose(v, [0.0, 0.2, 0.4])
    np.testing.assert_allclose(x - 1.5, [0.0, 0.1, 0.4])


def test_delay_range_is_drawn_per_agent_and_episode_from_the_seed():
    env = mapf_v0.parallel_env(n_agents=8, map_name="env1", action_delay=(0, 2))
    draws = []
    for seed in (3, 3, 4):
        env.reset(seed=seed)
        draws.append(env.world.delays.copy())
    assert np.array_equal(draws[0], draws[1]) and not np.array_equal(draws[0], draws[2])
    assert set(np.concatenate(draws).tolist()) == {0, 1, 2}
    # the placement of a seed is that of the env without dynamics
    plain = mapf_v0.parallel_env(n_agents=8, map_name="env1")
    plain.reset(seed=4)
    assert np.array_equal(plain.world.pos, env.world.pos)


def play(env, seed, actions):
    """Reset with ``seed`` and play the fixed action rows; observations, rewards and the last infos."""
    obs, infos = env.reset(seed=seed)
    seen, rewards = [obs], []
    for row in actions:
        if not env.agents:
            break
        obs, rew, _, _, infos = env.step(dict(zip(env.agents, row, strict=True)))
        seen.append(obs)
        rewards.append(rew)
    return seen, rewards, infos


def test_noise_changes_observations_not_the_truth():
    kwargs = dict(n_agents=4, map_name="env2", max_steps=40)
    rng = np.random.default_rng(1)
    actions = rng.integers(0, 9, size=(40, 4)).tolist()
    plain = mapf_v0.parallel_env(**kwargs)
    obs0, _, info0 = play(plain, 7, actions)
    noisy = mapf_v0.parallel_env(obs_noise=0.1, **kwargs)
    obs2, _, _ = play(noisy, 7, actions)
    obs1, _, info1 = play(noisy, 7, actions)
    assert np.array_equal(noisy.trajectory().positions, plain.trajectory().positions)
    position = OBS_LAYOUT.position
    # starts are known exactly; afterwards the positions seen differ, the same for the same seed
    assert np.array_equal(obs0[0]["agent_0"], obs1[0]["agent_0"])
    assert not np.array_equal(obs0[5]["agent_0"][position], obs1[5]["agent_0"][position])
    assert all(np.array_equal(a[k], b[k]) for a, b in zip(obs1, obs2, strict=True) for k in a)
    # the truth: positions, collisions, path lengths, arrivals and the reward's goal and collision terms
    metrics = (
        "on_target",
        "collisions",
        "collisions_agents",
        "collisions_walls",
        "path_length",
        "time_to_target",
    )
    for a in info0:
        assert {k: info0[a][k] for k in metrics} == {k: info1[a][k] for k in metrics}
        for k in ("goal", "collision", "collision_force"):
            assert info0[a]["reward_terms"][k] == info1[a]["reward_terms"][k]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            dict(max_accel=-1.0),
            "max_accel must be None or a number > 0 of cells/step^2 (inf: no limit), got -1.0",
        ),
        (dict(max_accel=float("nan")), "max_accel must be None or a number > 0"),
        (dict(max_accel="fast"), "got 'fast'"),
        (dict(action_delay=-1), "action_delay must satisfy 0 <= lo <= hi (steps), got -1"),
        (dict(action_delay=(2, 1)), "action_delay must satisfy 0 <= lo <= hi (steps), got (2, 1)"),
        (dict(action_delay=1.5), "action_delay must be an integer >= 0 or a pair (lo, hi) of them, got 1.5"),
        (dict(action_delay=(0, 1, 2)), "a pair (lo, hi) of them, got (0, 1, 2)"),
        (dict(obs_noise=-0.1), "obs_noise must be a finite number >= 0 (std, cells), got -0.1"),
        (dict(obs_noise=math.inf), "obs_noise must be a finite number >= 0 (std, cells), got inf"),
    ],
)
def test_bad_dynamics_name_the_value_and_what_is_allowed(kwargs, message):
    with pytest.raises(ValueError) as err:
        mapf_v0.parallel_env(n_agents=2, **kwargs)
    assert message in str(err.value)


def test_config_passes_the_options_and_refuses_bad_ones(tmp_path):
    cfg = EnvConfig(max_accel=1.0, action_delay=(0, 1), obs_noise=0.05)
    kwargs = cfg.env_kwargs()
    assert (kwargs["max_accel"], kwargs["action_delay"], kwargs["obs_noise"]) == (1.0, (0, 1), 0.05)
    assert not {"max_accel", "action_delay", "obs_noise"} & set(EnvConfig().env_kwargs())
    env = mapf_v0.parallel_env(**kwargs)
    assert (env.max_accel, env.action_delay, env.obs_noise) == (1.0, (0, 1), 0.05)
    # a run's config.yaml keeps them
    saved = tmp_path / "config.yaml"
    save_config(
        load_config(None, ["env.max_accel=1.0", "env.action_delay=[0, 1]", "env.obs_noise=0.05"]), saved
    )
    assert (
        load_config(saved).env
        == load_config(None, ["env.max_accel=1.0", "env.action_delay=[0, 1]", "env.obs_noise=0.05"]).env
    )
    for bad in (dict(max_accel=0), dict(action_delay=(1, 0)), dict(action_delay=-2), dict(obs_noise=-1)):
        with pytest.raises((ConfigError, ValueError)):
            EnvConfig(**bad)


def test_parallel_api_with_the_dynamics_on():
    kwargs = dict(
        n_agents=4, map_name="env3", guide="yield", max_accel=0.5, action_delay=(0, 1), obs_noise=0.05
    )
    parallel_api_test(mapf_v0.parallel_env(**kwargs), num_cycles=200)
    parallel_seed_test(lambda: mapf_v0.parallel_env(**kwargs))


def test_pickled_env_continues_the_same_episode():
    env = mapf_v0.parallel_env(
        n_agents=4, map_name="env2", max_accel=0.3, action_delay=(0, 2), obs_noise=0.05
    )
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step({a: int(rng.integers(9)) for a in env.agents})
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(10):
        act = {a: int(rng.integers(9)) for a in env.agents}
        o1, o2 = env.step(act)[0], copy.step(act)[0]
        assert all(np.array_equal(o1[a], o2[a]) for a in o1)


def run(env, seed):
    policy = ExpertPolicy("yield")
    obs, infos = env.reset(seed=seed)
    policy.reset(env, seed)
    while env.agents:
        obs, _, _, _, infos = env.step(policy(obs))
    return infos


@pytest.mark.parametrize("map_name", ["env3", "env4", "env5"])
@pytest.mark.parametrize(
    "dynamics", [dict(max_accel=1.0), dict(action_delay=1), dict(max_accel=0.25, action_delay=(0, 2))]
)
def test_following_the_yield_guide_under_dynamics_never_collides(map_name, dynamics):
    env = mapf_v0.parallel_env(n_agents=8, map_name=map_name, max_steps=100, guide="yield", **dynamics)
    arrived = 0
    for seed in range(3):
        infos = run(env, seed)
        assert all(i["collisions"] == 0 for i in infos.values()), (map_name, seed)
        arrived += sum(i["on_target"] for i in infos.values())
    assert arrived >= 12  # it still gets somewhere: a rule that only stops would pass the test above


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n_agents=st.integers(2, 10),
    density=st.floats(0.0, 0.35),
    size=st.tuples(st.integers(5, 14), st.integers(5, 14)),
    accel=st.one_of(st.none(), st.floats(0.05, 2.0)),
    delay=st.tuples(st.integers(0, 2), st.integers(0, 1)),
    speed=st.floats(0.1, 0.9),
)
def test_following_the_yield_guide_under_dynamics_never_collides_on_random_maps(
    seed, n_agents, density, size, accel, delay, speed
):
    grid = random_map(size[0], size[1], density, seed=seed)
    if len(grid.free_cells) < 2 * n_agents + 2:
        return
    lo, extra = delay
    env = mapf_v0.parallel_env(
        n_agents=n_agents,
        map_name=grid,
        max_steps=40,
        guide="yield",
        max_speed=speed,
        max_accel=accel,
        action_delay=(lo, lo + extra),
    )
    infos = run(env, seed)
    assert all(i["collisions"] == 0 for i in infos.values())


def test_dynamics_cost_benchmark_smoke():
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(root)}
    done = subprocess.run(
        [sys.executable, str(root / "benchmarks" / "dynamics_cost.py"), "--quick"],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stdout.splitlines() if "steps/s" in line]
    assert len(lines) == 4 and "1.00 x the kinematic world" in lines[0]


def test_an_env_pickled_before_the_dynamics_existed_still_runs():
    env = mapf_v0.parallel_env(n_agents=3, map_name="env2", guide="yield")
    env.reset(seed=1)
    ref = pickle.loads(pickle.dumps(env))
    for key in ("max_accel", "action_delay", "obs_noise"):  # what such a pickle lacks
        del env.__dict__[key]
    for key in ("max_accel", "action_delay", "obs_noise", "noise_rng", "_futures", "_seen_pos", "drive_vel"):
        del env.world.__dict__[key]
    for key in ("delays", "queue"):
        del env.world.__dict__[key]
    old = pickle.loads(pickle.dumps(env))
    for _ in range(5):
        o1, o2 = old.step({a: 1 for a in old.agents})[0], ref.step({a: 1 for a in ref.agents})[0]
        assert all(np.array_equal(o1[a], o2[a]) for a in o1)
