"""Tests of the tuning pieces against cheap objectives: real studies, real storage, real pruning."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import optuna
import pytest
import torch
import yaml
from optuna.trial import TrialState
from stable_baselines3 import TD3

from sb3_mapf.cli import main as cli_main
from sb3_mapf.config import load_config
from sb3_mapf.envs import RewardWeights
from sb3_mapf.evaluation import EpisodeRecord
from sb3_mapf.training import train
from sb3_mapf.tuning import (
    PAPER_REWARD_WEIGHTS,
    SearchSpaceError,
    StorageError,
    StudySettings,
    TaskMetrics,
    TuningError,
    best_trial,
    load_search_space,
    parse_search_space,
    resolve_storage,
    run_study,
    scalar_score,
    write_plots,
    write_trials_csv,
    write_tuned_config,
)
from sb3_mapf.tuning.objective import TrainingObjective, task_metrics
from sb3_mapf.tuning.outputs import format_pareto_front, pareto_front, tuned_config_data
from sb3_mapf.tuning.pruning import TrialDiverged, TrialEvalCallback
from sb3_mapf.tuning.storage import describe_url
from sb3_mapf.tuning.study import split_trials, worker_seed

REPO = Path(__file__).resolve().parents[1]
SPACE_FILE = REPO / "tune" / "reward_weights.yaml"
QUICKSTART = REPO / "configs" / "quickstart.yaml"
TASK_KEYS = ("success_rate", "collision_rate", "mean_time")

optuna.logging.set_verbosity(optuna.logging.WARNING)


# ---------------------------------------------------------------------------- objectives
# Module level so that spawned worker processes can unpickle them.
def distance_to_paper(trial: optuna.Trial) -> float:
    """Cheap stand-in for training: higher the closer k1 and k5 are to the paper's values."""
    space = load_search_space(SPACE_FILE)
    values = space.suggest(trial)
    return -((math.log(values["k1"] / 10.0)) ** 2) - (math.log(values["k5"] / 0.8)) ** 2


def fails_on_request(trial: optuna.Trial) -> float:
    """Raise for mode 1, return NaN for mode 2, a number otherwise."""
    mode = trial.suggest_int("mode", 0, 3)
    if mode == 1:
        raise RuntimeError("simulated crash in training")
    return float("nan") if mode == 2 else 1.0


def always_fails(trial: optuna.Trial) -> float:
    trial.suggest_float("x", 0.0, 1.0)
    raise RuntimeError("objective is broken")


def two_objectives(trial: optuna.Trial) -> tuple[float, float]:
    x = trial.suggest_float("x", 0.0, 1.0)
    return x, 1.0 + x  # success rises with x, time too: every trial is Pareto-optimal


def quick_x(trial: optuna.Trial) -> float:
    return -(trial.suggest_float("x", -1.0, 1.0) ** 2)


def sleepy_x(trial: optuna.Trial) -> float:
    """Stands for a long training run whose worker gets killed."""
    trial.suggest_float("x", -1.0, 1.0)
    time.sleep(120)
    return 0.0


# ---------------------------------------------------------------------------- search space
def test_shipped_search_spaces_are_valid_and_contain_the_paper_defaults() -> None:
    for path in sorted((REPO / "tune").glob("*.yaml")):
        space = load_search_space(path)
        assert space.enqueue_defaults
        assert space.default_trial() == {k: v for k, v in PAPER_REWARD_WEIGHTS.items() if k in space.names}
        # every target exists in the config schema and accepts values from the range
        for bound in ("low", "high"):
            load_config(QUICKSTART, space.overrides({p.name: getattr(p, bound) for p in space.params}))
    space = load_search_space(SPACE_FILE)
    assert space.names == ["k1", "k2", "k3", "k4", "k5", "s1", "s2"]
    assert [p.log for p in space.params] == [True, True, False, False, True, True, False]
    assert space.overrides({"k1": 12.5, "s2": -0.25}) == [
        "env.reward.k1=12.5",
        "env.reward.s2=-0.25",
    ]


@pytest.mark.parametrize(
    ("params", "needle"),
    [
        ({"k6": {"low": 0, "high": 1}}, "unknown parameter 'k6'"),
        ({"k1": {"low": 5, "high": 1}}, "'k1': low (5.0) must be smaller than high (1.0)"),
        ({"k3": {"low": 0, "high": 1, "log": True}}, "'k3': a log-scale range needs low > 0"),
        ({"k1": {"low": 1}}, "'k1': missing 'high'"),
        ({"k1": {"low": "a", "high": 2}}, "'k1': low must be a number"),
        ({"k1": {"low": 1, "high": float("inf")}}, "'k1': high must be finite"),
        ({"k1": {"low": 1, "high": 2, "scale": "log"}}, "'k1': unknown keys ['scale']"),
        ({"k1": [1, 2]}, "'k1': expected a mapping"),
        ({"batch_size": {"low": 1.5, "high": 4, "type": "int"}}, "'batch_size': an int range needs integer"),
        ({"k1": {"low": 1, "high": 2, "type": "double"}}, "'k1': type must be 'float' or 'int'"),
        ({"k1": {"low": 1, "high": 2, "log": True, "step": 0.5}}, "'k1': step and log cannot be combined"),
        ({"x": {"low": 1, "high": 2, "target": "env..k"}}, "'x': target must be a dotted config path"),
        (
            {"k1": {"low": 1, "high": 2}, "x": {"low": 1, "high": 2, "target": "env.reward.k1"}},
            "same config",
        ),
    ],
)
def test_bad_search_space_names_the_parameter(params: dict, needle: str) -> None:
    with pytest.raises(SearchSpaceError) as info:
        parse_search_space({"params": params}, source="space.yaml")
    assert needle in str(info.value)
    assert str(info.value).startswith("space.yaml: ")


def test_bad_search_space_file_level_errors(tmp_path: Path) -> None:
    with pytest.raises(SearchSpaceError, match="does not exist"):
        load_search_space(tmp_path / "missing.yaml")
    with pytest.raises(SearchSpaceError, match="unknown top-level keys \\['param'\\]"):
        parse_search_space({"param": {}})
    with pytest.raises(SearchSpaceError, match="'params' must be a non-empty mapping"):
        parse_search_space({"params": {}})
    with pytest.raises(SearchSpaceError, match="paper's k1=10.0 lies outside \\[20.0, 30.0\\]"):
        parse_search_space({"params": {"k1": {"low": 20, "high": 30}}, "enqueue_defaults": True})
    (tmp_path / "bad.yaml").write_text("params: [unclosed")
    with pytest.raises(SearchSpaceError, match="not valid YAML"):
        load_search_space(tmp_path / "bad.yaml")


def test_explicit_target_and_int_parameter() -> None:
    space = parse_search_space(
        {
            "params": {
                "hidden": {"low": 64, "high": 512, "type": "int", "log": True, "target": "algo.net_width"}
            }
        }
    )
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=3))
    values = [space.suggest(study.ask())["hidden"] for _ in range(20)]
    assert all(isinstance(v, int) and 64 <= v <= 512 for v in values)
    assert space.overrides({"hidden": 100}) == ["algo.net_width=100"]
    with pytest.raises(SearchSpaceError, match="not in the search space"):
        space.overrides({"k1": 1.0})


# ---------------------------------------------------------------------------- scoring
def test_scalar_score_is_lexicographic_for_realistic_evaluations() -> None:
    # 100 episodes, 4 agents, time limit 2 s: one more success beats any collision/time gain,
    # one fewer collided agent-episode beats any time gain.
    one_more_success = TaskMetrics(success_rate=0.51, collision_rate=1.0, mean_time=2.0)
    baseline = TaskMetrics(success_rate=0.50, collision_rate=0.0, mean_time=0.0)
    assert scalar_score(one_more_success) > scalar_score(baseline)
    fewer_collisions = TaskMetrics(success_rate=0.5, collision_rate=0.100, mean_time=2.0)
    faster = TaskMetrics(success_rate=0.5, collision_rate=0.1025, mean_time=0.0)
    assert scalar_score(fewer_collisions) > scalar_score(faster)
    assert scalar_score(TaskMetrics(0.5, 0.1, 0.3)) == pytest.approx(0.5 - 1e-4 - 3e-7, abs=1e-15)


# ---------------------------------------------------------------------------- storage
def test_storage_resolution(tmp_path: Path) -> None:
    storage, where = resolve_storage(None, "s1", studies_dir=tmp_path)
    assert isinstance(storage, optuna.storages.JournalStorage)
    assert where == str(tmp_path / "s1" / "journal.log")
    storage, where = resolve_storage(str(tmp_path / "x.log"), "s1")
    assert isinstance(storage, optuna.storages.JournalStorage) and where == str(tmp_path / "x.log")
    storage, _ = resolve_storage(f"sqlite:///{tmp_path / 'x.db'}", "s1")
    assert isinstance(storage, optuna.storages.RDBStorage) and storage.heartbeat_interval == 20
    with pytest.raises(StorageError, match="unsupported URL scheme"):
        resolve_storage("redis://localhost:6379", "s1")
    with pytest.raises(StorageError, match="is a directory"):
        resolve_storage(str(tmp_path), "s1")
    assert describe_url("postgresql://u:secret@h:5432/db") == "postgresql://u:***@h:5432/db"
    assert describe_url("postgresql://u@h/db") == "postgresql://u@h/db"


def test_settings_validation() -> None:
    with pytest.raises(ValueError, match="study name 'a/b'"):
        StudySettings(study_name="a/b", n_trials=1)
    with pytest.raises(ValueError, match="workers must be a positive integer, got 0"):
        StudySettings(study_name="s", n_trials=1, workers=0)
    with pytest.raises(ValueError, match="pruner 'hyperband' is not one of"):
        StudySettings(study_name="s", n_trials=1, pruner="hyperband")
    with pytest.raises(ValueError, match="mode 'pareto' is not one of"):
        StudySettings(study_name="s", n_trials=1, mode="pareto")


def test_split_trials_and_worker_seeds() -> None:
    assert split_trials(10, 3) == [4, 3, 3]
    assert split_trials(2, 4) == [1, 1, 0, 0]
    assert sum(split_trials(17, 5)) == 17
    seeds = {worker_seed(0, w, n) for w in range(4) for n in (0, 6)}
    assert len(seeds) == 8
    assert worker_seed(7, 1, 3) == worker_seed(7, 1, 3)


# ---------------------------------------------------------------------------- study runs
def _settings(tmp_path: Path, **kwargs) -> StudySettings:
    base = {"study_name": "tiny", "n_trials": 3, "studies_dir": str(tmp_path), "startup_trials": 2}
    return StudySettings(**{**base, **kwargs})


def test_embedded_study_runs_resumes_and_keeps_its_command(tmp_path: Path) -> None:
    space = load_search_space(SPACE_FILE)
    settings = _settings(
        tmp_path, enqueue=(space.default_trial(),), user_attrs={"command": "sb3-mapf tune A"}
    )
    study = run_study(settings, distance_to_paper)
    assert [t.state for t in study.trials] == [TrialState.COMPLETE] * 3
    assert study.trials[0].params == PAPER_REWARD_WEIGHTS  # the enqueued defaults come first
    assert study.trials[0].value == 0.0
    assert (tmp_path / "tiny" / "journal.log").is_file()

    resumed = run_study(
        _settings(tmp_path, enqueue=(space.default_trial(),), user_attrs={"command": "sb3-mapf tune B"}),
        distance_to_paper,
    )
    assert [t.number for t in resumed.trials] == list(range(6))
    assert resumed.user_attrs["command"] == "sb3-mapf tune A"  # the creating command stays
    assert resumed.user_attrs["mode"] == "single" and resumed.user_attrs["seed"] == 0
    assert sum(t.params == PAPER_REWARD_WEIGHTS for t in resumed.trials) == 1  # enqueued once only
    # the resumed run does not replay the first run's random start-up samples
    assert resumed.trials[4].params != resumed.trials[1].params

    with pytest.raises(TuningError, match="has directions \\['maximize'\\], but mode 'multi'"):
        run_study(_settings(tmp_path, mode="multi"), two_objectives)


def test_same_seed_same_study_state_samples_the_same(tmp_path: Path) -> None:
    a = run_study(_settings(tmp_path / "a"), distance_to_paper)
    b = run_study(_settings(tmp_path / "b"), distance_to_paper)
    c = run_study(_settings(tmp_path / "c", seed=1), distance_to_paper)
    assert [t.params for t in a.trials] == [t.params for t in b.trials]
    assert [t.params for t in a.trials] != [t.params for t in c.trials]


def test_failing_trials_do_not_stop_the_study(tmp_path: Path) -> None:
    settings = _settings(tmp_path, n_trials=4, enqueue=({"mode": 0}, {"mode": 1}, {"mode": 2}, {"mode": 3}))
    study = run_study(settings, fails_on_request)
    states = [t.state for t in study.trials]
    assert states == [TrialState.COMPLETE, TrialState.FAIL, TrialState.FAIL, TrialState.COMPLETE]
    assert study.trials[1].user_attrs["error"] == "RuntimeError: simulated crash in training"
    assert "error" not in study.trials[2].user_attrs  # NaN: Optuna itself fails the trial


def test_a_broken_objective_stops_after_failures_in_a_row(tmp_path: Path) -> None:
    with pytest.raises(
        TuningError, match="3 trials in a row failed; last error: RuntimeError: objective is broken"
    ):
        run_study(_settings(tmp_path, n_trials=10, max_failures_in_a_row=3), always_fails)
    study = optuna.load_study(study_name="tiny", storage=resolve_storage(None, "tiny", tmp_path)[0])
    assert len(study.trials) == 3


def test_two_worker_processes_share_the_embedded_journal(tmp_path: Path) -> None:
    study = run_study(_settings(tmp_path, n_trials=5, workers=2), distance_to_paper)
    assert sorted(t.number for t in study.trials) == list(range(5))
    assert all(t.state == TrialState.COMPLETE for t in study.trials)
    workers = [t.user_attrs["worker"] for t in study.trials]
    assert sorted(workers.count(w) for w in set(workers)) == [2, 3]
    assert len({w.rsplit(":", 1)[0] for w in workers}) == 2  # two processes


def test_a_killed_embedded_worker_trial_is_failed_and_rerun(tmp_path: Path) -> None:
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import test_tuning as t;"
        "from sb3_mapf.tuning import StudySettings, run_study;"
        "run_study(StudySettings(study_name='k', n_trials=1, studies_dir=sys.argv[2]), t.sleepy_x)"
    )
    doomed = subprocess.Popen([sys.executable, "-c", code, str(Path(__file__).parent), str(tmp_path)])
    storage = None
    deadline = time.monotonic() + 60
    running: list = []
    while time.monotonic() < deadline and not running:
        time.sleep(0.3)
        if (tmp_path / "k" / "journal.log").is_file():
            storage = storage or resolve_storage(None, "k", tmp_path)[0]
            try:
                trials = optuna.load_study(study_name="k", storage=storage).get_trials(
                    states=(TrialState.RUNNING,)
                )
            except KeyError:
                continue
            running = [t for t in trials if "x" in t.params and "worker" in t.user_attrs]
    assert running, "the worker never started its trial"
    doomed.kill()
    doomed.wait(timeout=10)

    study = run_study(StudySettings(study_name="k", n_trials=1, studies_dir=str(tmp_path)), quick_x)
    first, retry = study.trials
    assert first.state == TrialState.FAIL and retry.state == TrialState.COMPLETE
    assert retry.params == first.params and retry.system_attrs["failed_trial"] == 0


# ---------------------------------------------------------------------------- pruning
def _pendulum_td3() -> TD3:
    # learning_starts beyond the budget: no gradient step, so the test runs in a blink.
    return TD3("MlpPolicy", gym.make("Pendulum-v1"), learning_starts=10_000, seed=0, device="cpu")


def test_pruning_callback_prunes_a_trial_that_reports_badly(tmp_path: Path) -> None:
    def objective(trial: optuna.Trial) -> float:
        quality = trial.suggest_float("quality", 0.0, 1.0)
        model = _pendulum_td3()
        callback = TrialEvalCallback(trial, evaluate=lambda m: quality, eval_freq=50)
        model.learn(200, callback=callback)
        callback.raise_if_pruned()
        trial.set_user_attr("timesteps", model.num_timesteps)
        return quality

    study = optuna.create_study(direction="maximize", pruner=optuna.pruners.MedianPruner(n_startup_trials=2))
    for quality in (1.0, 0.9, 0.1, 0.95):
        study.enqueue_trial({"quality": quality})
    study.optimize(objective, n_trials=4)
    assert [t.state for t in study.trials] == [TrialState.COMPLETE] * 2 + [
        TrialState.PRUNED,
        TrialState.COMPLETE,
    ]
    assert study.trials[0].intermediate_values == {50: 1.0, 100: 1.0, 150: 1.0, 200: 1.0}
    assert study.trials[2].intermediate_values == {50: 0.1}  # stopped at its first report
    assert study.trials[3].user_attrs["timesteps"] == 200

    capped = optuna.create_study(direction="maximize")
    trial = capped.ask()
    callback = TrialEvalCallback(trial, evaluate=lambda m: 0.5, eval_freq=50, max_reports=2)
    _pendulum_td3().learn(200, callback=callback)
    capped.tell(trial, 0.5)
    assert capped.trials[0].intermediate_values == {50: 0.5, 100: 0.5}


def test_pruning_callback_fails_a_diverged_trial() -> None:
    model = _pendulum_td3()
    with torch.no_grad():
        next(model.policy.parameters()).fill_(float("nan"))
    study = optuna.create_study(direction="maximize")
    trial = study.ask()
    callback = TrialEvalCallback(trial, evaluate=lambda m: 1.0, eval_freq=20)
    with pytest.raises(TrialDiverged, match="non-finite after 20 timesteps"):
        model.learn(100, callback=callback)
    nan_score = TrialEvalCallback(trial, evaluate=lambda m: float("nan"), eval_freq=20)
    with pytest.raises(TrialDiverged, match="evaluation score nan after 20"):
        _pendulum_td3().learn(100, callback=nan_score)


# ---------------------------------------------------------------------------- outputs
def test_tuned_config_csv_and_plots(tmp_path: Path) -> None:
    space = load_search_space(SPACE_FILE)
    study = run_study(_settings(tmp_path, n_trials=4, enqueue=(space.default_trial(),)), distance_to_paper)
    base = tmp_path / "base.yaml"
    base.write_text("# my config\nenv:\n  n_agents: 3\n  reward:\n    k1: 1.0\nalgo:\n  batch_size: 64\n")
    seen: list[Path] = []
    path = write_tuned_config(study, space, base, tmp_path / "tuned" / "tiny.yaml", validate=seen.append)
    assert seen == [path]
    text = path.read_text()
    assert text.startswith(f"# Tuned by sb3-mapf tune: study 'tiny', trial {study.best_trial.number}")
    data = yaml.safe_load(text)
    assert data["env"]["reward"] == study.best_trial.params  # exact floats, all seven
    assert data["env"]["n_agents"] == 3 and data["algo"] == {"batch_size": 64}

    rows = list(csv.DictReader(write_trials_csv(study, tmp_path / "t.csv").open()))
    assert [int(r["number"]) for r in rows] == [0, 1, 2, 3]
    assert {r["state"] for r in rows} == {"COMPLETE"}
    assert float(rows[0]["params_k1"]) == 10.0 and float(rows[0]["value"]) == 0.0
    assert float(rows[2]["params_s2"]) == study.trials[2].params["s2"]

    plots = write_plots(study, tmp_path / "plots")
    for name in ("history", "importances"):
        assert Path(plots[name]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", plots[name]


def test_tuned_config_creates_missing_sections_and_rejects_non_mappings() -> None:
    space = parse_search_space({"params": {"k1": {"low": 1, "high": 20}}})
    assert tuned_config_data({"env": {"n_agents": 2}}, space, {"k1": 3.5}) == {
        "env": {"n_agents": 2, "reward": {"k1": 3.5}}
    }
    with pytest.raises(ValueError, match="'env' in the base config is not a mapping"):
        tuned_config_data({"env": "env1"}, space, {"k1": 3.5})


def test_multi_objective_pareto_front_and_choice(tmp_path: Path) -> None:
    study = optuna.create_study(directions=["maximize", "minimize"])
    dist = {"x": optuna.distributions.FloatDistribution(0, 1)}
    for x, values in ((0.1, (1.0, 2.0)), (0.2, (0.5, 1.0)), (0.3, (0.4, 1.5)), (0.4, (1.0, 2.5))):
        study.add_trial(optuna.create_trial(params={"x": x}, distributions=dist, values=list(values)))
    assert [t.number for t in pareto_front(study)] == [0, 1]
    assert best_trial(study).number == 0  # highest success, then shortest time
    table = format_pareto_front(study).splitlines()
    assert len(table) == 3 and table[1].split()[:3] == ["0", "1.000", "2.0000"]
    plots = write_plots(study, tmp_path)
    assert Path(plots["pareto_front"]).read_bytes()[:4] == b"\x89PNG"

    multi = run_study(_settings(tmp_path / "m", mode="multi", n_trials=3), two_objectives)
    assert len(multi.best_trials) == 3 and multi.user_attrs["mode"] == "multi"


def test_best_trial_without_completed_trials_is_a_clear_error() -> None:
    study = optuna.create_study(direction="maximize")
    with pytest.raises(ValueError, match="has no completed trial yet"):
        best_trial(study)


def test_csv_leaves_nan_cells_empty(tmp_path: Path) -> None:
    study = optuna.create_study(direction="maximize")
    study.enqueue_trial({"mode": 0})
    study.enqueue_trial({"mode": 2})
    study.optimize(fails_on_request, n_trials=2)
    rows = list(csv.DictReader(write_trials_csv(study, tmp_path / "t.csv").open()))
    assert rows[-1]["state"] == "FAIL" and rows[-1]["value"] == ""


# ---------------------------------------------------------------------------- the real objective
TINY = [
    "train.total_timesteps=160",
    "train.n_envs=2",
    "train.checkpoint_freq=0",
    "train.loggers=[csv]",
    "algo.learning_starts=40",
    "algo.batch_size=16",
    "algo.actor_net=[16]",
    "algo.critic_net=[16]",
    "curriculum.enabled=false",
    "env.max_steps=12",
    "train.progress_bar=false",
]


def _episode(collisions: list[int], times: list[float], on_target: list[bool]) -> EpisodeRecord:
    n = len(times)
    return EpisodeRecord(
        "env1", 0, 12, 0.12, np.array(times), np.array(on_target), np.array(collisions), np.ones(n)
    )


def test_task_metrics_pool_episodes_with_censored_times() -> None:
    episodes = [
        _episode([0, 0], [0.05, 0.07], [True, True]),  # success
        _episode([1, 0], [0.04, float("nan")], [True, False]),  # a collision, one never arrived
    ]
    metrics = task_metrics(episodes)
    assert metrics == TaskMetrics(success_rate=0.5, collision_rate=0.25, mean_time=pytest.approx(0.07))
    assert metrics.mean_time == pytest.approx((0.05 + 0.07 + 0.04 + 0.12) / 4)
    with pytest.raises(ValueError, match="at least one evaluation episode"):
        task_metrics([])


def test_evaluation_plan_ignores_the_trial_weights() -> None:
    space = load_search_space(SPACE_FILE)
    objective = TrainingObjective(base_config=str(QUICKSTART), space=space, overrides=tuple(TINY))
    plan = objective.plan()
    base = load_config(QUICKSTART, TINY)
    assert plan.env_kwargs["reward_weights"] == RewardWeights(**base.env.reward.model_dump())
    expected = (tuple(base.eval.maps), tuple(base.eval.agents), base.eval.seed, base.eval.episodes)
    assert (plan.maps, plan.agents, plan.seed, plan.episodes) == expected
    assert plan.intermediate_episodes == max(2, base.eval.episodes // 4)
    custom = TrainingObjective(str(QUICKSTART), space, tuple(TINY), eval_episodes=9, eval_seed=5).plan()
    assert (custom.episodes, custom.seed, custom.intermediate_episodes) == (9, 5, 2)
    other = TrainingObjective(str(QUICKSTART), space, tuple(TINY), evaluations=4, eval_seed=5)
    settings = other.evaluation_settings()
    # the config's final episodes, and a quarter of them for the intermediate evaluations
    episodes = load_config(QUICKSTART).eval.episodes
    assert settings == {
        "eval_episodes": episodes,
        "intermediate_episodes": max(2, episodes // 4),
        "eval_seed": 5,
        "evaluations": 4,
    }


def test_tune_command_reports_bad_input_clearly(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    space = tmp_path / "space.yaml"
    space.write_text("params:\n  k1: {low: 1, high: 20}\n  depth: {low: 1, high: 3, target: algo.depth}\n")
    argv = ["tune", "--config", str(QUICKSTART), "--study", "bad", "--studies-dir", str(tmp_path)]
    assert cli_main([*argv, "--space", str(space)]) == 2
    assert "algo.depth: unknown key 'depth'" in capsys.readouterr().err
    assert cli_main([*argv, "--space", str(tmp_path / "none.yaml")]) == 2
    assert "none.yaml' does not exist" in capsys.readouterr().err
    assert cli_main([*argv, "--workers", "0"]) == 2
    assert "--workers must be >= 1, got 0" in capsys.readouterr().err
    assert cli_main([*argv, "--storage", "redis://x"]) == 2
    assert "unsupported URL scheme" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists() or not list((tmp_path / "bad").glob("trials/*"))


def test_resuming_with_another_evaluation_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # --trials 0 creates (or resumes) the study without training: all that is checked is its identity
    argv = ["tune", "--config", str(QUICKSTART), "--study", "ev", "--trials", "0"]
    argv += ["--studies-dir", str(tmp_path)]
    evaluation = {"--eval-episodes": "8", "--eval-seed": "7", "--evaluations": "2"}

    def tune(**changed: str | None) -> str:
        flags = {**evaluation, **changed}
        assert cli_main([*argv, *(x for f, v in flags.items() if v is not None for x in (f, v))]) == 2
        return capsys.readouterr().err

    assert "no completed trial yet" in tune()  # created; the same evaluation resumes it
    assert "no completed trial yet" in tune()
    study = optuna.load_study(study_name="ev", storage=resolve_storage(None, "ev", tmp_path)[0])
    keys = ("eval_episodes", "intermediate_episodes", "eval_seed", "evaluations")
    attrs = {k: study.user_attrs[k] for k in keys}
    assert attrs == {"eval_episodes": 8, "intermediate_episodes": 2, "eval_seed": 7, "evaluations": 2}
    cases = [
        ({"--eval-episodes": "9"}, "eval_episodes (8, now 9)"),
        ({"--eval-seed": "8"}, "eval_seed (7, now 8)"),
        ({"--evaluations": "3"}, "evaluations (2, now 3)"),
        # left out, the settings are the config's eval section
        ({"--eval-episodes": None}, f"eval_episodes (8, now {load_config(QUICKSTART).eval.episodes})"),
        ({"--eval-seed": None}, f"eval_seed (7, now {load_config(QUICKSTART).eval.seed})"),
    ]
    for changed, needle in cases:
        err = tune(**changed)
        assert f"study 'ev' was created with a different {needle}; its trials would not be comparable" in err


@pytest.mark.slow
def test_tiny_real_study_runs_resumes_and_its_tuned_config_trains(tmp_path: Path) -> None:
    out = tmp_path / "tuned.yaml"
    argv = ["tune", "--config", str(QUICKSTART), "--study", "tiny", "--trials", "2", "--eval-episodes", "2"]
    argv += ["--studies-dir", str(tmp_path), "--out", str(out), "--evaluations", "1", "--startup-trials", "1"]
    for override in TINY:
        argv += ["--set", override]
    assert cli_main(argv) == 0
    assert cli_main(argv) == 0  # resumes: two more trials in the same study
    storage, _ = resolve_storage(None, "tiny", tmp_path)
    study = optuna.load_study(study_name="tiny", storage=storage)
    assert [t.number for t in study.trials] == [0, 1, 2, 3]
    assert study.trials[0].params == PAPER_REWARD_WEIGHTS
    assert all(t.state == TrialState.COMPLETE for t in study.trials)
    assert study.user_attrs["base_config"] == str(QUICKSTART)
    for t in study.trials:
        assert 0.0 <= t.user_attrs["success_rate"] <= 1.0 and 0.0 <= t.user_attrs["collision_rate"] <= 1.0
        assert t.value == pytest.approx(scalar_score(TaskMetrics(**{k: t.user_attrs[k] for k in TASK_KEYS})))
        assert len(t.intermediate_values) == 1  # one report to the pruner at half the budget
        assert (Path(t.user_attrs["run_dir"]) / "model.zip").is_file()
        # each trial records the evaluation it was scored on
        assert (t.user_attrs["eval_episodes"], t.user_attrs["evaluations"]) == (2, 1)
        assert t.user_attrs["eval_seed"] == load_config(QUICKSTART).eval.seed
    with (tmp_path / "tiny" / "trials.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    recorded = [(r["eval_episodes"], r["intermediate_episodes"], r["evaluations"]) for r in rows]
    assert recorded == [("2", "2", "1")] * 4
    assert (tmp_path / "tiny" / "trials.csv").is_file() and (tmp_path / "tiny" / "history.png").is_file()

    changed = tmp_path / "changed.yaml"
    changed.write_text(QUICKSTART.read_text().replace("n_envs: 4", "n_envs: 3"))
    assert cli_main([*argv, "--config", str(changed), "--trials", "0"]) == 2  # not the study's setup

    tuned = load_config(out)
    assert tuned.env.reward.model_dump() == study.best_trial.params
    # the base config's budget, not the tuning one
    assert tuned.train.total_timesteps == load_config(QUICKSTART).train.total_timesteps != 160
    assert tuned.name == "quickstart"
    model = train(load_config(out, TINY), tmp_path / "retrain")
    assert model.num_timesteps >= 160


@pytest.mark.slow
def test_tiny_real_multi_objective_study_reports_its_pareto_front(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "tuned.yaml"
    argv = ["tune", "--config", str(QUICKSTART), "--study", "pareto", "--trials", "2", "--mode", "multi"]
    argv += [
        "--eval-episodes",
        "2",
        "--studies-dir",
        str(tmp_path),
        "--out",
        str(out),
        "--startup-trials",
        "1",
    ]
    for override in TINY:
        argv += ["--set", override]
    assert cli_main(argv) == 0
    printed = capsys.readouterr().out
    assert "Pareto front (success up, time down):" in printed
    study = optuna.load_study(study_name="pareto", storage=resolve_storage(None, "pareto", tmp_path)[0])
    assert [len(t.values) for t in study.trials] == [2, 2]
    assert all(t.intermediate_values == {} for t in study.trials)  # no pruning reports in multi mode
    assert (tmp_path / "pareto" / "pareto_front.png").is_file()
    assert load_config(out).env.reward.model_dump() == best_trial(study).params
