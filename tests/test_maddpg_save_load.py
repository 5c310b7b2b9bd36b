"""Save/load as sb3-contrib's test_save_load.py: exact parameters, identical predictions, replay buffer
round trip, other team sizes for acting, clear errors for training on a different team size."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from toy_envs import ToyParallelEnv

from sb3_mapf import MADDPG, MATD3, make_vec_env, predict_actions

TINY = dict(
    batch_size=16,
    learning_starts=30,
    buffer_size=400,
    policy_kwargs=dict(net_arch=dict(pi=[16], qf=[16])),
    seed=0,
    device="cpu",
)


@pytest.mark.parametrize("algo", [MADDPG, MATD3])
@pytest.mark.parametrize("action", ["discrete", "box"])
def test_save_load_exact(tmp_path, algo, action):
    venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=0, n_agents=3, action=action)
    model = algo(
        "MlpPolicy",
        venv,
        action_scheme="gumbel_softmax" if action == "discrete" else "gaussian_argmax",
        **TINY,
    )
    model.learn(150)
    obs = np.random.default_rng(0).normal(size=(10, 6)).astype(np.float32)
    before, _ = model.predict(obs, deterministic=True)
    params = model.get_parameters()
    model.save(tmp_path / "model.zip")

    loaded = algo.load(tmp_path / "model.zip", device="cpu")
    assert loaded.n_agents == 3 and loaded.action_scheme == model.action_scheme
    new_params = loaded.get_parameters()
    assert params.keys() == new_params.keys()
    for name in params:  # policy weights and both optimizer states
        flat_a, flat_b = _flatten(params[name]), _flatten(new_params[name])
        assert len(flat_a) == len(flat_b)
        for a, b in zip(flat_a, flat_b, strict=True):
            assert th.equal(a, b), name
    after, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(before, after)

    # continue training with an env of the same team size
    loaded.set_env(make_vec_env(ToyParallelEnv, n_envs=2, n_agents=3, action=action))  # SB3: same n_envs
    loaded.learn(60, reset_num_timesteps=False)
    assert loaded.num_timesteps == 150 + 60


def _flatten(state) -> list[th.Tensor]:
    if isinstance(state, th.Tensor):
        return [state]
    if isinstance(state, dict):
        return [t for k in sorted(state, key=str) for t in _flatten(state[k])]
    if isinstance(state, list | tuple):
        return [t for s in state for t in _flatten(s)]
    return [] if state is None else [th.as_tensor(state)]


def test_trained_with_3_acts_with_4_6_8(tmp_path):
    venv = make_vec_env(ToyParallelEnv, n_envs=1, seed=0, n_agents=3)
    model = MADDPG("MlpPolicy", venv, **TINY)
    model.learn(90)
    model.save(tmp_path / "m3")
    loaded = MADDPG.load(tmp_path / "m3", device="cpu")
    for n in (4, 6, 8):
        env = ToyParallelEnv(n_agents=n)
        obs, _ = env.reset(seed=n)
        actions = predict_actions(loaded, obs)
        assert len(actions) == n
        expected, _ = model.predict(np.stack(list(obs.values())))
        assert list(actions.values()) == list(expected)
        env.step(actions)


def test_different_team_size_for_training_is_a_clear_error(tmp_path):
    venv = make_vec_env(ToyParallelEnv, n_envs=1, n_agents=3)
    model = MADDPG("MlpPolicy", venv, **TINY)
    model.save(tmp_path / "m3")
    six = make_vec_env(ToyParallelEnv, n_envs=1, n_agents=6)
    with pytest.raises(ValueError, match="trained with 3 agents.*has 6"):
        model.set_env(six)
    with pytest.raises(ValueError, match="trained with 3 agents.*has 6"):
        MADDPG.load(tmp_path / "m3", env=six)


def test_load_against_other_observation_size_is_a_clear_error(tmp_path):
    model = MADDPG("MlpPolicy", make_vec_env(ToyParallelEnv, n_agents=2), **TINY)
    model.save(tmp_path / "m")
    other = make_vec_env(ToyParallelEnv, n_agents=2, obs_dim=7)
    message = r"m\.zip: the model was trained for observations of shape \(6,\), the env gives \(7,\)"
    with pytest.raises(ValueError, match=message):
        MADDPG.load(tmp_path / "m", env=other)


@pytest.mark.parametrize("optimize", [True, False])
def test_replay_buffer_round_trip(tmp_path, optimize):
    venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=0, n_agents=3, max_steps=4)
    model = MATD3("MlpPolicy", venv, optimize_memory_usage=optimize, **TINY)
    model.learn(120)
    model.save_replay_buffer(tmp_path / "buffer")
    old = model.replay_buffer
    model.load_replay_buffer(tmp_path / "buffer")
    new = model.replay_buffer
    assert new is not old and new.pos == old.pos and new.full == old.full
    for a, b in zip(old.observations, new.observations, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(old.actions, new.actions)
    np.testing.assert_array_equal(old.timeouts, new.timeouts)
    assert old.final_observations.keys() == new.final_observations.keys()
    np.random.seed(1)  # noqa: NPY002 - the buffer samples from the global RNG (SB3 seeding)
    s_old = old.sample(32)
    np.random.seed(1)  # noqa: NPY002 - the buffer samples from the global RNG (SB3 seeding)
    s_new = new.sample(32)
    for a, b in zip(s_old, s_new, strict=True):
        assert th.equal(a, b)
    model.learn(30, reset_num_timesteps=False)  # training continues from the loaded buffer
