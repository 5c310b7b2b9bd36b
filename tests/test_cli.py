"""The CLI end to end on quickstart.yaml with a tiny budget: model, tables, pictures, errors, benchmark."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from sb3_mapf.cli import main
from sb3_mapf.config import load_config

QUICKSTART = str(Path(__file__).resolve().parents[1] / "configs" / "quickstart.yaml")
TINY = [
    "--set", "train.total_timesteps=1200",
    "--set", "algo.learning_starts=400",
    "--set", "algo.batch_size=32",
    "--set", "env.max_steps=30",
    "--set", "train.log_interval=1",
    "--set", "train.checkpoint_freq=600",
    "--set", "algo.train_freq=1",
    "--set", "train.progress_bar=false",
    "--set", "train.verbose=0",
    "--set", "eval.episodes=2",
    "--set", "curriculum.stages.0.episodes=8",
]  # fmt: skip


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("quickstart")
    assert main(["train", "--config", QUICKSTART, "--run-dir", str(out), *TINY]) == 0
    return out


@pytest.mark.slow
def test_train_writes_the_run_directory(run_dir):
    for name in ("config.yaml", "model.zip", "progress.csv", "curriculum.json", "train_info.json"):
        assert (run_dir / name).is_file(), name
    for name in ("eval.md", "eval_summary.csv", "eval_per_agent.csv", "eval.json", "trajectory.png"):
        assert (run_dir / name).is_file(), name
    assert list(run_dir.glob("events.out.tfevents.*")), "tensorboard log missing"
    # 1200 agent-steps, a checkpoint every 600: at 600 and 1200 (both multiples of n_envs x n_agents slots)
    from sb3_mapf.training.checkpoints import latest_checkpoint, list_checkpoints

    assert [step for step, _ in list_checkpoints(run_dir / "checkpoints")] == [600, 1200]
    state = latest_checkpoint(run_dir / "checkpoints").load_state()
    assert state["num_timesteps"] == 1200 and state["callbacks"]["curriculum"]["episodes"] >= 1
    # the resolved config reads back, with the overrides applied
    cfg = load_config(run_dir / "config.yaml")
    assert cfg.train.total_timesteps == 1200 and cfg.env.max_steps == 30
    with (run_dir / "eval_summary.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    planned = load_config(QUICKSTART).eval  # every team size on every map of the config, 2 episodes each
    assert [(r["map"], r["n_agents"], r["episodes"]) for r in rows] == [
        (m, str(n), "2") for n in planned.agents for m in planned.maps
    ]
    assert (run_dir / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_evaluate_render_plot(run_dir, tmp_path, capsys):
    out = tmp_path / "ev"
    args = ["--maps", "env1", "env2", "--agents", "3", "--episodes", "2", "--out", str(out)]
    rc = main(["evaluate", str(run_dir / "model.zip"), *args])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "maddpg: 3 agents, collision rate (Table 4)" in printed  # label from the run's config.yaml
    data = json.loads((out / "eval.json").read_text())
    assert [(m["map_name"], m["n_agents"]) for m in data["metrics"]] == [("env1", 3), ("env2", 3)]
    assert len(data["episodes"]) == 4
    gif = tmp_path / "ep.gif"
    render = ["render", str(run_dir), "--map", "env2", "--agents", "2", "--out", str(gif)]
    assert main([*render, "--set", "env.max_steps=8"]) == 0  # the run's config.yaml + an override
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    assert main(["plot", str(run_dir), "--out", str(tmp_path / "plots")]) == 0
    assert (tmp_path / "plots" / "critic_loss.png").is_file()
    assert (tmp_path / "plots" / "episode_reward.png").is_file()


def test_scripted_policies_evaluate_without_training(tmp_path, capsys):
    args = ["--maps", "env1", "--agents", "2", "--episodes", "3", "--config", QUICKSTART]
    args += ["--set", "env.max_steps=30", "--set", "eval.start_target_range=[1, 3]", "--out"]
    assert main(["evaluate", "astar", *args, str(tmp_path / "a")]) == 0
    assert main(["evaluate", "random", *args, str(tmp_path / "r")]) == 0
    with (tmp_path / "a" / "eval_summary.csv").open() as fh:
        astar = next(csv.DictReader(fh))
    with (tmp_path / "r" / "eval_summary.csv").open() as fh:
        rand = next(csv.DictReader(fh))
    # on the open map with short ranges the expert alone gets everyone home; random does not
    assert float(astar["on_target_share"]) == 1.0
    assert float(rand["on_target_share"]) < 1.0


def test_yield_guide_evaluates_without_collisions(tmp_path):
    args = ["--maps", "env2", "--agents", "6", "--episodes", "10", "--config", QUICKSTART]
    args += ["--set", "env.max_steps=100", "--set", "eval.start_target_range=[4, 14]", "--out"]
    summary = {}
    for name in ("astar", "yield"):
        assert main(["evaluate", name, *args, str(tmp_path / name)]) == 0
        with (tmp_path / name / "eval_summary.csv").open() as fh:
            summary[name] = next(csv.DictReader(fh))
    # same episodes: the blind expert pushes into other agents, the yield guide never does
    assert float(summary["astar"]["agent_collision_rate"]) > 0.1
    assert float(summary["yield"]["agent_collision_rate"]) == 0.0
    assert float(summary["yield"]["success_rate"]) > float(summary["astar"]["success_rate"])


def test_bad_input_is_a_clear_error(tmp_path, capsys):
    assert main(["train", "--config", QUICKSTART, "--set", "train.n_env=2"]) == 2
    err = capsys.readouterr().err
    assert "train.n_env: unknown key 'n_env'; allowed keys: total_timesteps, n_envs" in err
    assert main(["evaluate", str(tmp_path / "nope.zip")]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["render", "astar", "--out", str(tmp_path / "x.jpg")]) == 2
    assert "--out must end in .png or .gif, got" in capsys.readouterr().err
    assert main(["plot", str(tmp_path)]) == 2
    assert "no training log" in capsys.readouterr().err


def test_help_lists_the_commands():
    out = subprocess.run(
        [sys.executable, "-m", "sb3_mapf", "--help"], capture_output=True, text=True, check=True
    )
    for name in ("train", "evaluate", "render", "plot", "benchmark"):
        assert name in out.stdout


@pytest.mark.slow
def test_benchmark_tiny(tmp_path, capsys):
    results = tmp_path / "RESULTS.md"
    args = ["benchmark", "--config", QUICKSTART, "--out-dir", str(tmp_path / "b"), "--results", str(results)]
    sets = [
        "benchmark.methods=[astar, random, ppo, ddpg]",
        "benchmark.seeds=[0, 1]",
        "env.n_agents=2",
        "eval.maps=[env1]",
        "eval.agents=[2]",
        "eval.start_target_range=[1, 3]",
        "benchmark.method_kwargs={ppo: {n_steps: 32, batch_size: 64, n_epochs: 1}}",
        "train.total_timesteps=256",
        "algo.learning_starts=128",
        "algo.batch_size=32",
        "env.max_steps=30",
        "eval.episodes=2",
        "train.verbose=0",
        "train.progress_bar=false",
        "train.checkpoint_freq=0",
    ]
    args += [arg for item in sets for arg in ("--set", item)]
    assert main(args) == 0
    page = results.read_text()
    assert "Budget per learned method and seed: 256 agent-steps (= 128 env steps of 2 agents)" in page
    for label in ("A* expert (scripted)", "random", "PPO, shared (SuperSuit)", "DDPG, independent critic"):
        assert f"| {label} |" in page
    assert "| A* expert (scripted) | 100.0 % |" in page  # success on env1, evaluated once
    assert " ± " in page  # two seeds -> mean ± std
    assert "Paper, Table 4" in page and "| env5 | 18 % | 18 % | 19 % | 20 % |" in page
    data = json.loads((tmp_path / "b" / "results.json").read_text())
    assert set(data["results"]) == {"astar", "random", "ppo", "ddpg"}
    assert set(data["results"]["ddpg"]) == {"0", "1"} and set(data["results"]["astar"]) == {"0"}
