"""The method registry: every name resolves, a new method is one entry, bad names are clear errors."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import pytest
import yaml
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_mapf import MADDPG, MATD3, methods
from sb3_mapf.benchmark.runner import method_config, run_benchmark, train_method
from sb3_mapf.benchmark.scripted import ExpertPolicy, RandomPolicy
from sb3_mapf.cli import build_parser, main
from sb3_mapf.config import ConfigError, RewardConfig, load_config
from sb3_mapf.envs.rewards import RewardWeights
from sb3_mapf.methods import METHODS, Method, algorithm_class, get_method
from sb3_mapf.tuning import PAPER_REWARD_WEIGHTS

REPO = Path(__file__).resolve().parents[1]
CONFIGS = sorted((REPO / "configs").rglob("*.yaml"))
QUICKSTART = REPO / "configs" / "quickstart.yaml"


def _subparser(name: str):
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return sub.choices[name]


def _model_help(command: str) -> str:
    return next(a for a in _subparser(command)._actions if a.dest == "model").help


@pytest.fixture
def fake_methods(monkeypatch):
    """Two methods that exist only in the test: a learned one and a scripted one (a callable factory)."""
    monkeypatch.setitem(
        METHODS,
        "fake_td3",
        Method("fake TD3", "learned", algorithm="sb3_mapf.maddpg:MATD3", policy="MlpPolicy"),
    )
    monkeypatch.setitem(
        METHODS, "fake_random", Method("fake random (scripted)", "scripted", factory=RandomPolicy)
    )


def test_every_registered_method_resolves():

    assert list(METHODS) == [
        "astar",
        "yield",
        "random",
        "local-astar",
        "ppo",
        "dqn",
        "ppo_bc",
        "dqn_bc",
        "ddpg",
        "td3",
        "maddpg",
        "maddpg_argmax",
        "maddpg_gumbel",
        "matd3",
        "pibt",
        "lacam",
        "orca",
        "cs-pibt",
    ]
    for name, method in METHODS.items():
        if method.needs_training:
            cls = method.algorithm_class()
            assert issubclass(cls, BaseAlgorithm), name
            # None: the config's algo.policy (the methods named after an algorithm)
            assert method.policy is None or method.policy in cls.policy_aliases, (name, method.policy)
            assert algorithm_class(name) is cls
        else:
            policy = method.make_policy(3)
            assert callable(policy) and callable(policy.reset), name
    assert (
        isinstance(get_method("yield").make_policy(), ExpertPolicy)
        and get_method("yield").make_policy().guide == "yield"
    )
    assert get_method("random").make_policy(7).seed == 7
    assert algorithm_class("maddpg") is MADDPG and algorithm_class("ddpg") is MADDPG
    assert algorithm_class("matd3") is MATD3 and algorithm_class("td3") is MATD3
    assert algorithm_class("ppo").__name__ == "PPO"


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_method_named_in_the_configs_resolves(path):
    config = load_config(path)
    for name in config.benchmark.methods:
        get_method(name)
    assert config.algo.name in methods.algorithm_names()
    assert algorithm_class(config.algo.name).__name__.lower() == config.algo.name
    assert config.algo.policy in methods.policy_names()
    # and what the file itself writes (not only the defaults) is a registered name
    raw = yaml.safe_load(path.read_text()) or {}
    for name in (raw.get("benchmark") or {}).get("methods", []):
        assert name in METHODS or methods.is_model_name(name), (path, name)


def test_derived_values():
    assert methods.algorithm_names() == ("maddpg", "matd3")
    assert set(methods.policy_names()) == {"MlpPolicy", "IndependentPolicy", "KNearestPolicy"}
    policies = ("astar", "yield", "random", "local-astar", "pibt", "lacam", "orca", "cs-pibt")
    assert methods.method_names(methods.POLICY_KINDS) == policies
    # yield is offered too (it was not before)
    assert _model_help("evaluate").endswith("astar, yield, random, local-astar, pibt, lacam, orca, cs-pibt")
    assert _model_help("render") == _model_help("evaluate")
    assert load_config().benchmark.methods == list(METHODS)


def test_a_new_entry_shows_up_in_the_cli_config_and_benchmark(fake_methods, tmp_path, capsys):
    # a scripted method is a policy the CLI evaluates by name; a learned one needs training first
    assert all(_model_help(c).endswith(", fake_random") for c in ("evaluate", "render"))
    assert "fake_td3" not in _model_help("evaluate")
    config = load_config(overrides=["benchmark.methods=[fake_random, fake_td3]"])
    assert config.benchmark.methods == ["fake_random", "fake_td3"]
    assert algorithm_class("fake_td3") is MATD3
    cfg = method_config(config, "fake_td3", seed=4)
    assert (cfg.algo.name, cfg.algo.policy, cfg.train.seed) == ("matd3", "MlpPolicy", 4)

    # the scripted entry: evaluated by name from the CLI, and run by the benchmark under its label
    args = ["--maps", "env1", "--agents", "2", "--episodes", "2", "--config", str(QUICKSTART)]
    assert main(["evaluate", "fake_random", *args, "--out", str(tmp_path / "ev")]) == 0
    with (tmp_path / "ev" / "eval_summary.csv").open() as fh:
        assert [row["episodes"] for row in csv.DictReader(fh)] == ["2"]
    small = load_config(
        QUICKSTART,
        ["benchmark.methods=[fake_random]", "benchmark.seeds=[0, 1]", "eval.episodes=1", "env.max_steps=10"],
    )
    report = run_benchmark(small, tmp_path / "bench")
    assert set(report.results["fake_random"]) == {0, 1}  # not deterministic: one evaluation per seed
    assert "| fake random (scripted) |" in report.markdown
    assert isinstance(train_method(small, "fake_random", 5, tmp_path / "x"), RandomPolicy)


def test_a_planner_entry_is_imported_only_when_used(monkeypatch):
    monkeypatch.setitem(
        METHODS, "later", Method("later (planner)", "planner", factory="sb3_mapf.planners_x:make")
    )
    monkeypatch.setitem(
        METHODS, "now", Method("now (planner)", "planner", factory="sb3_mapf.benchmark.scripted:RandomPolicy")
    )
    assert load_config(overrides=["benchmark.methods=[later, now]"]).benchmark.methods == ["later", "now"]
    assert isinstance(get_method("now").make_policy(2), RandomPolicy)
    with pytest.raises(
        ValueError, match="cannot import 'sb3_mapf.planners_x' for 'sb3_mapf.planners_x:make'"
    ):
        get_method("later").make_policy(0)


def test_bad_names_are_clear_errors(capsys):
    with pytest.raises(
        ValueError,
        match="unknown method 'sac'; allowed: astar, yield, random, local-astar, ppo, dqn, ppo_bc, dqn_bc",
    ):
        get_method("sac")
    with pytest.raises(
        ValueError, match="unknown algorithm 'sac'; allowed: ppo, dqn, maddpg, matd3, ppo_bc, dqn_bc, ddpg"
    ):
        algorithm_class("sac")
    with pytest.raises(ConfigError) as err:
        load_config(overrides=["algo.policy=CnnPolicy", "benchmark.methods=[astar, sac]"])
    message = str(err.value)
    allowed = "'IndependentPolicy', 'MlpPolicy' or 'KNearestPolicy'"
    assert f"algo.policy = 'CnnPolicy': Input should be {allowed}" in message
    scripted = "'astar', 'yield', 'random', 'local-astar', 'ppo'"
    assert f"benchmark.methods.1 = 'sac': Input should be {scripted}" in message
    with pytest.raises(
        ConfigError, match=r"\['astar'\] take no arguments; method_kwargs is for learned methods"
    ):
        load_config(overrides=["benchmark.method_kwargs={astar: {x: 1}}"])
    with pytest.raises(ConfigError, match="method_kwargs.sac.\\[key\\] = 'sac': Input should be 'astar'"):
        load_config(overrides=["benchmark.method_kwargs={sac: {x: 1}}"])
    assert main(["evaluate", "sac"]) == 2
    assert "model file 'sac' not found; give a model .zip, a run directory with a model.zip, or a " in (
        err := capsys.readouterr().err
    )
    assert "; or a policy method: astar, yield, random" in err
    with pytest.raises(
        ValueError, match="'astar' is a scripted method, not a learned one; learned: ppo, dqn"
    ):
        method_config(load_config(), "astar", 0)


def test_entries_are_checked_and_frozen():
    with pytest.raises(
        ValueError,
        match="method kind must be one of \\['scripted', 'planner', 'learned', 'model'\\], got 'x'",
    ):
        Method("x", "x", factory=RandomPolicy)
    with pytest.raises(ValueError, match="a learned method needs an algorithm and no factory"):
        Method("x", "learned")
    with pytest.raises(ValueError, match="a scripted method needs a factory and no algorithm"):
        Method("x", "scripted", algorithm="sb3_mapf.maddpg:MADDPG")
    with pytest.raises(ValueError, match="trainer must be one of \\['config', 'shared'\\], got 'own'"):
        Method("x", "learned", algorithm="sb3_mapf.maddpg:MADDPG", trainer="own")
    with pytest.raises(ValueError, match="'nope' is not a 'package.module:attribute' path"):
        methods.resolve("nope")
    with pytest.raises(ValueError, match="module 'sb3_mapf.maddpg' has no 'MADPG'"):
        methods.resolve("sb3_mapf.maddpg:MADPG")
    with pytest.raises(dataclasses.FrozenInstanceError):
        METHODS["maddpg"].policy = "IndependentPolicy"  # type: ignore[misc]
    with pytest.raises(TypeError):
        METHODS["maddpg"].algo_kwargs["action_scheme"] = "gumbel_softmax"  # type: ignore[index]
    with pytest.raises(ValueError, match="'random' is a scripted method, it has no algorithm"):
        get_method("random").algorithm_class()
    with pytest.raises(ValueError, match="is a learned method: train or load a model instead"):
        get_method("ppo").make_policy(0)


def test_method_config_applies_the_entry_and_method_kwargs():
    config = load_config(QUICKSTART, ["benchmark.method_kwargs={ddpg: {exploration_std: 0.3, bc_coef: 0.5}}"])
    ddpg = method_config(config, "ddpg", 2)
    # ddpg fixes the critic only: the scheme is the config's (quickstart: gumbel_softmax), as train's
    assert (ddpg.algo.name, ddpg.algo.policy, ddpg.algo.action_scheme) == (
        "maddpg",
        "IndependentPolicy",
        config.algo.action_scheme,
    )
    assert ddpg.algo.exploration_std == 0.3 and ddpg.algo.kwargs["bc_coef"] == 0.5  # field / pass-through
    assert ddpg.name == "ddpg_seed2" and not ddpg.eval.enabled and "stdout" not in ddpg.train.loggers
    gumbel = method_config(config, "maddpg_gumbel", 0)
    assert (gumbel.algo.name, gumbel.algo.action_scheme) == ("maddpg", "gumbel_softmax")
    argmax = method_config(config, "maddpg_argmax", 0)
    assert (argmax.algo.name, argmax.algo.action_scheme) == ("maddpg", "gaussian_argmax")
    assert config.algo.action_scheme == load_config(QUICKSTART).algo.action_scheme  # the base is untouched
    # maddpg and matd3 keep the config's scheme and policy: what `train` builds from the same config
    knn = load_config(QUICKSTART, ["algo.policy=KNearestPolicy", "algo.action_scheme=gaussian_argmax"])
    for name in ("maddpg", "matd3"):
        cfg = method_config(knn, name, 0)
        assert (cfg.algo.name, cfg.algo.policy, cfg.algo.action_scheme) == (
            name,
            "KNearestPolicy",
            "gaussian_argmax",
        )
    # what a variant's name fixes cannot be undone by its method_kwargs
    with pytest.raises(
        ValueError, match=r"method_kwargs.maddpg_argmax sets \{'action_scheme': 'gumbel_softmax'\}"
    ):
        bad = load_config(
            QUICKSTART, ["benchmark.method_kwargs={maddpg_argmax: {action_scheme: gumbel_softmax}}"]
        )
        method_config(bad, "maddpg_argmax", 0)
    ppo = method_config(load_config(QUICKSTART, ["train.checkpoint_freq=100"]), "ppo", 0)
    assert ppo.train.checkpoint_freq == 0 and ppo.algo.name == config.algo.name


def test_reward_defaults_and_texts_come_from_reward_weights():
    assert RewardConfig().model_dump() == RewardWeights().as_dict() == PAPER_REWARD_WEIGHTS
    assert list(RewardConfig.model_fields) == [f.name for f in dataclasses.fields(RewardWeights)]
    for name, field in RewardConfig.model_fields.items():
        assert field.description and f":param {name}: {field.description}" in RewardWeights.__doc__
    # k2 is the decay of the min-gap force -exp(-k2 * g_min), g_min in centimetres
    assert RewardConfig.model_fields["k2"].description == "clearance decay of the collision force, 1/cm"
    with pytest.raises(ConfigError, match="env.reward.k2 = -0.1: Input should be greater than or equal to 0"):
        load_config(overrides=["env.reward.k2=-0.1"])


#: A tiny MADDPG-family setup: building the models is what is compared, not training them.
_TINY_MODEL = ["algo.actor_net=[8]", "algo.critic_net=[8]", "algo.buffer_size=64", "train.n_envs=1"]


@pytest.mark.parametrize("scheme", [None, "gaussian_argmax", "gumbel_softmax"])
def test_a_method_is_what_train_builds_from_the_same_name(scheme):
    """The benchmark's model of a method and train's model of the same config get the same algorithm class,
    policy and action scheme: for maddpg / matd3 with nothing changed, for a variant with only what its
    name fixes (``ddpg``: the independent critic; ``maddpg_argmax``: the scheme)."""
    from sb3_mapf.training.train import build_model, make_training_env

    overrides = _TINY_MODEL + ([f"algo.action_scheme={scheme}"] if scheme else [])
    config = load_config(QUICKSTART, overrides)
    venv = make_training_env(config)
    checked = []
    try:
        for name, entry in METHODS.items():
            if not entry.needs_training:
                continue
            if entry.trainer == "shared":
                assert name not in methods.algorithm_names()  # train has no model of that name to differ from
                continue
            bench = build_model(method_config(config, name, 0), venv)
            same = config.model_copy(deep=True)
            same.algo.name = entry.algorithm_name
            trained = build_model(same, venv)  # what `sb3-mapf train` builds from the config, algo.name = ...
            assert type(bench) is type(trained) is algorithm_class(name), name
            expected_scheme = entry.algo_kwargs.get("action_scheme", trained.action_scheme)
            assert bench.action_scheme == expected_scheme, name
            expected_policy = (
                trained.policy_class if entry.policy is None else bench.policy_aliases[entry.policy]
            )
            assert bench.policy_class is expected_policy, name
            # one meaning per name: a method named after an algorithm fixes nothing on top of the config
            if name in methods.algorithm_names():
                assert (bench.action_scheme, bench.policy_class) == (
                    trained.action_scheme,
                    trained.policy_class,
                )
            checked.append(name)
    finally:
        venv.close()
    assert {"maddpg", "matd3", "maddpg_argmax", "maddpg_gumbel", "ddpg", "td3"} <= set(checked)
