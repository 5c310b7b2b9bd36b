"""Curriculum: the schedule by episode count, and map switches in real training, also with num_cpus=2."""

from __future__ import annotations

import pytest
from stable_baselines3 import DQN
from stable_baselines3.common.logger import configure

from sb3_mapf import make_vec_env
from sb3_mapf.config import CurriculumConfig, CurriculumStage
from sb3_mapf.training.curriculum import CurriculumCallback, CurriculumSchedule, CurriculumSetting


def _stages():
    return [
        CurriculumStage(map_name="env1", episodes=10, range_begin=(1, 2), range_end=(2, 6)),
        CurriculumStage(map_name="env2", episodes=5),
        CurriculumStage(map_name="env3", episodes=4, range_begin=(3, 7)),
    ]


def test_schedule_boundaries_and_growth():
    s = CurriculumSchedule(_stages(), growth_steps=2)
    assert s.total_episodes == 19
    # stage 0: range grows (1,2) -> (2,6) in 2 increments, at 5 of its 10 episodes
    assert s.setting(0) == CurriculumSetting(0, "env1", (1.0, 2.0))
    assert s.setting(4) == CurriculumSetting(0, "env1", (1.0, 2.0))
    assert s.setting(5) == CurriculumSetting(0, "env1", (1.5, 4.0))
    assert s.setting(9) == CurriculumSetting(0, "env1", (1.5, 4.0))
    assert s.setting(10) == CurriculumSetting(1, "env2", None)  # no range: the env keeps its own
    assert s.setting(14) == CurriculumSetting(1, "env2", None)
    assert s.setting(15) == CurriculumSetting(2, "env3", (3.0, 7.0))  # fixed range: begin only
    assert s.setting(10_000) == CurriculumSetting(2, "env3", (3.0, 7.0))  # stays on the last stage
    with pytest.raises(ValueError, match="episodes must be >= 0, got -1"):
        s.setting(-1)
    with pytest.raises(ValueError, match="at least one stage"):
        CurriculumSchedule([])


def test_paper_schedule_switches_every_1000_episodes():
    stages = [CurriculumStage(map_name=f"env{k}", episodes=1000) for k in range(1, 6)]
    s = CurriculumSchedule(stages)
    assert [s.setting(e).map_name for e in (0, 999, 1000, 1999, 2000, 3000, 4000, 4999, 5000)] == [
        "env1",
        "env1",
        "env2",
        "env2",
        "env3",
        "env4",
        "env5",
        "env5",
        "env5",
    ]


def test_state_round_trip():
    cb = CurriculumCallback(CurriculumConfig(enabled=True, stages=_stages()))
    cb.episodes = 12
    state = cb.state_dict()
    other = CurriculumCallback(CurriculumConfig(enabled=True, stages=_stages()))
    other.load_state_dict(state)
    assert other.episodes == 12 and other.schedule.setting(other.episodes).map_name == "env2"


@pytest.mark.slow
@pytest.mark.parametrize("num_cpus", [0, 2])
def test_training_switches_maps_at_episode_counts(num_cpus, tmp_path):
    # 2 copies x 2 agents, 5-step episodes: every 5 vec steps both copies finish -> 2 episodes.
    max_steps, n_envs = 5, 2
    venv = make_vec_env(
        "mapf_v0", n_envs=n_envs, seed=0, num_cpus=num_cpus, n_agents=2, map_name="env1", max_steps=max_steps
    )
    stages = [
        CurriculumStage(map_name="env1", episodes=4, range_begin=(1, 3)),
        CurriculumStage(map_name="env2", episodes=6, range_begin=(2, 5)),
        CurriculumStage(map_name="env3", episodes=4),
    ]
    cb = CurriculumCallback(CurriculumConfig(enabled=True, stages=stages))
    try:
        # DQN is only the driver here (no gradient step before learning_starts); 40 vec steps
        model = DQN("MlpPolicy", venv, learning_starts=10**9, buffer_size=1000, seed=0, device="cpu")
        model.set_logger(configure(str(tmp_path), ["csv"]))
        model.learn(40 * venv.num_envs, callback=cb)
        # random actions never bring both agents home within 5 steps here: every episode lasts 5 steps,
        # so both copies finish together every 5 vec steps -> 16 episodes, counted 2 at a time
        assert cb.episodes == 40 // max_steps * n_envs
        assert [(e, s.map_name) for e, s in cb.history] == [(0, "env1"), (4, "env2"), (10, "env3")]
        # the envs really run the new map: the copies report it after their next reset
        names = {gm.name for gm in venv.get_attr("grid_map")}
        assert names == {"env3"}
        assert set(venv.get_attr("start_target_range")) == {(2.0, 5.0)}  # stage 3 keeps stage 2's range
    finally:
        venv.close()


def test_stop_at_end_ends_learn_after_the_last_stage(tmp_path):
    # 1 copy x 2 agents, 5-step episodes of random actions (no agent gets home that fast): one episode
    # ends every 5 vec steps, so the 3 episodes of the schedule end at vec step 15 of the 100 allowed.
    venv = make_vec_env("mapf_v0", n_envs=1, seed=0, n_agents=2, map_name="env1", max_steps=5)
    stages = [CurriculumStage(map_name="env1", episodes=2), CurriculumStage(map_name="env2", episodes=1)]
    cb = CurriculumCallback(CurriculumConfig(enabled=True, stages=stages, stop_at_end=True))
    assert cb.stop_at_end
    try:
        model = DQN("MlpPolicy", venv, learning_starts=10**9, buffer_size=1000, seed=0, device="cpu")
        model.set_logger(configure(str(tmp_path), ["csv"]))
        model.learn(100 * venv.num_envs, callback=cb)
        assert cb.episodes == 3
        assert model.num_timesteps == 15 * venv.num_envs
    finally:
        venv.close()
    # off by default: the schedule then stays on its last stage until total_timesteps
    assert not CurriculumCallback(CurriculumConfig(enabled=True, stages=stages)).stop_at_end
