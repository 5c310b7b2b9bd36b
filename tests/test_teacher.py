"""The centralized teacher: a real planner, invisible to the actor and to evaluation; its labels in the
buffer belong to the next observations; MADDPG imitates them and executes them on schedule."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from bench_scripts import load
from gymnasium import spaces

from sb3_mapf import MADDPG, make_env, make_vec_env
from sb3_mapf.config import ExperimentConfig
from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.actions import N_ACTIONS
from sb3_mapf.evaluation import evaluate
from sb3_mapf.evaluation.evaluation import make_eval_env
from sb3_mapf.maddpg.buffers import JointReplayBuffer
from sb3_mapf.planners.teacher import TEACHERS, TeacherWrapper, make_teacher
from sb3_mapf.training.train import eval_env_kwargs

N_COPIES, N_AGENTS, OBS_DIM = 2, 3, 4
OBS_SPACE = spaces.Box(-1e3, 1e3, (OBS_DIM,), np.float32)


@pytest.mark.parametrize("teacher", TEACHERS)
@pytest.mark.parametrize(("map_name", "n"), [("env1", 4), ("random-32-32-10", 8)])
def test_teacher_labels_are_a_planner(teacher, map_name, n):
    """Every agent following its label reaches its target, with no collision."""
    env = make_env("mapf_v0", n_agents=n, map_name=map_name, teacher=teacher)
    for seed in range(3):
        _, infos = env.reset(seed=seed)
        while env.agents:
            labels = {a: infos[a]["teacher_action"] for a in env.agents}
            assert all(isinstance(v, int) and 0 <= v < N_ACTIONS for v in labels.values())
            _, _, term, _, infos = env.step(labels)
        assert all(term.values()), f"{teacher} on {map_name}, seed {seed}: not every agent arrived"
        assert sum(infos[a]["collisions"] for a in infos) == 0


def test_teacher_is_not_in_the_observation():
    """The same seeded rollout with and without the teacher: identical observations, rewards, infos."""
    plain = mapf_v0.parallel_env(n_agents=4, map_name="env2")
    taught = make_env("mapf_v0", n_agents=4, map_name="env2", teacher="pibt")
    rng = np.random.default_rng(0)
    for seed in (0, 1):
        (obs_a, info_a), (obs_b, info_b) = plain.reset(seed=seed), taught.reset(seed=seed)
        while True:
            for a in plain.possible_agents:
                np.testing.assert_array_equal(obs_a[a], obs_b[a])
                assert "teacher_action" not in info_a[a]
                assert {k: v for k, v in info_b[a].items() if k != "teacher_action"} == info_a[a]
            if not plain.agents:
                break
            acts = {a: int(rng.integers(N_ACTIONS)) for a in plain.agents}
            obs_a, rew_a, *_, info_a = plain.step(acts)
            obs_b, rew_b, *_, info_b = taught.step(acts)
            assert rew_a == rew_b


@pytest.mark.parametrize("teacher", TEACHERS)
def test_evaluation_builds_no_teacher(monkeypatch, teacher):
    def refuse(self, world):
        raise AssertionError("the planner was asked during evaluation")

    monkeypatch.setattr(type(make_teacher(teacher)), "act", refuse)
    with pytest.raises(AssertionError, match="asked during evaluation"):  # the patch is effective
        make_env("mapf_v0", n_agents=3, teacher=teacher).reset(seed=0)
    config = ExperimentConfig.model_validate({"env": {"teacher": teacher}})
    kwargs = eval_env_kwargs(config)
    assert kwargs["teacher"] == teacher  # the training env's arguments, teacher included ...
    assert not isinstance(make_eval_env("env1", 3, **kwargs), TeacherWrapper)  # ... and the eval env drops it
    result = evaluate(lambda obs: dict.fromkeys(obs, 0), ["env1"], 3, episodes=2, **kwargs)
    assert len(result.episodes) == 2


def _labelled_buffer(optimize: bool, ends: list[list[bool]]) -> JointReplayBuffer:
    """A buffer filled with obs[..., 0] = t; the label of step t (the state t + 1) is (t + 1 + slot) % 9."""
    buffer = JointReplayBuffer(
        64, OBS_SPACE, spaces.Discrete(N_ACTIONS), device="cpu", n_envs=N_COPIES * N_AGENTS,
        optimize_memory_usage=optimize, n_agents=N_AGENTS, teacher=True,
    )  # fmt: skip
    slots = N_COPIES * N_AGENTS
    for t, end in enumerate(ends):
        obs = np.zeros((slots, OBS_DIM), np.float32)
        obs[:, 0], obs[:, 1] = t, np.arange(slots)
        nxt = obs.copy()
        nxt[:, 0] = t + 1
        done = np.repeat(end, N_AGENTS)
        infos = [{"teacher_action": (t + 1 + s) % N_ACTIONS} for s in range(slots)]
        infos[0] = {} if t == 2 else infos[0]  # a step without a label
        buffer.add(obs, nxt, np.zeros((slots, N_ACTIONS)), np.zeros(slots), done, infos)
    return buffer


@pytest.mark.parametrize("optimize", [True, False])
def test_buffer_labels_next_observations_and_masks_resets(optimize, tmp_path):
    ends = [[t % 5 == 4, t % 7 == 6] for t in range(20)]
    buffer = _labelled_buffer(optimize, ends)
    data = buffer.sample(400)
    t = data.observations[:, 0, 0].long().numpy()
    slot = data.observations[:, :, 1].long().numpy()
    copy = slot[:, 0] // N_AGENTS
    expected_mask = ~np.array([ends[ti][ci] for ti, ci in zip(t, copy, strict=True)])[:, None].repeat(3, 1)
    expected_mask &= ~((t == 2)[:, None] & (slot == 0))
    np.testing.assert_array_equal(data.teacher_mask.numpy() > 0, expected_mask)
    labels = data.teacher_actions.numpy()
    np.testing.assert_array_equal(labels[expected_mask], ((t[:, None] + 1 + slot) % N_ACTIONS)[expected_mask])
    assert data.teacher_actions.dtype == th.int64

    buffer.save(tmp_path / "buf")
    loaded = JointReplayBuffer.load(tmp_path / "buf.npz", device="cpu")
    assert loaded.teacher
    np.testing.assert_array_equal(loaded.teacher_actions, buffer.teacher_actions)
    np.testing.assert_array_equal(loaded.teacher_mask, buffer.teacher_mask)
    np.random.seed(3)  # noqa: NPY002 - the buffer samples from numpy's global RNG, as SB3's do
    a = buffer.sample(32)
    np.random.seed(3)  # noqa: NPY002
    b = loaded.sample(32)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.numpy(), y.numpy())


def test_buffer_without_teacher_is_unchanged(tmp_path):
    buffer = JointReplayBuffer(8, OBS_SPACE, spaces.Discrete(3), device="cpu", n_envs=3, n_agents=3)
    buffer.add(np.zeros((3, 4)), np.ones((3, 4)), np.zeros((3, 3)), np.zeros(3), np.zeros(3), [{}] * 3)
    data = buffer.sample(2)
    assert type(data).__name__ == "JointReplaySamples" and len(data) == 5
    assert not hasattr(buffer, "teacher_actions")
    buffer.save(tmp_path / "plain")
    assert not JointReplayBuffer.load(tmp_path / "plain.npz").teacher


def _taught_model(teacher: str = "pibt", **kwargs) -> MADDPG:
    venv = make_vec_env("mapf_v0", n_envs=2, seed=0, n_agents=3, map_name="env1", teacher=teacher)
    options = dict(learning_starts=10**6, batch_size=64, bc_source="teacher", seed=0, device="cpu")
    return MADDPG("MlpPolicy", venv, **{**options, **kwargs})


def _agreement(model: MADDPG) -> float:
    """How often the actor's greedy action is the teacher's on the labelled visited states."""
    buf = model.replay_buffer
    rows = buf.pos
    keep = buf.teacher_mask[:rows].reshape(-1)
    obs = buf._decode([p[1 : rows + 1] for p in buf.observations]).reshape(-1, buf.obs_dim)[keep]
    with th.no_grad():
        greedy = model.actor(th.as_tensor(obs)).argmax(-1).numpy()
    return float((greedy == buf.teacher_actions[:rows].reshape(-1)[keep]).mean())


@pytest.mark.parametrize("teacher", TEACHERS)
def test_pretraining_on_teacher_labels_imitates_the_teacher(teacher):
    model = _taught_model(teacher, warmup_expert_prob=1.0)  # the teacher drives the whole warm-up
    model.learn(900)
    assert model.replay_buffer.teacher_mask[: model.replay_buffer.pos].mean() > 0.9
    before = _agreement(model)
    model.pretrain_actor(300)
    after = _agreement(model)
    assert after > 0.7 and after > before + 0.3, (before, after)


def test_teacher_rollouts_execute_the_labels():
    """With teacher_rollout_prob 1 every stored action is the label of the state it was taken in."""
    model = _taught_model(learning_starts=0, teacher_rollout_prob=1.0, train_freq=1000)
    model.learn(600)
    buf = model.replay_buffer
    rows = buf.pos
    executed = buf.actions[1:rows].argmax(-1)  # Gumbel one-hots
    previous = buf.teacher_actions[: rows - 1]
    keep = buf.teacher_mask[: rows - 1]
    assert keep.mean() > 0.9
    np.testing.assert_array_equal(executed[keep], previous[keep])


@pytest.mark.parametrize("teacher", ["pibt", "pibt-local"])  # lacam labels through the same path, dearer
def test_learn_with_teacher_bc_and_schedule(teacher):
    model = _taught_model(
        teacher, learning_starts=300, bc_pretrain_steps=20, bc_coef=1.0, teacher_rollout_prob=(1.0, 0.0),
        warmup_expert_prob=0.5,
    )  # fmt: skip
    model.learn(900)
    assert np.isfinite(model.logger.name_to_value["train/bc_loss"])
    assert np.isfinite(model.logger.name_to_value["train/bc_pretrain_loss"])
    model._current_progress_remaining = 0.25
    assert model.teacher_prob() == pytest.approx(0.25)


def test_teacher_options_errors():
    venv = make_vec_env("mapf_v0", n_envs=1, seed=0, n_agents=3)  # no teacher
    model = MADDPG("MlpPolicy", venv, learning_starts=50, bc_source="teacher", warmup_expert_prob=1.0)
    with pytest.raises(ValueError, match="env with a centralized teacher"):
        model.learn(60)
    with pytest.raises(ValueError, match="bc_source must be one of"):
        MADDPG("MlpPolicy", venv, bc_source="oracle")
    with pytest.raises(ValueError, match="teacher_rollout_prob must be"):
        MADDPG("MlpPolicy", venv, teacher_rollout_prob=1.5)
    with pytest.raises(ValueError, match="unknown teacher 'astar'"):
        make_env("mapf_v0", teacher="astar")


def test_teacher_cost_quick_runs(capsys):
    load("teacher_cost").main(["--quick", "--episodes", "1"])
    out = capsys.readouterr().out
    assert "random-32-32-10" in out and "pibt-complete" in out and "pibt-local" in out
