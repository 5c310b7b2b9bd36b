"""Config validation: unknown keys, wrong types, out-of-range values, overrides, round trip."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from sb3_mapf.config import (
    ConfigError,
    ExperimentConfig,
    apply_overrides,
    load_config,
    parse_override,
    save_config,
)

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def _write(tmp_path, data):
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_defaults_are_valid():
    cfg = load_config()
    assert cfg.algo.name == "maddpg" and cfg.env.reward.k1 == 10.0 and cfg.env.reward.s2 == -0.2


@pytest.mark.parametrize("name", ["paper.yaml", "quickstart.yaml", "benchmark.yaml"])
def test_shipped_configs_load(name):
    cfg = load_config(CONFIGS / name)
    assert isinstance(cfg, ExperimentConfig)


def test_paper_config_matches_paper():
    cfg = load_config(CONFIGS / "paper.yaml")
    assert (cfg.algo.gamma, cfg.algo.tau, cfg.algo.batch_size) == (0.95, 0.01, 1024)
    assert cfg.algo.critic_net == [512] * 4  # five linear layers: 4 hidden + output
    assert cfg.algo.action_scheme == "gaussian_argmax"
    assert [s.map_name for s in cfg.curriculum.stages] == ["env1", "env2", "env3", "env4", "env5"]
    assert [s.episodes for s in cfg.curriculum.stages] == [1000] * 5
    assert cfg.env.reward.model_dump() == {
        "k1": 10.0,
        "k2": 0.2,
        "k3": 0.2,
        "k4": 0.4,
        "k5": 0.8,
        "s1": 5.0,
        "s2": -0.2,
    }


def test_unknown_key_names_key_and_allowed(tmp_path):
    path = _write(tmp_path, {"env": {"n_agent": 3}})
    with pytest.raises(ConfigError) as err:
        load_config(path)
    msg = str(err.value)
    assert "env.n_agent: unknown key 'n_agent'" in msg
    assert "allowed keys: n_agents, map_name, max_steps" in msg
    assert str(path) in msg


def test_unknown_section_and_nested_unknown_key():
    with pytest.raises(
        ConfigError, match=r"algorithm: unknown key 'algorithm'; allowed keys: name, env, algo"
    ):
        load_config(overrides=["algorithm.name=maddpg"])
    stage = "curriculum.stages=[{map_name: env1, episodes: 5, radius: 3}]"
    with pytest.raises(
        ConfigError, match=r"curriculum\.stages\.0\.radius: unknown key 'radius'; allowed keys: map_name"
    ):
        load_config(overrides=[stage])


def test_wrong_type_names_value():
    with pytest.raises(ConfigError, match=r"train\.n_envs = 'four': Input should be a valid integer"):
        load_config(overrides=["train.n_envs=four"])


def test_out_of_range_and_bad_choice():
    with pytest.raises(ConfigError) as err:
        load_config(overrides=["algo.gamma=1.5", "algo.name=ppo", "env.start_target_range=[6, 2]"])
    msg = str(err.value)
    assert "algo.gamma = 1.5: Input should be less than or equal to 1" in msg
    assert "algo.name = 'ppo': Input should be 'maddpg' or 'matd3'" in msg
    assert "env.start_target_range = [6, 2]: Value error, must be [lo, hi] with 0 <= lo <= hi" in msg
    with pytest.raises(
        ConfigError, match=r"benchmark\.methods\.1 = 'sac': Input should be 'astar', 'yield', 'random'"
    ):
        load_config(overrides=["benchmark.methods=[ppo, sac]"])
    with pytest.raises(ConfigError, match="must end in .png or .gif, got 'x.jpg'"):
        load_config(overrides=["render.out=x.jpg"])


def test_curriculum_enabled_needs_stages():
    with pytest.raises(ConfigError, match="curriculum.enabled is true but curriculum.stages is empty"):
        load_config(overrides=["curriculum.enabled=true"])


def test_overrides_are_yaml_typed():
    cfg = load_config(
        overrides=[
            "train.total_timesteps=2000",
            "env.start_target_range=[1, 4.5]",
            "algo.critic_net=[64, 64]",
            "train.progress_bar=true",
            "name=my run",
            "algo.kwargs={policy_delay: 3}",
        ]
    )
    assert cfg.train.total_timesteps == 2000
    assert cfg.env.start_target_range == (1.0, 4.5)
    assert cfg.algo.critic_net == [64, 64]
    assert cfg.train.progress_bar is True
    assert cfg.name == "my run"
    assert cfg.algo.kwargs == {"policy_delay": 3}


def test_override_into_list_and_errors():
    data = {"curriculum": {"stages": [{"map_name": "env1", "episodes": 5}]}}
    out = apply_overrides(data, ["curriculum.stages.0.episodes=7", "curriculum.stages.-1.map_name=env2"])
    assert out["curriculum"]["stages"][0] == {"map_name": "env2", "episodes": 7}
    assert data["curriculum"]["stages"][0]["episodes"] == 5  # input not mutated
    with pytest.raises(ConfigError, match="index 3 out of range for a list of 1"):
        apply_overrides(data, ["curriculum.stages.3.episodes=1"])
    with pytest.raises(ConfigError, match="indexes a list; use an integer index"):
        apply_overrides(data, ["curriculum.stages.first.episodes=1"])
    with pytest.raises(ConfigError, match="must look like dotted.key=value"):
        parse_override("train.seed")
    with pytest.raises(ConfigError, match="is a value, not a section"):
        apply_overrides({"train": {"seed": 1}}, ["train.seed.x=2"])
    assert parse_override("a.b= [1, 2]") == (["a", "b"], [1, 2])


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("env: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must be a mapping of sections, not list"):
        load_config(bad)


def test_save_load_round_trip(tmp_path):
    cfg = load_config(CONFIGS / "paper.yaml", overrides=["train.seed=7"])
    save_config(cfg, tmp_path / "resolved.yaml")
    assert load_config(tmp_path / "resolved.yaml") == cfg


def test_assignment_is_validated():
    cfg = load_config()
    with pytest.raises(ValueError, match="greater than or equal to 1"):
        cfg.train.n_envs = 0


def test_success_discount_reaches_the_env_and_null_turns_it_off():
    from sb3_mapf.envs import mapf_v0

    default = load_config().env.env_kwargs()
    assert default["success_discount"] == 0.95
    off = load_config(overrides=["env.success_discount=null"]).env.env_kwargs()
    assert off["success_discount"] is None
    assert mapf_v0.parallel_env(**off).success_discount is None
    with pytest.raises(ConfigError, match="success_discount"):
        load_config(overrides=["env.success_discount=1.0"])
