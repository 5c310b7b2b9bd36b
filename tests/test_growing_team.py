"""Growing-team curriculum: config checks, the schedule's team per stage (by hand), the callback ending
learn() at the boundary, moving a model to another team, and whole runs 2 -> 3 agents: they finish,
the saved model acts with 3 agents, and a run interrupted after (or before) the change resumes to the
same parameters, buffer and log as an uninterrupted one."""

from __future__ import annotations

import csv
import json
import re
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
import torch as th
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3 import DQN
from stable_baselines3.common.logger import configure
from test_checkpoints import SignalAt, _params

from sb3_mapf import MADDPG, make_vec_env
from sb3_mapf.config import ConfigError, CurriculumStage, load_config
from sb3_mapf.training.checkpoints import TrainingInterrupted, latest_checkpoint, list_checkpoints
from sb3_mapf.training.curriculum import CurriculumCallback, CurriculumSchedule, CurriculumSetting
from sb3_mapf.training.resume_config import check_resume_config
from sb3_mapf.training.team_change import change_team
from sb3_mapf.training.train import train

ROOT = Path(__file__).resolve().parents[1]
QUICKSTART = ROOT / "configs" / "quickstart.yaml"
TWO_TO_THREE = "curriculum.stages=[{map_name: env1, episodes: 4}, {map_name: env2, episodes: 4, n_agents: 3}]"
# 2 copies, 10-step episodes: stage 0 (2 agents, 4 slots) ends when both copies finished twice, at
# vec step 20 = 80 agent-steps; stage 1 (3 agents, 6 slots) another 20 vec steps = 120: 200 in all.
# (random actions bring no team home within 10 steps from the env's default range; the counts below
# are checked, so a change there fails loudly)
GROW = [
    "algo.policy=KNearestPolicy",
    "algo.learning_starts=40",
    "algo.batch_size=16",
    "algo.buffer_size=2000",
    "algo.actor_net=[16]",
    "algo.critic_net=[16]",
    "algo.train_freq=1",
    "algo.kwargs.bc_pretrain_steps=5",
    "algo.device=cpu",
    "env.max_steps=10",
    "env.n_agents=2",
    "train.n_envs=2",
    "train.total_timesteps=100000",  # only an upper bound: the curriculum ends the run
    "train.checkpoint_freq=0",
    "train.log_interval=1",
    "train.progress_bar=false",
    "train.verbose=0",
    "train.loggers=[csv]",
    "curriculum.stop_at_end=true",
    TWO_TO_THREE,
    "eval.enabled=false",
    "render.enabled=false",
]
STAGE0_STEPS, TOTAL_STEPS = 80, 200


def _grow(*extra: str):
    return load_config(QUICKSTART, [*GROW, *extra])


# --------------------------------------------------------------------------- config


def test_stage_team_size_must_be_a_positive_integer():
    for bad, why in [
        ("0", "greater than or equal to 1"),
        ("2.5", "a valid integer"),
        ("2.0", "a valid integer"),
    ]:
        stages = f"curriculum.stages=[{{map_name: env1, episodes: 2, n_agents: {bad}}}]"
        with pytest.raises(ConfigError) as info:
            load_config(QUICKSTART, ["algo.policy=KNearestPolicy", stages])
        assert f"curriculum.stages.0.n_agents = {bad}: Input should be {why}" in str(info.value)
    with pytest.raises(
        ConfigError, match="curriculum.stages.0.n_agents = '8': Input should be a valid integer"
    ):
        load_config(QUICKSTART, ["curriculum.stages=[{map_name: env1, episodes: 2, n_agents: '8'}]"])


def test_full_stack_critic_refuses_a_team_change_when_the_config_loads():
    with pytest.raises(ConfigError) as info:
        load_config(QUICKSTART, ["algo.policy=MlpPolicy", "env.n_agents=2", TWO_TO_THREE])
    text = str(info.value)
    assert "change the team size (2 -> 3 agents per env copy)" in text
    assert "algo.policy 'MlpPolicy'" in text and "fits any N: IndependentPolicy, KNearestPolicy" in text
    # the same stages are fine for critics whose weights fit any N, and for one team size
    for policy in ("KNearestPolicy", "IndependentPolicy"):
        assert load_config(
            QUICKSTART, [f"algo.policy={policy}", "env.n_agents=2", TWO_TO_THREE]
        ).team_sizes() == [
            2,
            3,
        ]
    same = load_config(QUICKSTART, ["algo.policy=MlpPolicy", "env.n_agents=3", TWO_TO_THREE])
    assert same.team_sizes() == [3, 3]
    # a disabled curriculum changes nothing
    off = load_config(
        QUICKSTART, ["algo.policy=MlpPolicy", "env.n_agents=2", TWO_TO_THREE, "curriculum.enabled=false"]
    )
    assert off.team_sizes() == [2]


def test_the_shipped_config_and_the_docs_example_grow_the_team(tmp_path):
    assert load_config(ROOT / "configs" / "movingai-grow.yaml").team_sizes() == [8, 8, 16, 16, 32, 32]
    section = (ROOT / "docs" / "TRAINING.md").read_text().split("### Growing teams", 1)[1]
    example = tmp_path / "example.yaml"
    example.write_text(re.search(r"```yaml\n(.*?)```", section, re.S).group(1))
    assert load_config(example).team_sizes() == [8, 16, 32]
    with pytest.raises(ConfigError, match="8 -> 16 -> 32 agents per env copy"):
        load_config(example, ["algo.policy=MlpPolicy"])


def test_a_resume_cannot_change_a_stage_team():
    saved = _grow()
    changed = _grow("curriculum.stages.1.n_agents=4")
    with pytest.raises(ConfigError, match=r"cannot change curriculum\.stages\.1\.n_agents when resuming"):
        check_resume_config(saved, changed)


# --------------------------------------------------------------------------- schedule


def test_schedule_gives_each_stage_its_team():
    stages = [
        CurriculumStage(map_name="env1", episodes=5),
        CurriculumStage(map_name="env2", episodes=3, n_agents=4, range_begin=(1, 3)),
        CurriculumStage(map_name="env3", episodes=2),
    ]
    s = CurriculumSchedule(stages, growth_steps=1, n_agents=2)
    assert [s.setting(e).n_agents for e in (0, 4, 5, 7, 8, 9, 10, 1000)] == [2, 2, 4, 4, 2, 2, 2, 2]
    assert s.setting(5) == CurriculumSetting(1, "env2", (1.0, 3.0), 4)
    # without a default the stages that give no size leave the team as it is
    bare = CurriculumSchedule(stages, growth_steps=1)
    assert [bare.setting(e).n_agents for e in (0, 4, 5, 7, 8)] == [None, None, 4, 4, None]
    with pytest.raises(ValueError, match="n_agents must be a positive integer or None, got 0"):
        CurriculumSchedule(stages, n_agents=0)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.tuples(st.integers(1, 6), st.none() | st.integers(1, 9)), min_size=1, max_size=5),
    st.none() | st.integers(1, 9),
)
def test_each_episode_plays_the_team_of_its_stage(stages, default):
    schedule = CurriculumSchedule(
        [CurriculumStage(map_name="env1", episodes=e, n_agents=n) for e, n in stages], n_agents=default
    )
    # walk the episodes one by one: episode e belongs to the stage whose span holds it (the last one after)
    played = []
    for e, n in stages:
        played += [n if n is not None else default] * e
    last = stages[-1][1] if stages[-1][1] is not None else default
    for episodes in range(len(played) + 3):
        want = played[episodes] if episodes < len(played) else last
        assert schedule.setting(episodes).n_agents == want


def test_callback_ends_learn_at_the_step_that_reaches_another_team(tmp_path):
    # 1 copy x 2 agents, 5-step episodes of random actions (no team home that fast, see
    # test_curriculum): the 2 episodes of stage 0 end at vec step 10, where stage 1 wants 3 agents
    venv = make_vec_env("mapf_v0", n_envs=1, seed=0, n_agents=2, map_name="env1", max_steps=5)
    stages = [
        CurriculumStage(map_name="env1", episodes=2),
        CurriculumStage(map_name="env2", episodes=1, n_agents=3),
    ]
    cb = CurriculumCallback(CurriculumSchedule(stages, n_agents=2))
    try:
        model = DQN("MlpPolicy", venv, learning_starts=10**9, buffer_size=1000, seed=0, device="cpu")
        model.set_logger(configure(str(tmp_path), ["csv"]))
        model.learn(100 * venv.num_envs, callback=cb)
        assert cb.team_change and cb.episodes == 2
        assert model.num_timesteps == 10 * venv.num_envs
        assert cb.state_dict() == {"episodes": 2, "n_agents": 2}
        assert model.logger.name_to_value["curriculum/n_agents"] == 2  # recorded every step until the stop
        assert [(e, s.map_name) for e, s in cb.history] == [(0, "env1")]  # env2 never sent to this env
        # learning on with the old team is refused at the start, naming both sizes
        with pytest.raises(ValueError, match="stage 1 plays 3 agents per env copy, the training env has 2"):
            model.learn(10, callback=cb, reset_num_timesteps=False)
    finally:
        venv.close()


# --------------------------------------------------------------------------- moving a model


def _model(policy: str, n_agents: int) -> MADDPG:
    venv = make_vec_env("mapf_v0", n_envs=2, seed=0, n_agents=n_agents, map_name="env1", max_steps=10)
    model = MADDPG(
        policy,
        venv,
        batch_size=8,
        learning_starts=20,
        buffer_size=300,
        policy_kwargs=dict(net_arch=dict(pi=[8], qf=[8])),
        seed=0,
        device="cpu",
    )
    model.learn(60)
    return model


@pytest.mark.parametrize("policy", ["KNearestPolicy", "IndependentPolicy"])
def test_change_team_keeps_weights_and_gives_an_empty_buffer_for_the_new_team(policy):
    model = _model(policy, 2)
    before = _params(model)
    adam = {k: v.clone() for k, v in model.critic.optimizer.state_dict()["state"][0].items()}
    assert model.replay_buffer.pos > 0
    new = make_vec_env("mapf_v0", n_envs=2, seed=1, n_agents=3, map_name="env1", max_steps=10)
    try:
        change_team(model, new)
        assert (
            model.n_agents
            == model.policy.n_agents
            == model.critic.n_agents
            == model.critic_target.n_agents
            == 3
        )
        assert model.critic.rotation.shape == (3, 3)
        assert model.n_envs == 6 and model.get_env() is new
        buffer = model.replay_buffer
        assert (buffer.n_agents, buffer.n_copies, buffer.pos, buffer.full) == (3, 2, 0, False)
        after = _params(model)
        assert all(th.equal(before[k], after[k]) for k in before)
        for key, value in model.critic.optimizer.state_dict()["state"][0].items():
            assert th.equal(value, adam[key]), key
        model.learn(60, reset_num_timesteps=False)  # 10 vec steps of 6 slots, updates on 3-agent rows
        assert model.num_timesteps == 120 and model.replay_buffer.pos == 10
        assert model.replay_buffer.sample(4).observations.shape[1] == 3
    finally:
        model.get_env().close()


def test_change_team_refuses_the_full_stack_critic():
    model = _model("MlpPolicy", 2)
    new = make_vec_env("mapf_v0", n_envs=2, seed=1, n_agents=3, map_name="env1", max_steps=10)
    try:
        with pytest.raises(ValueError, match=r"MATD3Policy \(CentralCritic\) cannot train with 3 agents"):
            change_team(model, new)
        assert model.n_agents == 2 and model.replay_buffer.n_agents == 2  # nothing was changed
    finally:
        new.close()
        model.get_env().close()


def test_a_learner_outside_the_maddpg_family_is_refused_before_training(tmp_path):
    # the benchmark trains PPO/DQN from the same config through train(build=...): they cannot change N
    def build_dqn(config, venv):
        return DQN("MlpPolicy", venv, learning_starts=10**9, buffer_size=1000, seed=0, device="cpu")

    with pytest.raises(ValueError, match="a DQN model cannot change its team size during training"):
        train(_grow(), tmp_path / "run", build=build_dqn)
    assert not (tmp_path / "run" / "progress.csv").exists()  # refused before any step


# --------------------------------------------------------------------------- whole runs


def _logged(run: Path) -> list[tuple[int, str]]:
    with (run / "progress.csv").open() as fh:
        return [(int(float(r["time/total_timesteps"])), r["curriculum/n_agents"]) for r in csv.DictReader(fh)]


def test_two_to_three_agents_trains_to_the_end_and_the_model_acts_with_three(tmp_path):
    run = tmp_path / "run"
    model = train(_grow(), run)
    assert model.num_timesteps == TOTAL_STEPS
    assert model.n_agents == 3 and model.replay_buffer.n_agents == 3
    # 20 vec steps of 6 slots in stage 1, minus the stopping one, which SB3 does not store
    assert model.replay_buffer.pos == 19
    info = json.loads((run / "train_info.json").read_text())
    assert info["curriculum"] == {"episodes": 8, "n_agents": 3}
    logged = [(t, n) for t, n in _logged(run) if n]
    assert logged[0] == (40, "2") and logged[-1] == (TOTAL_STEPS - 60, "3")
    assert {n for t, n in logged if t <= STAGE0_STEPS} == {"2"} and {
        n for t, n in logged if t > STAGE0_STEPS
    } == {"3"}

    venv = make_vec_env("mapf_v0", n_envs=1, seed=5, n_agents=3, map_name="env2", max_steps=10)
    try:
        loaded = MADDPG.load(run / "model.zip", env=venv, device="cpu")  # refused for another N
        assert loaded.n_agents == 3
        obs = venv.reset()
        actions, _ = loaded.predict(obs, deterministic=True)
        assert actions.shape == (3,) and set(actions.tolist()) <= set(range(9))
        np.testing.assert_array_equal(actions, model.predict(obs, deterministic=True)[0])  # the saved actor
    finally:
        venv.close()
    two = make_vec_env("mapf_v0", n_envs=1, seed=5, n_agents=2, map_name="env2", max_steps=10)
    try:
        with pytest.raises(ValueError, match="trained with 3 agents per env copy, the env has 2"):
            MADDPG.load(run / "model.zip", env=two, device="cpu")
    finally:
        two.close()


@pytest.mark.parametrize(("total", "n_agents"), [(STAGE0_STEPS, 2), (STAGE0_STEPS + 10 * 6, 3)])
def test_total_timesteps_counts_agent_steps_over_the_stages(tmp_path, total, n_agents):
    # the budget ends exactly at the change (no 3-agent env is built) or 10 vec steps of 6 slots into stage 1
    model = train(_grow(f"train.total_timesteps={total}"), tmp_path / "run")
    assert model.num_timesteps == total and model.n_agents == n_agents
    assert (
        json.loads((tmp_path / "run" / "train_info.json").read_text())["curriculum"]["n_agents"] == n_agents
    )


def _same_run(a: MADDPG, b: MADDPG, run_a: Path, run_b: Path) -> None:
    assert a.num_timesteps == b.num_timesteps == TOTAL_STEPS and a._n_updates == b._n_updates
    assert a.n_agents == b.n_agents == 3
    pa, pb = _params(a), _params(b)
    assert pa.keys() == pb.keys() and all(th.equal(pa[k], pb[k]) for k in pa)
    assert a.replay_buffer.pos == b.replay_buffer.pos
    for x, y in zip(a.replay_buffer.observations, b.replay_buffer.observations, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.replay_buffer.actions, b.replay_buffer.actions)
    assert _logged(run_a) == _logged(run_b)


def test_run_interrupted_after_or_before_the_team_change_resumes_exactly(tmp_path):
    config = _grow("train.checkpoint_freq=30")
    straight = train(config, tmp_path / "straight")

    # interrupted after the change: the checkpoint holds the 3-agent env and buffer, the resume builds it
    after = tmp_path / "after"
    with pytest.raises(TrainingInterrupted) as info:
        train(config, after, callbacks=[SignalAt(110, signal.SIGTERM)])
    checkpoint = latest_checkpoint(after / "checkpoints", verbose=0)
    assert checkpoint.num_timesteps == info.value.checkpoint.num_timesteps > STAGE0_STEPS
    assert checkpoint.load_state()["callbacks"]["curriculum"]["n_agents"] == 3
    _same_run(straight, train(config, after, resume=True), tmp_path / "straight", after)

    # interrupted before it: the resumed run makes the change itself, the same way
    before = tmp_path / "before"
    with pytest.raises(TrainingInterrupted) as info:
        train(config, before, callbacks=[SignalAt(45, signal.SIGTERM)])
    assert info.value.checkpoint.num_timesteps < STAGE0_STEPS
    _same_run(straight, train(config, before, resume=True), tmp_path / "straight", before)


def test_checkpoint_written_at_the_boundary_resumes_onto_the_new_team(tmp_path):
    # checkpoint_freq 80: the last checkpoint of stage 0 is written when its learn() ends at step 80,
    # before train() builds the 3-agent env; resuming from it builds the 2-agent env it holds, then
    # changes the team as the uninterrupted run did
    config = _grow("train.checkpoint_freq=80")
    straight = train(config, tmp_path / "straight")
    run = tmp_path / "run"
    with pytest.raises(TrainingInterrupted):
        train(config, run, callbacks=[SignalAt(100, signal.SIGTERM)])
    for step, path in list_checkpoints(run / "checkpoints"):
        if step > STAGE0_STEPS:
            shutil.rmtree(path)
    checkpoint = latest_checkpoint(run / "checkpoints", verbose=0)
    assert checkpoint.num_timesteps == STAGE0_STEPS
    assert checkpoint.load_state()["callbacks"]["curriculum"] == {"episodes": 4, "n_agents": 2}
    _same_run(straight, train(config, run, resume=True), tmp_path / "straight", run)


def test_team_change_and_resume_with_worker_processes(tmp_path):
    # num_cpus=2: the copies live in SuperSuit worker processes, closed and started again at the change
    config = _grow("train.num_cpus=2", "train.checkpoint_freq=30")
    straight = train(config, tmp_path / "straight")
    run = tmp_path / "run"
    with pytest.raises(TrainingInterrupted):
        train(config, run, callbacks=[SignalAt(110, signal.SIGTERM)])
    _same_run(straight, train(config, run, resume=True), tmp_path / "straight", run)


def test_a_last_stage_played_out_in_the_step_that_reaches_it_needs_no_new_team(tmp_path):
    # 2 copies end their 5-step episodes together: the step that reaches stage 1 also plays its only
    # episode, so with stop_at_end the run is over and no 3-agent env is asked for
    venv = make_vec_env("mapf_v0", n_envs=2, seed=0, n_agents=2, map_name="env1", max_steps=5)
    stages = [
        CurriculumStage(map_name="env1", episodes=1),
        CurriculumStage(map_name="env2", episodes=1, n_agents=3),
    ]
    cb = CurriculumCallback(CurriculumSchedule(stages, n_agents=2), stop_at_end=True)
    try:
        model = DQN("MlpPolicy", venv, learning_starts=10**9, buffer_size=1000, seed=0, device="cpu")
        model.set_logger(configure(str(tmp_path), ["csv"]))
        model.learn(100 * venv.num_envs, callback=cb)
        assert cb.episodes == 2 and not cb.team_change
        assert model.num_timesteps == 5 * venv.num_envs
    finally:
        venv.close()
