"""Fair baselines: PPO and DQN with parameter sharing are behaviour-cloned on the labels the MADDPG family
imitates (guide or teacher) before they learn, and the benchmark gives them the family's budget."""

from __future__ import annotations

import re
import typing

import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN, PPO

from sb3_mapf import MADDPG, make_vec_env
from sb3_mapf.benchmark.runner import (
    build_shared_learner,
    method_config,
    run_benchmark,
    shared_pretraining,
    unpretrained_method,
)
from sb3_mapf.config import ConfigError, load_config
from sb3_mapf.maddpg.labels import BC_SOURCES
from sb3_mapf.methods import METHODS, Method, format_choices, get_method
from sb3_mapf.planners.teacher import TEACHERS
from sb3_mapf.training.pretrain import (
    DQFD_MARGIN,
    LabeledStates,
    bc_pretrain,
    collect_labeled_states,
    greedy_agreement,
    large_margin_loss,
)

ENV = dict(n_agents=3, map_name="env1", max_steps=40)
# small nets and a step size that clones in 200 steps; measured on env1: >= 99.7 % agreement after,
# 8-23 % before (3 seeds, PPO and DQN)
LEARNERS = {
    "ppo": (PPO, dict(n_steps=64, batch_size=64, learning_rate=1e-3)),
    "dqn": (DQN, dict(learning_starts=100, buffer_size=1000, learning_rate=1e-3)),
}
PRETRAIN = dict(n_states=1200, label_prob=0.8, batch_size=128)


def _model(name: str, seed: int = 0, **env: typing.Any):
    cls, kwargs = LEARNERS[name]
    venv = make_vec_env("mapf_v0", n_envs=2, seed=seed, **{**ENV, **env})
    return cls("MlpPolicy", venv, seed=seed, device="cpu", policy_kwargs={"net_arch": [64, 64]}, **kwargs)


@pytest.fixture(scope="module")
def held_out() -> LabeledStates:
    """Guide-labelled states of episodes (seed 99) that no model here trains on."""
    return collect_labeled_states(
        make_vec_env("mapf_v0", n_envs=2, seed=99, **ENV), 600, "guide", 0.8, seed=99
    )


@pytest.mark.parametrize("name", ["ppo", "dqn"])
def test_guide_pretraining_makes_greedy_actions_the_guides(name, held_out):
    th.manual_seed(0)
    plain, taught = _model(name), _model(name)
    result = bc_pretrain(taught, 200, "guide", **PRETRAIN)
    before, after = greedy_agreement(plain, held_out), greedy_agreement(taught, held_out)
    assert before < 0.5, before  # without pretraining the greedy action is the guide's by chance
    assert after >= 0.9, after
    assert len(result.losses) == 200 and result.agent_steps == 1200 and result.n_labeled == 1200
    assert np.mean(result.losses[-20:]) < 0.2 * np.mean(result.losses[:20]), result.losses[::20]


def test_collected_guide_labels_are_the_observations_one_hot():
    venv = make_vec_env("mapf_v0", n_envs=2, seed=3, **ENV)
    states = collect_labeled_states(venv, 60, "guide", 1.0, seed=0)
    expert = venv.get_attr("obs_layout", indices=[0])[0].expert
    assert len(states) == 60 and states.agent_steps == 60  # 10 vec steps of 6 slots
    np.testing.assert_array_equal(states.labels, states.observations[:, expert].argmax(-1))
    # one hot: the guide's one-hot holds exactly one 1
    np.testing.assert_array_equal(states.observations[:, expert].sum(-1), 1.0)
    assert len(collect_labeled_states(venv, 61, "guide", 1.0)) == 66  # rounded up to whole vec steps


@pytest.mark.parametrize("teacher", TEACHERS)
def test_teacher_pretraining_imitates_the_teacher(teacher):
    """The teacher sees the whole team, the actor one window: cloning is imperfect, and still learns."""
    venv_kwargs = dict(teacher=teacher)
    train = collect_labeled_states(
        make_vec_env("mapf_v0", n_envs=2, seed=5, **ENV, **venv_kwargs), 900, "teacher"
    )
    model = _model("ppo", **venv_kwargs)
    before = greedy_agreement(model, train)
    bc_pretrain(model, 300, "teacher", batch_size=128, states=train)
    after = greedy_agreement(model, train)
    assert after > 0.6 and after > before + 0.3, (before, after)


def test_large_margin_loss_by_hand():
    q = th.tensor([[1.0, 2.0, 0.0], [3.0, 0.0, 0.0], [0.5, 0.0, 0.2]], requires_grad=True)
    labels = th.tensor([0, 0, 0])
    # row 0: max(1 + 0, 2 + 0.8, 0 + 0.8) - 1 = 1.8; row 1: the label leads by 3 > margin: 0;
    # row 2: max(0.5, 0.8, 1.0) - 0.5 = 0.5
    loss = large_margin_loss(q, labels)
    assert loss.item() == pytest.approx((1.8 + 0.0 + 0.5) / 3)
    loss.backward()
    # a state whose label leads by the margin is left alone: no gradient; else up on the label, down on
    # the action that violates the margin most
    expected = th.tensor([[-1.0, 1.0, 0.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 1.0]]) / 3
    th.testing.assert_close(q.grad, expected)
    assert DQFD_MARGIN == 0.8


def test_dqn_pretraining_keeps_q_values_at_their_scale(held_out):
    """Why the margin loss and not cross-entropy on softmax(Q): the label's lead stops near the margin
    instead of growing, so the Q-values stay where TD learning can take them over."""
    model = _model("dqn")
    bc_pretrain(model, 200, "guide", **PRETRAIN)
    with th.no_grad():
        q = model.q_net(th.as_tensor(held_out.observations))
    lead = q.gather(1, th.as_tensor(held_out.labels)[:, None]).squeeze(1)
    others = q.clone()
    others.scatter_(1, th.as_tensor(held_out.labels)[:, None], -th.inf)
    gap = (lead - others.max(1).values).numpy()
    assert 0.5 * DQFD_MARGIN < np.median(gap) < 2 * DQFD_MARGIN, np.median(gap)
    assert q.abs().max().item() < 10, q.abs().max().item()
    # the target network is the trained one
    for p, t in zip(model.q_net.parameters(), model.q_net_target.parameters(), strict=True):
        th.testing.assert_close(p, t)


@pytest.mark.parametrize("name", ["ppo", "dqn"])
def test_save_load_after_pretraining_keeps_the_actions(name, held_out, tmp_path):
    model = _model(name)
    bc_pretrain(model, 50, "guide", **PRETRAIN)
    actions, _ = model.predict(held_out.observations, deterministic=True)
    model.save(tmp_path / "model.zip")
    loaded = LEARNERS[name][0].load(tmp_path / "model.zip", device="cpu")
    again, _ = loaded.predict(held_out.observations, deterministic=True)
    np.testing.assert_array_equal(actions, again)
    assert greedy_agreement(loaded, held_out) == greedy_agreement(model, held_out)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(steps=-1), r"steps \(bc_pretrain_steps\) must be a non-negative integer, got -1"),
        (dict(steps=2.5), r"must be a non-negative integer, got 2.5"),
        (dict(source="oracle"), r"bc_source must be one of \['guide', 'teacher'\], got 'oracle'"),
        (dict(source="teacher"), r"needs an env with a centralized teacher .*env\.teacher"),
        (
            dict(label_prob=1.5),
            r"label_prob \(warmup_expert_prob\) must be a probability in \[0, 1\], got 1.5",
        ),
        (dict(n_states=0), "n_states must be a positive integer, got 0"),
        (dict(batch_size=0), "batch_size must be a positive integer, got 0"),
    ],
)
def test_bad_pretraining_input_is_named(kwargs, message):
    options = {"steps": 5, "source": "guide", "n_states": 12, **kwargs}
    with pytest.raises(ValueError, match=message):
        bc_pretrain(_model("ppo"), **options)


def test_the_maddpg_family_is_refused():
    venv = make_vec_env("mapf_v0", n_envs=1, seed=0, **ENV)
    with pytest.raises(ValueError, match="the MADDPG family pretrains itself"):
        bc_pretrain(MADDPG("MlpPolicy", venv, device="cpu"), 5)


def test_config_bc_options():
    # the allowed values are the registry's own (sb3_mapf.config_choices reads BC_SOURCES)
    with pytest.raises(ConfigError, match=re.escape(f"Input should be {format_choices(BC_SOURCES)}")):
        load_config(overrides=["algo.bc_source=nobody"])
    config = load_config(overrides=["algo.bc_pretrain_steps=20", "algo.bc_source=teacher"])
    assert (config.algo.bc_pretrain_steps, config.algo.bc_source) == (20, "teacher")
    # configs that give them in algo.kwargs (as the recipe does) load with the fields set
    old = load_config(overrides=["algo.kwargs={bc_pretrain_steps: 30, bc_coef: 0.5}"])
    assert old.algo.bc_pretrain_steps == 30 and old.algo.kwargs == {"bc_coef": 0.5}
    with pytest.raises(
        ConfigError, match="algo.bc_pretrain_steps = 20 and algo.kwargs.bc_pretrain_steps = 30"
    ):
        load_config(overrides=["algo.bc_pretrain_steps=20", "algo.kwargs={bc_pretrain_steps: 30}"])
    with pytest.raises(ConfigError, match=r"algo.bc_source = 'oracle': Input should be 'guide' or 'teacher'"):
        load_config(overrides=["algo.bc_source=oracle"])
    with pytest.raises(ConfigError, match=r"algo.bc_pretrain_steps = -1: Input should be greater"):
        load_config(overrides=["algo.bc_pretrain_steps=-1"])


def test_benchmark_budget_is_the_maddpg_familys():
    recipe = load_config(
        overrides=[
            "env.n_agents=3",
            "algo.learning_starts=600",
            "algo.batch_size=64",
            "algo.bc_source=teacher",
            "algo.kwargs={bc_pretrain_steps: 300, warmup_expert_prob: 0.5, bc_coef: 1.0}",
        ]
    )
    expected = dict(bc_pretrain_steps=300, bc_source="teacher", warmup_expert_prob=0.5, bc_states=600)
    for method in ("ppo_bc", "dqn_bc"):
        assert shared_pretraining(recipe, method) == {**expected, "bc_batch_size": 64 * 3}
    for method in ("ppo", "dqn", "maddpg", "astar"):
        assert shared_pretraining(recipe, method) is None
    # a config whose MADDPG family is not pretrained: the registry's budget (the recipe's), MATD3's
    # defaults for the rest; method_kwargs on top
    plain = load_config(
        overrides=["env.n_agents=4", "benchmark.method_kwargs={ppo_bc: {bc_pretrain_steps: 7}}"]
    )
    assert shared_pretraining(plain, "ppo_bc") == dict(
        bc_pretrain_steps=7, bc_source="guide", warmup_expert_prob=0.8, bc_states=2000, bc_batch_size=4096
    )
    assert get_method("ppo_bc").pretrained and not get_method("ppo").pretrained
    assert "BC-pretrained" in get_method("dqn_bc").label and "pretrained" not in get_method("dqn").label


@pytest.mark.parametrize(
    ("method_kwargs", "message"),
    [
        (
            "{ppo: {bc_pretrain_steps: 10}}",
            r"\['bc_pretrain_steps'\] pretrain a learner.*the pretrained one is \['ppo_bc'\]",
        ),
        ("{dqn_bc: {bc_coef: 0.5}}", r"\['bc_coef'\] guide the MADDPG family's RL updates"),
    ],
)
def test_benchmark_refuses_pretraining_options_it_cannot_honour(method_kwargs, message, tmp_path):
    config = load_config(
        overrides=[f"benchmark.method_kwargs={method_kwargs}", "benchmark.methods=[astar, ppo, dqn_bc]"]
    )
    with pytest.raises(ValueError, match=message):
        run_benchmark(config, tmp_path)  # before anything is trained
    assert not (tmp_path / "astar").exists()


def test_only_shared_learners_are_pretrained():
    with pytest.raises(ValueError, match="only a shared learner is pretrained"):
        Method("x", "learned", algorithm="sb3_mapf.maddpg:MADDPG", pretrained=True)


def test_benchmark_pretrains_and_labels(tmp_path):
    config = load_config(
        overrides=[
            "env.n_agents=2",
            "env.max_steps=20",
            "algo.learning_starts=600",
            "algo.batch_size=16",
            "algo.actor_net=[64, 64]",
            "train.total_timesteps=256",
            "train.n_envs=2",
            "train.loggers=[csv]",
            "eval.maps=[env1]",
            "eval.agents=[2]",
            "eval.episodes=2",
            "benchmark.methods=[ppo, ppo_bc]",
            "benchmark.seeds=[0]",
            "benchmark.method_kwargs={ppo: {n_steps: 64, batch_size: 64}, "
            "ppo_bc: {n_steps: 64, batch_size: 64, learning_rate: 0.001, bc_pretrain_steps: 150}}",
        ]
    )
    cfg = method_config(config, "ppo_bc", 0)
    venv = make_vec_env("mapf_v0", n_envs=2, seed=0, **cfg.env.env_kwargs())
    taught = build_shared_learner(cfg, venv, "ppo_bc")
    plain = build_shared_learner(method_config(config, "ppo", 0), venv, "ppo")
    held = collect_labeled_states(
        make_vec_env("mapf_v0", n_envs=2, seed=9, **cfg.env.env_kwargs()), 200, "guide"
    )
    assert greedy_agreement(taught, held) > greedy_agreement(plain, held) + 0.3
    report = run_benchmark(config, tmp_path)
    assert (
        "| PPO, shared, BC-pretrained |" in report.markdown
        and "| PPO, shared (SuperSuit) |" in report.markdown
    )
    assert (
        "- PPO, shared, BC-pretrained: before learning, 150 gradient steps of behaviour cloning on guide "
        "labels, batches of 32 agent-states, from 600 agent-steps of rollouts 80 % label-driven"
        in report.markdown
    )
    assert set(METHODS["ppo_bc"].algo_kwargs) >= {"bc_pretrain_steps", "warmup_expert_prob"}


def test_a_pretrained_learner_is_its_base_learner_plus_pretraining():
    """ppo_bc / dqn_bc take the benchmark's arguments of ppo / dqn: they differ in the pretraining only."""
    assert (unpretrained_method("ppo_bc"), unpretrained_method("dqn_bc")) == ("ppo", "dqn")
    assert unpretrained_method("ppo") is None and unpretrained_method("maddpg") is None
    config = load_config(
        overrides=[
            "env.n_agents=2",
            "algo.learning_starts=60",
            "algo.batch_size=8",
            "benchmark.method_kwargs={dqn: {learning_rate: 0.0005, target_update_interval: 2000}, "
            "dqn_bc: {target_update_interval: 300, bc_pretrain_steps: 2}}",
        ]
    )
    venv = make_vec_env("mapf_v0", n_envs=1, seed=0, **config.env.env_kwargs())
    plain = build_shared_learner(method_config(config, "dqn", 0), venv, "dqn")
    taught = build_shared_learner(method_config(config, "dqn_bc", 0), venv, "dqn_bc")
    assert (plain.learning_rate, plain.target_update_interval) == (0.0005, 2000)
    assert (taught.learning_rate, taught.target_update_interval) == (0.0005, 300)  # its own on top
    assert taught.learning_starts == plain.learning_starts == 60


def test_pretraining_is_reproducible(held_out):
    """Same seed, same rollouts, same batches: the same network."""
    first, second = _model("dqn", seed=4), _model("dqn", seed=4)
    a, b = (bc_pretrain(m, 20, "guide", **PRETRAIN).losses for m in (first, second))
    assert a == b
    for p, q in zip(first.q_net.parameters(), second.q_net.parameters(), strict=True):
        th.testing.assert_close(p, q, rtol=0, atol=0)
