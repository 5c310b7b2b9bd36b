"""Expert guidance of MADDPG/MATD3: guided warm-up, behaviour-cloning pretrain, BC term in the actor loss.

mapf_v0 puts the A* expert's action in every observation (``personal[7:16]``, one-hot), so the guide is
read from the observation through ``expert_action_slice`` and nothing here knows about the env.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure
from toy_envs import ToyParallelEnv

from sb3_mapf import MADDPG, MATD3, make_vec_env

EXPERT = (7, 16)
SMALL = dict(
    batch_size=64,
    buffer_size=5_000,
    policy_kwargs=dict(net_arch=dict(pi=[64], qf=[32])),
    seed=0,
    device="cpu",
)


def _venv(n_envs: int = 2, n_agents: int = 3):
    return make_vec_env(
        "mapf_v0", n_envs=n_envs, seed=0, n_agents=n_agents, map_name="env3", max_steps=40,
        start_target_range=(2, 8),
    )  # fmt: skip


def _stored(model) -> tuple[np.ndarray, np.ndarray]:
    """Every stored (observation, action vector) pair so far, decoded, flattened over copies and agents."""
    buf = model.replay_buffer
    obs = buf._decode([p[: buf.pos] for p in buf.observations]).reshape(-1, buf.obs_dim)
    return obs, buf.actions[: buf.pos].reshape(-1, buf.action_dim)


def _expert_share(model) -> float:
    obs, actions = _stored(model)
    return float(np.mean(actions.argmax(-1) == obs[:, EXPERT[0] : EXPERT[1]].argmax(-1)))


@pytest.mark.parametrize("scheme", ["gumbel_softmax", "gaussian_argmax"])
def test_warmup_with_prob_one_stores_exactly_the_expert_actions(scheme):
    model = MADDPG(
        "MlpPolicy", _venv(), learning_starts=10_000, expert_action_slice=EXPERT, warmup_expert_prob=1.0,
        action_scheme=scheme, **SMALL,
    )  # fmt: skip
    model.learn(600)  # all warm-up: 100 vec steps x 6 slots, no update
    assert model._n_updates == 0
    obs, actions = _stored(model)
    assert len(obs) == 600
    np.testing.assert_array_equal(actions.argmax(-1), obs[:, 7:16].argmax(-1))
    assert np.all(np.abs(actions) <= 1.0)
    if scheme == "gumbel_softmax":
        np.testing.assert_array_equal(actions, np.eye(9, dtype=np.float32)[actions.argmax(-1)])


def test_warmup_mixture_share_follows_the_probability():
    shares = {}
    for prob in (0.0, 0.5):
        model = MADDPG(
            "MlpPolicy", _venv(), learning_starts=10_000, expert_action_slice=EXPERT,
            warmup_expert_prob=prob, **SMALL,
        )  # fmt: skip
        model.learn(1200)
        shares[prob] = _expert_share(model)
    # uniform: the expert's action by chance 1/9; half guided: 0.5 + 0.5/9 = 0.556 (1200 draws: sd 0.014)
    assert abs(shares[0.0] - 1 / 9) < 0.05
    assert abs(shares[0.5] - (0.5 + 0.5 / 9)) < 0.06


def test_default_warmup_is_uniform_random_without_a_slice():
    model = MADDPG("MlpPolicy", _venv(), learning_starts=10_000, **SMALL)
    model.learn(1200)
    assert abs(_expert_share(model) - 1 / 9) < 0.05


def test_bc_pretrain_makes_the_actor_follow_the_expert():
    model = MADDPG(
        "MlpPolicy", _venv(), learning_starts=600, expert_action_slice=EXPERT, warmup_expert_prob=1.0,
        bc_pretrain_steps=300, train_freq=1000, **SMALL,
    )  # fmt: skip
    model.set_logger(configure(None, []))
    obs = th.as_tensor(_eval_obs(), dtype=th.float32)
    labels = obs[:, 7:16].argmax(-1)
    before = float((model.actor(obs).argmax(-1) == labels).float().mean())
    model.learn(612)  # warm-up, then one rollout after learning_starts: the pretrain + 1 RL update
    assert model._bc_pretrained and model._n_updates == 1
    after = float((model.actor(obs).argmax(-1) == labels).float().mean())
    assert before < 0.5
    assert after > 0.9
    # the target actor starts from the cloned actor (the one RL update moved the actor by Polyak only)
    target_agree = float((model.actor_target(obs).argmax(-1) == labels).float().mean())
    assert target_agree > 0.9


def _eval_obs() -> np.ndarray:
    """Observations of fresh episodes (not from the buffer) to check generalisation of the clone."""
    from sb3_mapf.envs import mapf_v0

    env = mapf_v0.parallel_env(n_agents=4, map_name="env4", start_target_range=(2, 10))
    rows = []
    for seed in range(20):
        obs, _ = env.reset(seed=1000 + seed)
        rows.extend(obs.values())
    return np.asarray(rows)


@pytest.mark.parametrize("algo", [MADDPG, MATD3])
def test_bc_coef_adds_the_bc_term_and_keeps_the_actor_near_the_expert(algo):
    def agreement(bc_coef: float) -> float:
        model = algo(
            "MlpPolicy", _venv(), learning_starts=600, expert_action_slice=EXPERT, warmup_expert_prob=1.0,
            bc_pretrain_steps=300, bc_coef=bc_coef, **SMALL,
        )  # fmt: skip
        model.set_logger(configure(None, []))
        model.learn(1200)
        if bc_coef > 0:
            assert model.logger.name_to_value["train/bc_loss"] > 0
        else:
            assert "train/bc_loss" not in model.logger.name_to_value
        obs = th.as_tensor(_eval_obs(), dtype=th.float32)
        return float((model.actor(obs).argmax(-1) == obs[:, 7:16].argmax(-1)).float().mean())

    assert agreement(1.0) > 0.85


def test_guide_options_survive_save_load(tmp_path):
    model = MADDPG(
        "MlpPolicy", _venv(), learning_starts=60, expert_action_slice=EXPERT, warmup_expert_prob=0.8,
        bc_pretrain_steps=5, bc_coef=0.5, **SMALL,
    )  # fmt: skip
    model.learn(120)
    model.save(tmp_path / "m.zip")
    loaded = MADDPG.load(tmp_path / "m.zip", device="cpu")
    assert loaded.expert_action_slice == EXPERT
    assert (loaded.warmup_expert_prob, loaded.bc_pretrain_steps, loaded.bc_coef) == (0.8, 5, 0.5)
    assert loaded._bc_pretrained  # continuing training does not clone again


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(expert_action_slice=EXPERT, warmup_expert_prob=1.5), r"warmup_expert_prob must be in \[0, 1\]"),
        (dict(expert_action_slice=EXPERT, bc_pretrain_steps=-1), "bc_pretrain_steps must be"),
        (dict(expert_action_slice=EXPERT, bc_coef=-1.0), "bc_coef must be >= 0"),
        (dict(expert_action_slice=(7, 12)), r"must cover 9 values"),
        (dict(expert_action_slice=(275, 284)), r"inside the observation of size 279"),
        (dict(expert_action_slice=(9, 3)), "0 <= start < stop"),
        (dict(expert_action_slice="7:16"), r"must be \(start, stop\)"),
    ],
)
def test_bad_guide_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MADDPG("MlpPolicy", _venv(n_envs=1), **SMALL, **kwargs)


@pytest.mark.parametrize(
    "kwargs", [dict(bc_coef=0.5), dict(warmup_expert_prob=0.5), dict(bc_pretrain_steps=10)]
)
def test_guide_options_need_a_slice(kwargs):
    venv = make_vec_env(ToyParallelEnv, n_envs=1, seed=0, n_agents=2)  # publishes no obs_layout
    with pytest.raises(ValueError, match="need expert_action_slice"):
        MADDPG("MlpPolicy", venv, **SMALL, **kwargs)


def test_guide_needs_discrete_actions():
    venv = make_vec_env(ToyParallelEnv, n_envs=1, seed=0, n_agents=2, action="box")
    with pytest.raises(ValueError, match="needs a Discrete action space"):
        MADDPG("MlpPolicy", venv, expert_action_slice=(0, 2), **SMALL)
