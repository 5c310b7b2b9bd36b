"""mapf_v0 as a PettingZoo env: API conformance, seeding, config hooks, bad input, SB3 pipeline."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from sb3_mapf.envs import OBS_LAYOUT, mapf_v0, save_trajectory_png


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        yield


@pytest.mark.parametrize("map_name", ["env1", "env4"])
def test_parallel_api(map_name):
    parallel_api_test(mapf_v0.parallel_env(n_agents=3, map_name=map_name, max_steps=150), num_cycles=300)


@pytest.mark.parametrize("guide", ["astar", "yield"])
def test_parallel_seed(guide):
    parallel_seed_test(lambda: mapf_v0.parallel_env(n_agents=4, map_name="env5", guide=guide), num_cycles=200)


def test_parallel_api_yield_guide():
    parallel_api_test(mapf_v0.parallel_env(n_agents=4, map_name="env3", guide="yield"), num_cycles=200)


def test_aec_api():
    api_test(mapf_v0.env(n_agents=3, map_name="env3", max_steps=100), num_cycles=200)
    assert mapf_v0.raw_env(n_agents=2).possible_agents == ["agent_0", "agent_1"]


def test_spaces_metadata_layout():
    env = mapf_v0.parallel_env(n_agents=2)
    assert env.observation_space("agent_0") is env.observation_space("agent_1")
    assert (
        env.observation_space("agent_0").shape == (279,)
        and env.observation_space("agent_0").dtype == np.float32
    )
    assert env.action_space("agent_1").n == 9 and env.action_space("agent_1") is env.action_space("agent_1")
    assert env.metadata["name"] == "mapf_v0" and set(env.metadata["render_modes"]) == {"human", "rgb_array"}
    assert env.obs_layout is OBS_LAYOUT
    assert OBS_LAYOUT.personal == slice(0, 36) and OBS_LAYOUT.lattice == slice(36, 279)
    assert OBS_LAYOUT.lattice_shape == (3, 9, 9)
    assert (env.dt, env.max_speed, env.cell_size) == (0.01, 0.5, 0.1)


def test_infos_keys():
    env = mapf_v0.parallel_env(n_agents=3, map_name="env2")
    _, infos = env.reset(seed=3)
    keys = {
        "on_target",
        "time_to_target",
        "collisions",
        "collisions_agents",
        "collisions_walls",
        "path_length",
        "shortest_path_length",
        "reward_terms",
    }
    for a in env.agents:
        assert set(infos[a]) == keys and infos[a]["time_to_target"] == math.inf
        assert infos[a]["shortest_path_length"] >= 1.0
    _, _, _, _, infos = env.step(dict.fromkeys(env.agents, 0))
    assert set(infos["agent_2"]["reward_terms"]) == {
        "goal",
        "collision",
        "collision_force",
        "dir",
        "stop",
        "terminal",
    }


def test_observation_hand_case():
    env = mapf_v0.parallel_env(
        n_agents=2, map_name="env1", scenario={"starts": [(0, 0), (2, 1)], "targets": [(5, 0), (15, 15)]}
    )
    obs, _ = env.reset(seed=0)
    o = obs["agent_0"]
    diag = math.hypot(16, 16)
    np.testing.assert_allclose(o[0:2], (0.5 / 16, 0.5 / 16), rtol=1e-6)
    np.testing.assert_allclose(o[4:7], (5 / diag, 0, 5 / diag), rtol=1e-6)
    assert o[7:16].tolist() == [0, 1, 0, 0, 0, 0, 0, 0, 0]  # expert: east
    assert o[16] == pytest.approx(5 / diag)
    np.testing.assert_allclose(
        o[20:28],
        [
            1.0,
            1.0,
            1.0,
            0.5 * math.sqrt(2) / 4,
            0.5 / 4,
            0.5 * math.sqrt(2) / 4,
            0.5 / 4,
            0.5 * math.sqrt(2) / 4,
        ],
        rtol=1e-6,
    )  # noqa: E501
    np.testing.assert_allclose(o[28:32], (2 / 4.5, 1 / 4.5, 0, 0), rtol=1e-6)  # agent_1 at (+2, +1)
    np.testing.assert_allclose(o[32:36], (1, 1, 0, 0))  # no second neighbour
    lat = o[OBS_LAYOUT.lattice].reshape(OBS_LAYOUT.lattice_shape)
    want_obst = np.zeros((9, 9))
    want_obst[:4, :] = 1  # rows below the map
    want_obst[:, :4] = 1  # columns left of the map
    np.testing.assert_array_equal(lat[0], want_obst)
    want_agents = np.zeros((9, 9))
    want_agents[4 + 1, 4 + 2] = 1
    np.testing.assert_array_equal(lat[1], want_agents)
    want_target = np.zeros((9, 9))
    want_target[4, 5:8] = 0.5  # path (1,0) (2,0) (3,0)
    want_target[4, 8] = 1.0  # target (5, 0) projected onto the border at (4, 0)
    np.testing.assert_array_equal(lat[2], want_target)


def test_termination_when_all_on_target():
    env = mapf_v0.parallel_env(n_agents=2, scenario={"starts": [(0, 0), (3, 3)], "targets": [(1, 0), (3, 4)]})
    env.reset(seed=0)
    _, _, term, trunc, _ = env.step({"agent_0": 1, "agent_1": 3})
    assert not any(term.values())
    _, _, term, trunc, info = env.step({"agent_0": 1, "agent_1": 3})
    assert all(term.values()) and not any(trunc.values()) and env.agents == []
    assert info["agent_1"]["time_to_target"] == pytest.approx(0.02)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"agent_0": 0, "agent_1": 0})


def test_truncation_at_max_steps():
    env = mapf_v0.parallel_env(n_agents=2, max_steps=3)
    env.reset(seed=1)
    for _ in range(2):
        _, _, term, trunc, _ = env.step(dict.fromkeys(env.agents, 0))
        assert not any(trunc.values())
    _, _, term, trunc, _ = env.step(dict.fromkeys(env.agents, 0))
    assert all(trunc.values()) and not any(term.values())


def test_start_target_range_and_configure():
    env = mapf_v0.parallel_env(n_agents=4, map_name="env1", start_target_range=(2, 3))
    for seed in range(5):
        _, infos = env.reset(seed=seed)
        assert all(2 <= infos[a]["shortest_path_length"] <= 3 for a in env.agents)
        starts = {tuple(c) for c in np.floor(env.world.pos).astype(int).tolist()}
        assert len(starts) == 4 and len({tuple(t) for t in env.world.target_cells.tolist()}) == 4
    env.configure(map_name="env5", start_target_range=(10, 12))
    assert env.grid_map.name == "env1"  # takes effect at the next reset
    _, infos = env.reset()
    assert env.grid_map.name == "env5"
    assert all(10 <= infos[a]["shortest_path_length"] <= 12 for a in env.agents)
    env.reset(options={"map_name": "env2", "start_target_range": (0, math.inf)})
    assert env.grid_map.name == "env2" and env.start_target_range == (0, math.inf)
    with pytest.raises(ValueError, match="start_target_range"):
        env.configure(start_target_range=(5, 1))
    with pytest.raises(ValueError, match="cannot place"):
        env.configure(start_target_range=(200, 300))
    with pytest.raises(ValueError, match="built-ins"):
        env.configure(map_name="nope")


def test_seeded_resets_repeat():
    env = mapf_v0.parallel_env(n_agents=3, map_name="unknown")
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=11)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


@pytest.mark.parametrize(
    ("actions", "match"),
    [
        ({"agent_0": 9, "agent_1": 0}, r"agent_0 must be an integer in \[0, 8\], got 9"),
        ({"agent_0": 0, "agent_1": -1}, r"agent_1 must be an integer in \[0, 8\], got -1"),
        ({"agent_0": 1.5, "agent_1": 0}, r"agent_0 must be an integer.*1.5"),
        ({"agent_0": "1", "agent_1": 0}, r"agent_0 must be an integer"),
        ({"agent_0": True, "agent_1": 0}, r"agent_0 must be an integer"),
        ({"agent_0": 0}, r"missing actions for agents \['agent_1'\]"),
        ({"agent_0": 0, "agent_1": 0, "agent_7": 0}, r"unknown agents \['agent_7'\]"),
    ],
)
def test_bad_actions(actions, match):
    env = mapf_v0.parallel_env(n_agents=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(actions)


def test_numpy_actions_accepted():
    env = mapf_v0.parallel_env(n_agents=2)
    env.reset(seed=0)
    env.step({"agent_0": np.int64(3), "agent_1": np.array([2])})


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"n_agents": 0}, ValueError, "n_agents must be >= 1"),
        ({"n_agents": 2.0}, TypeError, "n_agents must be an integer"),
        ({"n_agents": 300}, ValueError, "at most 256 agents"),
        ({"map_name": "env0"}, ValueError, "built-ins: env1"),
        ({"max_speed": 1.0}, ValueError, "max_speed"),
        ({"agent_radius": 0.5}, ValueError, "agent_radius"),
        ({"max_steps": 0}, ValueError, "max_steps"),
        ({"dt": -1}, ValueError, "dt"),
        ({"render_mode": "ansi"}, ValueError, "render_mode"),
        ({"reward_weights": {"k1": 1}}, TypeError, "RewardWeights"),
        ({"start_target_range": (1,)}, ValueError, "start_target_range"),
        ({"n_agents": 1, "scenario": {"starts": [(0, 0)]}}, ValueError, "'starts' and 'targets'"),
        ({"n_agents": 1, "scenario": {"starts": [(0, 0)], "targets": [(99, 0)]}}, ValueError, "agent_0"),
        (
            {"n_agents": 2, "scenario": {"starts": [(0, 0), (0, 0)], "targets": [(1, 1), (2, 2)]}},
            ValueError,
            "distinct",
        ),
    ],
)
def test_bad_construction(kwargs, error, match):
    with pytest.raises(error, match=match):
        mapf_v0.parallel_env(**kwargs)


def test_render_and_trajectory_png(tmp_path):
    env = mapf_v0.parallel_env(n_agents=3, map_name="env3", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(5):
        env.step({a: int(env._expert[i]) for i, a in enumerate(env.agents)})
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8 and frame.shape[0] > 100
    assert frame.std() > 0
    path = save_trajectory_png(env.trajectory(), tmp_path / "t.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert env.trajectory().positions.shape == (6, 3, 2)


def test_human_without_display_is_clear(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    import sys

    if sys.platform.startswith("linux"):
        with pytest.raises(RuntimeError, match="needs a display"):
            mapf_v0.parallel_env(render_mode="human")


@pytest.mark.slow
def test_supersuit_pipeline_and_ppo_learns():
    import supersuit as ss
    from stable_baselines3 import PPO

    env = mapf_v0.parallel_env(n_agents=3, map_name="env2", max_steps=50)
    env.configure(map_name="env3")  # pending settings travel with the copies SuperSuit makes
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    venv = ss.concat_vec_envs_v1(venv, 2, num_cpus=0, base_class="stable_baselines3")
    assert venv.num_envs == 6
    # no seed=: raw SuperSuit lacks VecEnv.seed (sb3_mapf.make_vec_env adds it)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, device="cpu")
    model.learn(total_timesteps=2 * 6 * 64)
    obs = venv.reset()
    assert obs.shape == (6, 279)
    actions, _ = model.predict(obs)
    venv.step(actions)
    # raw SuperSuit has no env_method (sb3_mapf.make_vec_env adds it); reach the copies directly
    assert {v.par_env.grid_map.name for v in venv.venv.vec_envs} == {"env3"}
