"""A run directory belongs to one run: reuse is refused (or explicitly overwritten), a second training
on it fails at once, and ``--resume --set`` applies what it can and refuses the rest by name."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch as th

from sb3_mapf.cli import main
from sb3_mapf.config import ConfigError, load_config
from sb3_mapf.training.checkpoints import PAUSE_ENV, list_checkpoints
from sb3_mapf.training.resume_config import changed_settings, check_resume_config
from sb3_mapf.training.run_dir import RunDirError, hold_run_dir
from sb3_mapf.training.train import train

th.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]
QUICKSTART = str(ROOT / "configs" / "quickstart.yaml")
RUN = [
    "train.checkpoint_freq=120", "train.n_envs=1", "env.n_agents=2", "algo.learning_starts=40",
    "algo.batch_size=16", "algo.buffer_size=1000", "algo.actor_net=[16]", "algo.critic_net=[16]",
    "env.max_steps=20", "train.progress_bar=false", "train.verbose=0", "train.loggers=[csv]",
    "algo.device=cpu", "curriculum.stages.0.episodes=4", "eval.enabled=false", "render.enabled=false",
]  # fmt: skip


def config(total: int, *more: str):
    return load_config(QUICKSTART, [*RUN, f"train.total_timesteps={total}", *more])


def steps(run: Path) -> list[int]:
    return [s for s, _ in list_checkpoints(run / "checkpoints")]


@pytest.fixture(scope="module")
def old_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("old") / "run"
    train(config(480), run)
    assert steps(run) == [240, 360, 480]
    return run


def test_a_fresh_run_into_a_used_directory_is_refused_or_overwritten(old_run, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(old_run, run)
    before = (run / "config.yaml").read_bytes()
    with pytest.raises(RunDirError, match=r"already holds a run .*--resume .*--overwrite"):
        train(config(240), run)
    assert steps(run) == [240, 360, 480] and (run / "config.yaml").read_bytes() == before
    argv = ["train", "--config", QUICKSTART, "--run-dir", str(run), "--set", "train.total_timesteps=240"]
    assert main(argv + sum((["--set", s] for s in RUN), [])) == 2
    assert "already holds a run" in capsys.readouterr().err
    # --overwrite: the old run's checkpoints are gone, so the new run's own ones are not pruned as
    # "older" and a later --resume continues the new model, not the old one
    train(config(240), run, overwrite=True)
    assert steps(run) == [120, 240]
    assert load_config(run / "config.yaml").train.total_timesteps == 240
    resumed = train(config(360), run, resume=True)
    assert resumed.num_timesteps == 360 and steps(run) == [120, 240, 360]


@pytest.mark.timeout(300)
def test_a_second_training_on_a_locked_run_dir_fails_at_once(tmp_path, capsys):
    run, log = tmp_path / "run", tmp_path / "log.txt"
    cmd = [sys.executable, "-m", "sb3_mapf.cli", "train", "--config", QUICKSTART, "--run-dir", str(run),
           "--set", "train.total_timesteps=480", *sum((["--set", s] for s in RUN), [])]  # fmt: skip
    env = {**os.environ, "OMP_NUM_THREADS": "1", PAUSE_ENV: "model:120"}  # holds the lock while paused
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log.open("w"), stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while "CHECKPOINT_PAUSE model" not in log.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        start = time.monotonic()
        assert main(["train", "--resume", str(run)]) == 2
        assert main(cmd[3:] + ["--overwrite"]) == 2
        assert time.monotonic() - start < 10  # at once, not after the other finished
        err = capsys.readouterr().err
        assert err.count(f"{run} is in use: another training holds its lock") == 2, err
        with pytest.raises(RunDirError, match="is in use"):
            with hold_run_dir(run, resume=True):
                pass
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    with hold_run_dir(run, resume=True):  # the OS released the dead process's lock
        pass


def test_changed_settings_are_named_by_key():
    saved = config(480)
    new = config(600, "algo.actor_net=[8]", "curriculum.stages.0.episodes=6", "eval.episodes=3")
    assert changed_settings(saved, new) == [
        "algo.actor_net", "curriculum.stages.0.episodes", "eval.episodes", "train.total_timesteps",
    ]  # fmt: skip
    assert check_resume_config(saved, config(600, "eval.episodes=3", "algo.learning_rate=0.5")) == [
        "algo.learning_rate", "eval.episodes", "train.total_timesteps",
    ]  # fmt: skip
    with pytest.raises(
        ConfigError, match=r"cannot change algo\.actor_net, curriculum\.stages\.0\.episodes when"
    ):
        check_resume_config(saved, new)


@pytest.mark.parametrize(
    "setting", ["algo.actor_net=[8]", "env.max_steps=5", "train.seed=3", "algo.gamma=0.5"]
)
def test_resume_refuses_a_setting_it_cannot_apply(old_run, tmp_path, capsys, setting):
    run = tmp_path / "run"
    shutil.copytree(old_run, run)
    before = (run / "config.yaml").read_bytes()
    assert main(["train", "--resume", str(run), "--set", setting, "--set", "train.total_timesteps=600"]) == 2
    assert f"cannot change {setting.split('=')[0]} when resuming" in capsys.readouterr().err
    assert (run / "config.yaml").read_bytes() == before  # no config that does not describe the run
    assert steps(run) == [240, 360, 480]


def test_resume_applies_total_timesteps_and_learning_rate(old_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(old_run, run)
    model = train(config(600, "algo.learning_rate=0.5"), run, resume=True)
    assert model.num_timesteps == 600
    for optimizer in (model.actor.optimizer, model.critic.optimizer):
        assert optimizer.param_groups[0]["lr"] == 0.5
    saved = load_config(run / "config.yaml")
    assert saved.algo.learning_rate == 0.5 and saved.train.total_timesteps == 600
