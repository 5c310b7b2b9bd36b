"""A real ``sb3-mapf train`` process killed with SIGKILL (mid checkpoint write and at a random time),
interrupted with Ctrl-C, resumed each time: the run still ends at the planned step count with every
transition in the buffer exactly once, and the final model loads."""

from __future__ import annotations

import csv
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sb3_mapf.maddpg.buffers import JointReplayBuffer
from sb3_mapf.training.checkpoints import PAUSE_ENV, latest_checkpoint, list_checkpoints

ROOT = Path(__file__).resolve().parents[1]
TOTAL, FREQ, N_ENVS, N_AGENTS = 2400, 400, 2, 2
SLOTS = N_ENVS * N_AGENTS
SETTINGS = [
    f"train.total_timesteps={TOTAL}",
    f"train.checkpoint_freq={FREQ}",
    f"train.n_envs={N_ENVS}",
    f"env.n_agents={N_AGENTS}",
    "algo.learning_starts=200",
    "algo.batch_size=32",
    "algo.buffer_size=4000",
    "env.max_steps=30",
    "train.progress_bar=false",
    "train.verbose=0",
    "train.loggers=[csv]",
    "train.log_interval=1",
    "algo.device=cpu",
    "curriculum.stages.0.episodes=6",
    "eval.enabled=false",
    "render.enabled=false",
]


def _start(run_dir: Path, log: Path, resume: bool, pause: str | None = None) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "sb3_mapf.cli", "train"]
    if resume:
        cmd += ["--resume", str(run_dir)]
    else:
        cmd += ["--config", str(ROOT / "configs" / "quickstart.yaml"), "--run-dir", str(run_dir)]
        for item in SETTINGS:
            cmd += ["--set", item]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    env.pop(PAUSE_ENV, None)
    if pause is not None:
        env[PAUSE_ENV] = pause
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log.open("w"), stderr=subprocess.STDOUT)


def _wait_for(proc: subprocess.Popen, done, log: Path, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        if proc.poll() is not None:
            raise AssertionError(
                f"process ended (rc {proc.returncode}) before the expected point:\n{log.read_text()}"
            )
        if time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"timed out waiting:\n{log.read_text()}")
        time.sleep(0.05)


def _good_steps(ckpt_dir: Path) -> list[int]:
    return [s for s, p in list_checkpoints(ckpt_dir) if (p / "manifest.json").is_file()]


def _kill(proc: subprocess.Popen, signum: int = signal.SIGKILL) -> int:
    proc.send_signal(signum)
    return proc.wait(timeout=120)


def _buffer(checkpoint) -> object:
    return JointReplayBuffer.load(checkpoint.buffer_path, device="cpu")


def _snapshot(ckpt_dir: Path) -> tuple[int, object]:
    """The step and buffer of the checkpoint a resume is about to start from (later pruned from disk)."""
    checkpoint = latest_checkpoint(ckpt_dir, verbose=0)
    return checkpoint.num_timesteps, _buffer(checkpoint)


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_killed_and_resumed_training_finishes_with_every_step(tmp_path):
    rng = random.Random(6)
    run, ckpts, log = tmp_path / "run", tmp_path / "run" / "checkpoints", tmp_path / "log.txt"
    resumed_from = []

    # 1. fresh run, SIGKILL while the second checkpoint's buffer file is written (not yet renamed)
    proc = _start(run, log, resume=False, pause="replay_buffer:60:800")
    _wait_for(proc, lambda: "CHECKPOINT_PAUSE replay_buffer" in log.read_text(), log)
    assert _kill(proc) == -signal.SIGKILL
    step_800 = ckpts / "step_000000000800"
    assert (step_800 / "model.zip").is_file() and not (step_800 / "manifest.json").exists()
    assert list(step_800.glob(".replay_buffer.npz.tmp-*")), "the kill should land inside the buffer write"
    assert _good_steps(ckpts) == [400]

    # 2. resume; SIGKILL after all files of a checkpoint are in place but before its manifest
    resumed_from.append(_snapshot(ckpts))
    proc = _start(run, log, resume=True, pause="manifest:60:1200")
    _wait_for(proc, lambda: "CHECKPOINT_PAUSE manifest" in log.read_text(), log)
    _kill(proc)
    assert _good_steps(ckpts) == [400, 800] and not (ckpts / "step_000000001200" / "manifest.json").exists()

    # 3. resume; SIGKILL at a random moment after the next checkpoint
    resumed_from.append(_snapshot(ckpts))
    proc = _start(run, log, resume=True)
    _wait_for(proc, lambda: max(_good_steps(ckpts)) > 800, log)
    time.sleep(rng.uniform(0.0, 1.5))
    _kill(proc)

    # 4. resume; Ctrl-C: a checkpoint is saved, the process says how to continue and exits with 130
    before = latest_checkpoint(ckpts, verbose=0)
    resumed_from.append(_snapshot(ckpts))
    if before.num_timesteps < TOTAL - FREQ:
        proc = _start(run, log, resume=True)
        _wait_for(proc, lambda: max(_good_steps(ckpts)) > before.num_timesteps, log)
        time.sleep(rng.uniform(0.0, 0.2))
        rc = _kill(proc, signal.SIGINT)
        if rc != 0:  # it may have finished first on a fast machine
            assert rc == 130, log.read_text()
            assert "interrupted by SIGINT" in log.read_text() and "--resume" in log.read_text()
            resumed_from.append(_snapshot(ckpts))

    # 5. resume to the end
    proc = _start(run, log, resume=True)
    assert proc.wait(timeout=300) == 0, log.read_text()

    info = json.loads((run / "train_info.json").read_text())
    assert info["num_timesteps"] == TOTAL
    final = latest_checkpoint(ckpts, verbose=0)
    assert final.num_timesteps == TOTAL
    buffer = _buffer(final)
    # one buffer row per vec-env step: every step exactly once, none lost to the kills, none twice
    assert (buffer.pos, buffer.full) == (TOTAL // SLOTS, False)
    assert len(resumed_from) >= 3
    for num_timesteps, saved in resumed_from:  # what each resume started from is still there, unchanged
        rows = saved.pos
        assert rows == num_timesteps // SLOTS
        for a, b in zip(saved.observations, buffer.observations, strict=True):
            np.testing.assert_array_equal(a[:rows], b[:rows])
        np.testing.assert_array_equal(saved.actions[:rows], buffer.actions[:rows])
        np.testing.assert_array_equal(saved.rewards[:rows], buffer.rewards[:rows])
    with (run / "progress.csv").open() as fh:
        steps = [int(float(r["time/total_timesteps"])) for r in csv.DictReader(fh)]
    # non-decreasing (SB3 itself writes one row per finished slot, so equal steps repeat): rows that a
    # killed process logged after its checkpoint would show up as a step going back
    assert steps == sorted(steps) and steps[-1] >= TOTAL - FREQ, "progress.csv has rows from killed processes"

    from sb3_mapf import MADDPG

    model = MADDPG.load(run / "model.zip", device="cpu")
    assert model.num_timesteps == TOTAL
    action, _ = model.predict(np.zeros((3, 279), dtype=np.float32), deterministic=True)
    assert action.shape == (3,)
    assert not list(ckpts.glob("*/.*.tmp-*")), "temporary files left behind"
