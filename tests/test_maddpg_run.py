"""Short learn runs (as sb3-contrib's test_run.py), the critic's input order, logging and bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import configure
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv
from toy_envs import ToyParallelEnv

from sb3_mapf import MADDPG, MATD3, make_vec_env, predict_actions
from sb3_mapf.maddpg.policies import CentralCritic

TINY = dict(
    batch_size=16,
    learning_starts=30,
    buffer_size=500,
    policy_kwargs=dict(net_arch=dict(pi=[16], qf=[16])),
    seed=0,
    device="cpu",
)


@pytest.mark.parametrize("algo", [MADDPG, MATD3])
@pytest.mark.parametrize(
    "action, scheme",
    [("discrete", "gaussian_argmax"), ("discrete", "gumbel_softmax"), ("box", "gaussian_argmax")],
)
def test_learn_runs(algo, action, scheme):
    venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=0, n_agents=3, action=action)
    model = algo("MlpPolicy", venv, action_scheme=scheme, **TINY)
    model.learn(240)
    assert model.num_timesteps == 240  # agent-steps: 40 vec steps x 6 slots
    # one update per vec-env step once learning has started (num_timesteps > 30)
    assert model._n_updates == 40 - 5
    single, _ = model.predict(np.zeros(6, dtype=np.float32))
    batch, _ = model.predict(np.zeros((4, 6), dtype=np.float32))
    if action == "discrete":
        assert single.shape == () and batch.shape == (4,)
        assert all(0 <= a < 3 for a in batch)
    else:
        assert single.shape == (2,) and batch.shape == (4, 2)
        assert np.all(np.abs(batch) <= 1)


def test_box_action_noise_and_gradient_steps_minus_one():
    venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=0, n_agents=2, action="box")
    noise = NormalActionNoise(np.zeros(2), 0.3 * np.ones(2))
    model = MATD3("MlpPolicy", venv, action_noise=noise, train_freq=3, gradient_steps=-1, **TINY)
    model.learn(120)  # 30 vec steps of 4 slots; rollouts of 3 vec steps = 6 joint transitions
    rollouts_after_start = sum(1 for k in range(1, 11) if 12 * k > 30)
    assert model._n_updates == 6 * rollouts_after_start


def test_learning_is_reproducible_with_seed():
    def run():
        venv = make_vec_env(ToyParallelEnv, n_envs=2, n_agents=3)
        model = MADDPG("MlpPolicy", venv, **TINY)
        model.learn(180)
        return th.cat([p.detach().flatten() for p in model.policy.parameters()])

    assert th.equal(run(), run())


def test_critic_input_keeps_agent_order_and_copy_boundaries():
    """Agent i's critic input is [o_i, a_i, o_{i+1}, a_{i+1}, ...] from one env copy at one step."""
    n_agents, obs_dim, act_dim = 3, 2, 1
    critic = CentralCritic(obs_dim, act_dim, n_agents, net_arch=[4], n_critics=1)
    batch = 2
    # observation value = 100 * batch row (copy and time step) + 10 * agent + feature, action = -(that)
    b, i, f = np.meshgrid(np.arange(batch), np.arange(n_agents), np.arange(obs_dim), indexing="ij")
    obs = th.as_tensor(100.0 * b + 10.0 * i + f)
    actions = th.as_tensor(
        -(100.0 * np.arange(batch)[:, None, None] + 10.0 * np.arange(n_agents)[None, :, None])
    )
    x = critic.joint_input(obs.float(), actions.float())
    assert x.shape == (batch, n_agents, n_agents * (obs_dim + act_dim))
    expected = np.array(
        [
            [[100 * row + 10 * k + f for f in range(obs_dim)] + [-(100 * row + 10 * k)] for k in order]
            for row in range(batch)
            for order in ([0, 1, 2], [1, 2, 0], [2, 0, 1])
        ]
    ).reshape(batch, n_agents, -1)
    np.testing.assert_array_equal(x.numpy(), expected)
    # the actor update replaces only the ego agent's own action
    ego = th.full((batch, n_agents, act_dim), 7.0)
    x_ego = critic.joint_input(obs.float(), actions.float(), ego_actions=ego).numpy()
    np.testing.assert_array_equal(x_ego[:, :, obs_dim], 7.0)
    np.testing.assert_array_equal(np.delete(x_ego, obs_dim, axis=2), np.delete(expected, obs_dim, axis=2))


def test_sampled_batches_feed_the_critic_per_copy():
    """End to end: what the model trains on never mixes the agents of different copies."""
    venv = make_vec_env(ToyParallelEnv, n_envs=3, seed=0, n_agents=3)
    for c in range(3):
        venv.set_attr("tag", float(c), indices=[3 * c])
    model = MADDPG("MlpPolicy", venv, **TINY)
    model.learn(90)
    data = model.replay_buffer.sample(64)
    x = model.critic.joint_input(data.observations, data.actions).numpy()
    blocks = x.reshape(64, 3, 3, -1)  # (batch, ego, block, obs + act)
    tags, agent_ids, steps = blocks[..., 0], blocks[..., 1], blocks[..., 2]
    assert np.all(tags == tags[:, :1, :1]) and np.all(steps == steps[:, :1, :1])
    np.testing.assert_array_equal(agent_ids[0], [[0, 1, 2], [1, 2, 0], [2, 0, 1]])


def test_logging_tensorboard_progress_bar(tmp_path):
    venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=0, n_agents=2, max_steps=4)
    model = MADDPG("MlpPolicy", venv, tensorboard_log=str(tmp_path / "tb"), **TINY)
    model.learn(200, log_interval=1, progress_bar=True)
    assert list((tmp_path / "tb").glob("MADDPG_1/events.out.tfevents.*"))
    # the same figures in a CSV log: per-agent critic losses (paper Fig. 8), episode reward (Fig. 9)
    model = MADDPG("MlpPolicy", venv, **TINY)
    model.set_logger(configure(str(tmp_path / "csv"), ["csv"]))
    model.learn(200, log_interval=1)
    header = (tmp_path / "csv" / "progress.csv").read_text().splitlines()[0].split(",")
    wanted = {"rollout/ep_rew_mean", "train/critic_loss", "train/actor_loss"}
    assert wanted | {"train/critic_loss_agent_0", "train/critic_loss_agent_1"} <= set(header)


def test_per_agent_critic_losses_logged():
    venv = make_vec_env(ToyParallelEnv, n_envs=1, seed=0, n_agents=3)
    model = MATD3("MlpPolicy", venv, **TINY)
    model.learn(120)
    logged = model.logger.name_to_value
    per_agent = [logged[f"train/critic_loss_agent_{i}"] for i in range(3)]
    # the total is the mean over agents of the per-agent losses (each summed over the twin critics)
    assert logged["train/critic_loss"] > 0 and all(v > 0 for v in per_agent)
    assert "train/actor_loss" in logged


def test_predict_actions_dict_any_number_of_agents():
    venv = make_vec_env(ToyParallelEnv, n_envs=1, n_agents=3)
    model = MADDPG("MlpPolicy", venv, **TINY)
    env = ToyParallelEnv(n_agents=5)
    obs, _ = env.reset(seed=0)
    actions = predict_actions(model, obs)
    assert list(actions) == env.possible_agents and all(isinstance(a, int) for a in actions.values())
    batch, _ = model.predict(np.stack(list(obs.values())))
    assert list(actions.values()) == list(batch)
    with pytest.raises(ValueError, match="expects"):
        predict_actions(model, {"a": np.zeros(3)})
    with pytest.raises(TypeError, match="dict"):
        predict_actions(model, [np.zeros(6)])


def test_bad_input():
    venv = make_vec_env(ToyParallelEnv, n_agents=2)
    with pytest.raises(ValueError, match="action_scheme"):
        MADDPG("MlpPolicy", venv, action_scheme="softmax")
    with pytest.raises(TypeError, match="make_vec_env"):
        MADDPG("MlpPolicy", "mapf_v0")
    with pytest.raises(TypeError, match="make_vec_env"):
        MADDPG("MlpPolicy", DummyVecEnv([lambda: _gym_env()]))
    with pytest.raises(ValueError, match="batch_size"):
        MADDPG("MlpPolicy", venv, batch_size=0)
    with pytest.raises(ValueError, match="tau"):
        MATD3("MlpPolicy", venv, tau=2.0)


def _gym_env():
    import gymnasium as gym

    class Env(gym.Env):
        observation_space = spaces.Box(-1, 1, (3,), np.float32)
        action_space = spaces.Discrete(2)

        def reset(self, seed=None, options=None):
            return np.zeros(3, dtype=np.float32), {}

        def step(self, action):
            return np.zeros(3, dtype=np.float32), 0.0, True, False, {}

    return Env()


@pytest.mark.parametrize("algo", [MADDPG, MATD3])
def test_learn_on_mapf_v0(algo):
    venv = make_vec_env("mapf_v0", n_envs=2, seed=0, n_agents=3, map_name="env1", max_steps=20)
    assert venv.n_agents == 3 and venv.observation_space.shape == (279,)
    model = algo("MlpPolicy", venv, **TINY)
    # the lattice part is stored as exact uint8 (values 0, 0.5, 1)
    assert [s.dtype for s in model.replay_buffer.obs_segments] == ["float32", "uint8"]
    model.learn(180)
    assert model.replay_buffer.obs_segments[1].dtype == "uint8"  # never promoted: exact
    venv.env_method("configure", map_name="env2", start_target_range=(1.0, 3.0))
    model.learn(60, reset_num_timesteps=False)
    obs = venv.reset()
    actions, _ = model.predict(obs)
    assert actions.shape == (6,) and actions.dtype.kind == "i"


@pytest.mark.parametrize("algo", [MADDPG, MATD3])
def test_bfloat16_updates_follow_float32_ones(algo):
    """The same seeded run in bfloat16 autocast keeps float32 weights and lands far closer to the
    float32 run's weights than either is to the start (bfloat16 rounds to 8 bits of mantissa)."""

    def weights(model):
        return th.cat([p.detach().flatten() for p in model.policy.parameters()])

    def run(precision, steps):
        venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=0, n_agents=3)
        model = algo("MlpPolicy", venv, precision=precision, **TINY)
        if steps:
            model.learn(steps)
        return weights(model)

    start, w32, w16 = run("float32", 0), run("float32", 120), run("bfloat16", 120)
    assert w16.dtype == th.float32 and th.isfinite(w16).all()
    assert (w16 - w32).norm() < 0.1 * (w32 - start).norm()
    assert not th.equal(w16, w32)  # bfloat16 did run: its rounding shows


def test_precision_is_checked_and_saved(tmp_path):
    venv = make_vec_env(ToyParallelEnv, n_envs=1, seed=0, n_agents=2)
    with pytest.raises(ValueError, match=r"precision must be one of \['float32', 'bfloat16'\], got 'fp16'"):
        MADDPG("MlpPolicy", venv, precision="fp16", **TINY)
    MADDPG("MlpPolicy", venv, precision="bfloat16", **TINY).save(tmp_path / "m")
    assert MADDPG.load(tmp_path / "m").precision == "bfloat16"
