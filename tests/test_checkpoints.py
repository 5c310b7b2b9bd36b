"""Checkpoints: atomic files, manifest checks, pruning; a resumed run equals an uninterrupted one."""

from __future__ import annotations

import csv
import json
import os
import signal

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from toy_envs import ToyParallelEnv

from sb3_mapf import MADDPG, make_vec_env
from sb3_mapf.cli import main
from sb3_mapf.config import load_config, save_config
from sb3_mapf.maddpg.buffers import JointReplayBuffer
from sb3_mapf.training.atomic import atomic_write
from sb3_mapf.training.checkpoints import (
    MANIFEST,
    CheckpointError,
    TrainingInterrupted,
    latest_checkpoint,
    list_checkpoints,
    prune_checkpoints,
    save_checkpoint,
    verify_checkpoint,
)
from sb3_mapf.training.resume import load_checkpoint
from sb3_mapf.training.train import train

th.set_num_threads(1)  # 2 shared cores: oversubscribed threads make torch ~10x slower here

TINY_RUN = [
    "train.total_timesteps=800",
    "algo.learning_starts=160",
    "algo.batch_size=32",
    "algo.buffer_size=4000",
    "env.max_steps=30",
    "train.n_envs=2",
    "env.n_agents=2",  # 4 slots, one update per vec step: 200 and 800 are rollout starts
    "algo.train_freq=1",
    "train.checkpoint_freq=200",
    "train.log_interval=1",
    "train.progress_bar=false",
    "train.verbose=0",
    "train.loggers=[csv]",
    "algo.device=cpu",
    "curriculum.stages.0.episodes=4",
    "eval.enabled=false",
    "render.enabled=false",
]
QUICKSTART = os.path.join(os.path.dirname(__file__), "..", "configs", "quickstart.yaml")


def tiny_model(seed: int = 0) -> MADDPG:
    venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=seed, n_agents=3)
    model = MADDPG(
        "MlpPolicy",
        venv,
        batch_size=8,
        learning_starts=12,
        buffer_size=200,
        policy_kwargs=dict(net_arch=dict(pi=[8], qf=[8])),
        seed=seed,
        device="cpu",
    )
    model.learn(60)
    return model


# --------------------------------------------------------------------------- atomic writes


def test_atomic_write_replaces_or_keeps_old_content(tmp_path):
    path = tmp_path / "f.bin"
    atomic_write(path, lambda fh: fh.write(b"old"))

    def broken(fh):
        fh.write(b"partial new content")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(path, broken)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.bin"]  # no temporary file left behind
    atomic_write(path, lambda fh: fh.write(b"new"))
    assert path.read_bytes() == b"new"


# --------------------------------------------------------------------------- finding the good one


def test_latest_checkpoint_skips_incomplete_truncated_and_corrupted(tmp_path):
    model = tiny_model()
    saved = {}
    for step in (100, 200, 300, 400):
        model.num_timesteps = step
        saved[step] = save_checkpoint(model, tmp_path, keep_last=None)
    assert [s for s, _ in list_checkpoints(tmp_path)] == [100, 200, 300, 400]
    assert latest_checkpoint(tmp_path).num_timesteps == 400

    (saved[400].path / MANIFEST).unlink()  # killed before the manifest
    with open(saved[300].buffer_path, "r+b") as fh:  # truncated on disk
        fh.truncate(fh.seek(0, 2) // 2)
    data = bytearray(saved[200].model_path.read_bytes())  # one flipped byte, same size
    data[len(data) // 2] ^= 0xFF
    saved[200].model_path.write_bytes(bytes(data))

    with pytest.raises(CheckpointError, match="incomplete checkpoint"):
        verify_checkpoint(saved[400].path)
    with pytest.raises(CheckpointError, match=r"replay_buffer.npz: corrupted \(\d+ bytes"):
        verify_checkpoint(saved[300].path)
    with pytest.raises(CheckpointError, match="model.zip: corrupted"):
        verify_checkpoint(saved[200].path)
    with pytest.warns(UserWarning, match="skipping checkpoint"):
        best = latest_checkpoint(tmp_path)
    assert best.num_timesteps == 100 and best.path == saved[100].path
    (saved[100].path / MANIFEST).write_text("{not json")
    with pytest.warns(UserWarning):
        assert latest_checkpoint(tmp_path) is None


def test_prune_keeps_the_last_k_good_checkpoints(tmp_path):
    model = tiny_model()
    for step in (10, 20, 30, 40, 50):
        model.num_timesteps = step
        save_checkpoint(model, tmp_path, keep_last=None)
    (tmp_path / "step_000000000050" / MANIFEST).unlink()  # newest is incomplete: does not count
    removed = prune_checkpoints(tmp_path, keep_last=2)
    assert [p.name for p in removed] == ["step_000000000010", "step_000000000020"]
    assert [s for s, _ in list_checkpoints(tmp_path)] == [30, 40, 50]
    model.num_timesteps = 60
    save_checkpoint(model, tmp_path, keep_last=2)  # prunes after writing
    assert [s for s, _ in list_checkpoints(tmp_path)] == [40, 50, 60]  # 50: incomplete, newer than kept
    good = [s for s, p in list_checkpoints(tmp_path) if (p / MANIFEST).is_file()]
    assert good == [40, 60]
    with pytest.raises(ValueError, match="keep_last must be >= 1"):
        prune_checkpoints(tmp_path, keep_last=0)


def test_checkpoint_restores_buffer_counters_and_optimizers(tmp_path):
    model = tiny_model()
    checkpoint = save_checkpoint(model, tmp_path)
    venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=5, n_agents=3)
    restored = load_checkpoint(checkpoint, MADDPG, venv, device="cpu")
    new = restored.model
    assert restored.exact_env and new.num_timesteps == model.num_timesteps == 60
    assert new._n_updates == model._n_updates > 0
    old_buf, new_buf = model.replay_buffer, new.replay_buffer
    assert (new_buf.pos, new_buf.full) == (old_buf.pos, old_buf.full)
    for a, b in zip(old_buf.observations, new_buf.observations, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(old_buf.actions, new_buf.actions)
    np.testing.assert_array_equal(old_buf.rewards, new_buf.rewards)
    for name in ("actor", "critic"):
        a = getattr(model, name).optimizer.state_dict()["state"]
        b = getattr(new, name).optimizer.state_dict()["state"]
        assert a.keys() == b.keys() and all(th.equal(a[k]["exp_avg"], b[k]["exp_avg"]) for k in a)
    # the env copies are back mid-episode: same step counter and positions as when saved
    for slot in (0, 3):
        for name in ("t", "pos", "target"):
            saved = model.get_env().get_attr(name, indices=[slot])[0]
            np.testing.assert_array_equal(venv.get_attr(name, indices=[slot])[0], saved)
    assert venv.get_attr("pos", indices=[0])[0] is not venv.get_attr("pos", indices=[3])[0]


def test_wrong_algorithm_or_team_size_is_a_clear_error(tmp_path):
    checkpoint = save_checkpoint(tiny_model(), tmp_path)
    venv = make_vec_env(ToyParallelEnv, n_envs=2, n_agents=2)
    with pytest.raises(CheckpointError, match="cannot load as MADDPG on this env"):
        load_checkpoint(checkpoint, MADDPG, venv, device="cpu")


# --------------------------------------------------------------------------- the fallback


def test_truncate_last_trajectory_keeps_the_true_next_observation():
    from gymnasium import spaces

    buf = JointReplayBuffer(
        4, spaces.Box(-10, 10, (2,)), spaces.Discrete(3), device="cpu", n_envs=4, n_agents=2,
        optimize_memory_usage=True,
    )  # fmt: skip
    infos = [{} for _ in range(4)]
    obs0 = np.arange(8, dtype=np.float32).reshape(4, 2)
    obs1 = obs0 + 100
    # copy 0's episode ends at this step (a true termination), copy 1 is mid-episode
    buf.add(obs0, obs1, np.zeros((4, 3)), np.ones(4), np.array([1, 1, 0, 0]), infos)
    buf.truncate_last_trajectory()
    np.testing.assert_array_equal(buf.dones[0], [[1, 1], [1, 1]])
    np.testing.assert_array_equal(buf.timeouts[0], [[0, 0], [1, 1]])  # only the open episode is a time-out
    # the next add overwrites row 1 (copy 1's next observation); the stashed one survives
    buf.add(obs1 * 0 - 1, obs1 * 0 - 2, np.zeros((4, 3)), np.ones(4), np.zeros(4), infos)
    np.testing.assert_array_equal(buf._decode(buf.final_observations[(0, 1)]), obs1[2:4])
    samples = buf._get_samples(np.zeros(64, dtype=int))
    next_obs = samples.next_observations.numpy()
    for j in range(64):
        assert next_obs[j].tolist() in (obs1[0:2].tolist(), obs1[2:4].tolist())


# --------------------------------------------------------------------------- a whole run


class SignalAt(BaseCallback):
    """Sends a signal to this process once ``num_timesteps`` reaches ``at``."""

    def __init__(self, at: int, signum: int = signal.SIGINT) -> None:
        super().__init__()
        self.at, self.signum, self.sent = at, signum, False

    def _on_step(self) -> bool:
        if not self.sent and self.num_timesteps >= self.at:
            self.sent = True
            os.kill(os.getpid(), self.signum)
        return True


def _params(model) -> dict[str, th.Tensor]:
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


@pytest.mark.slow
def test_interrupted_and_resumed_run_is_identical_to_an_uninterrupted_one(tmp_path):
    config = load_config(QUICKSTART, TINY_RUN)
    straight = train(config, tmp_path / "straight")

    run = tmp_path / "interrupted"
    with pytest.raises(TrainingInterrupted) as info:
        train(config, run, callbacks=[SignalAt(500, signal.SIGTERM)])
    assert info.value.signum == signal.SIGTERM and info.value.exit_code == 143
    stopped_at = info.value.checkpoint.num_timesteps
    assert 500 <= stopped_at < 800 and not (run / "model.zip").exists()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # handlers put back
    resumed = train(config, run, resume=True)

    assert resumed.num_timesteps == straight.num_timesteps == 800
    assert resumed._n_updates == straight._n_updates
    a, b = _params(straight), _params(resumed)
    assert a.keys() == b.keys()
    for key in a:
        assert th.equal(a[key], b[key]), key
    for x, y in zip(straight.replay_buffer.observations, resumed.replay_buffer.observations, strict=True):
        np.testing.assert_array_equal(x, y)
    info_a = json.loads((tmp_path / "straight" / "train_info.json").read_text())
    info_b = json.loads((run / "train_info.json").read_text())
    assert info_a["curriculum"] == info_b["curriculum"]
    # progress.csv is one table: the rows before the checkpoint, then the resumed ones, no duplicates
    with (run / "progress.csv").open() as fh:
        steps = [int(float(r["time/total_timesteps"])) for r in csv.DictReader(fh)]
    with (tmp_path / "straight" / "progress.csv").open() as fh:
        straight_steps = [int(float(r["time/total_timesteps"])) for r in csv.DictReader(fh)]
    assert steps == straight_steps
    # checkpoints at 200, 400, the interrupt's, then still at 600 and 800; pruned to the last 3
    assert [s for s, _ in list_checkpoints(run / "checkpoints")] == sorted({stopped_at, 600, 800})[-3:]


def test_cli_resume_errors(tmp_path, capsys):
    assert main(["train", "--resume", str(tmp_path)]) == 2
    assert "no config.yaml there" in capsys.readouterr().err
    save_config(load_config(QUICKSTART, TINY_RUN), tmp_path / "config.yaml")
    assert main(["train", "--resume", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"cannot resume {tmp_path}: no complete checkpoint" in err
    assert main(["train", "--resume", str(tmp_path), "--config", QUICKSTART]) == 2
    assert "drop --config/--run-dir" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.skipif(not th.cuda.is_available(), reason="no CUDA device (torch.cuda.is_available())")
def test_a_run_trained_on_cuda_resumes_on_cpu(tmp_path):
    # the run trains on the GPU (replay samples and updates there), is interrupted, and goes on with
    # algo.device=cpu: every tensor of the checkpoint (weights, optimizer state) is mapped to the CPU
    config = load_config(QUICKSTART, [*TINY_RUN, "algo.device=cuda"])
    run = tmp_path / "run"
    with pytest.raises(TrainingInterrupted):
        train(config, run, callbacks=[SignalAt(500, signal.SIGTERM)])
    resumed = train(load_config(QUICKSTART, TINY_RUN), run, resume=True)
    assert resumed.num_timesteps == 800 and resumed.device.type == "cpu"
    assert {p.device.type for p in resumed.policy.parameters()} == {"cpu"}
    for optimizer in (resumed.actor.optimizer, resumed.critic.optimizer):
        for state in optimizer.state.values():
            assert {v.device.type for v in state.values() if isinstance(v, th.Tensor)} == {"cpu"}
    assert {t.device.type for t in resumed.replay_buffer.sample(4)} == {"cpu"}
