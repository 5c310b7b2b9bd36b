"""Crash-safe checkpoints of a training run, and resuming from them.

A checkpoint at ``model.num_timesteps = T`` is a directory ``checkpoints/step_<T, 12 digits>/``::

    model.zip           the SB3 model: policy, target networks, both optimizers, counters, _last_obs
    replay_buffer.pkl   the joint replay buffer (model.save_replay_buffer)
    state.pkl           RNG states, the env copies' states, VecMonitor counters, callback states
    manifest.json       written last: size and SHA-256 of the three files; marks the checkpoint complete

**Atomic.** Every file is written to a temporary file in the same directory, flushed with
``fsync`` and moved into place with ``os.replace`` (then the directory is ``fsync``-ed), and the
manifest is the last file written. A kill at any moment therefore leaves either a complete
checkpoint or a directory without a valid manifest, which :func:`latest_checkpoint` skips (it also
re-hashes the files, so a checkpoint corrupted later on disk is skipped too). The ``keep_last``
newest good checkpoints are kept; older ones lose their manifest first, then their files.

**When.** :class:`CheckpointCallback` saves at the *start of a rollout* (and at the end of
training), the one point of SB3's loop where the env, ``_last_obs``, the buffer and the networks
agree: the previous rollout is stored and trained on, the next step has not been taken. (SB3's
``on_step`` runs after ``env.step`` but before the transition is stored.) SIGINT and SIGTERM set a
flag; the next rollout start saves a checkpoint and raises :class:`TrainingInterrupted`; a second
signal interrupts at once.

**What is restored bit-exactly** (checked by ``tests/test_checkpoints.py``: an interrupted and
resumed run ends with the same parameters as an uninterrupted one):

* model parameters, target networks, Adam states, ``num_timesteps``, ``_n_updates``,
  ``_episode_num``, the episode-statistics window, ``_last_obs`` (SB3's own ``save``);
* the replay buffer, including its write position and time-out bookkeeping;
* the global RNGs of ``random``, ``numpy`` and ``torch`` (CPU and CUDA) and the spaces' RNGs;
* every env copy mid-episode: the PettingZoo env's whole state (positions, targets, counters, its
  episode RNG, a pending curriculum change) is pickled through the vec env's ``get_attr`` /
  ``set_attr`` channel, also with ``num_cpus > 1``; VecMonitor's running returns and lengths;
* the state of stateful callbacks (the curriculum's episode count).

**What is not:** an SB3 ``ActionNoise`` is reset by every ``learn`` call (Gaussian noise has no
state; Ornstein-Uhlenbeck noise restarts); wall-clock values (``time/fps``, the Monitor's ``t``);
the logger's values recorded since the last dump. If an env cannot be pickled (a ``human`` render
window, a custom env holding a handle), the checkpoint stores no env state: on resume the envs
start new episodes and the replay buffer's last transitions are marked as time-outs (bootstrapped
from their stored next observation), which is correct for learning but not bit-exact.

``state.pkl`` and ``replay_buffer.pkl`` are pickles: load checkpoints you wrote yourself only.

Test hook: ``SB3_MAPF_CHECKPOINT_PAUSE=<phase>:<seconds>[:<min T>]`` makes the writer print
``CHECKPOINT_PAUSE <phase> <T>`` to stderr and sleep at ``phase`` (``model``, ``replay_buffer``,
``state``: the temporary file is written but not yet in place; ``manifest``: all files are in
place, the manifest is not written), for checkpoints at ``T >= min T``, so that a test can kill
the process there deterministically.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import random
import shutil
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor

__all__ = [
    "Checkpoint",
    "CheckpointCallback",
    "CheckpointError",
    "TrainingInterrupted",
    "atomic_write",
    "capture_env_state",
    "capture_rng_state",
    "latest_checkpoint",
    "list_checkpoints",
    "load_checkpoint",
    "prune_checkpoints",
    "resume_model",
    "restore_env_state",
    "restore_rng_state",
    "save_checkpoint",
    "verify_checkpoint",
]

FORMAT_VERSION = 1
MANIFEST = "manifest.json"
MODEL_FILE = "model.zip"
BUFFER_FILE = "replay_buffer.pkl"
STATE_FILE = "state.pkl"
PAUSE_ENV = "SB3_MAPF_CHECKPOINT_PAUSE"
_PREFIX = "step_"


class CheckpointError(ValueError):
    """No usable checkpoint, or a checkpoint that does not fit the run; the message says which and why."""


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped by SIGINT/SIGTERM after saving a checkpoint (a ``KeyboardInterrupt``, so it stops
    studies and loops the way Ctrl-C does).

    :param signum: the signal number
    :param checkpoint: the checkpoint written before stopping (``None`` after a second signal)
    """

    def __init__(self, signum: int, checkpoint: Checkpoint | None) -> None:
        super().__init__(signal.Signals(signum).name, checkpoint)
        self.signum = signum
        self.checkpoint = checkpoint

    @property
    def exit_code(self) -> int:
        """The shell's convention for death by signal: 128 + signal number (130 for SIGINT)."""
        return 128 + int(self.signum)


@dataclass(frozen=True)
class Checkpoint:
    """A complete, verified checkpoint directory."""

    path: Path
    num_timesteps: int
    manifest: dict[str, Any] = field(repr=False)

    @property
    def model_path(self) -> Path:
        return self.path / MODEL_FILE

    @property
    def buffer_path(self) -> Path:
        return self.path / BUFFER_FILE

    @property
    def state_path(self) -> Path:
        return self.path / STATE_FILE

    def load_state(self) -> dict[str, Any]:
        """The content of ``state.pkl`` (RNGs, env states, callback states)."""
        with self.state_path.open("rb") as fh:
            return pickle.load(fh)


# --------------------------------------------------------------------------- atomic files


def _fsync_dir(path: Path) -> None:
    # makes the rename itself durable; not every platform can open a directory
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _pause(phase: str, num_timesteps: int) -> None:
    """The test hook of the module docstring."""
    spec = os.environ.get(PAUSE_ENV)
    if not spec:
        return
    want, seconds, min_step = ([*spec.split(":"), "", ""])[:3]
    if want == phase and num_timesteps >= int(min_step or 0):
        print(f"CHECKPOINT_PAUSE {phase} {num_timesteps}", file=sys.stderr, flush=True)
        time.sleep(float(seconds or 60))


def atomic_write(
    path: str | Path, write: Callable[[BinaryIO], None], pause: Callable[[], None] | None = None
) -> None:
    """Write a file so that ``path`` holds either its old content or the complete new one, never a part.

    :param path: the destination
    :param write: called with a binary file open on a temporary file in the same directory
        (same file system, so the final ``os.replace`` is atomic); it may close the file
    :param pause: called after the data is durable and before the rename (the test hook)
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with tmp.open("wb") as fh:
            write(fh)
        # ``write`` may have closed the file (SB3's zip writer does): fsync through a new descriptor
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        if pause is not None:
            pause()
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def file_digest(path: str | Path) -> tuple[int, str]:
    """Size in bytes and SHA-256 hex digest of a file."""
    digest = hashlib.sha256()
    size = 0
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
            size += len(block)
    return size, digest.hexdigest()


# --------------------------------------------------------------------------- finding checkpoints


def checkpoint_dir(directory: str | Path, num_timesteps: int) -> Path:
    """Where the checkpoint at ``num_timesteps`` lives (zero-padded so names sort by step)."""
    return Path(directory) / f"{_PREFIX}{int(num_timesteps):012d}"


def list_checkpoints(directory: str | Path) -> list[tuple[int, Path]]:
    """``(num_timesteps, path)`` of every checkpoint directory, complete or not, oldest first."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    found = []
    for path in directory.iterdir():
        digits = path.name[len(_PREFIX) :]
        if path.is_dir() and path.name.startswith(_PREFIX) and digits.isdigit():
            found.append((int(digits), path))
    return sorted(found)


def verify_checkpoint(path: str | Path) -> Checkpoint:
    """Check that a checkpoint directory is complete and intact.

    :raises CheckpointError: naming the directory and what is wrong (no manifest, unreadable
        manifest, missing file, size or hash mismatch)
    """
    path = Path(path)
    manifest_path = path / MANIFEST
    if not manifest_path.is_file():
        raise CheckpointError(f"{path}: incomplete checkpoint (no {MANIFEST}; the write was interrupted)")
    try:
        manifest = json.loads(manifest_path.read_text())
        files = manifest["files"]
        num_timesteps = int(manifest["num_timesteps"])
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{manifest_path}: unreadable manifest ({exc})") from None
    if manifest.get("format") != FORMAT_VERSION:
        raise CheckpointError(
            f"{manifest_path}: format {manifest.get('format')!r}, this version reads {FORMAT_VERSION}"
        )
    for name in (MODEL_FILE, BUFFER_FILE, STATE_FILE):
        if name not in files:
            raise CheckpointError(f"{manifest_path}: lists no {name}")
        file_path = path / name
        if not file_path.is_file():
            raise CheckpointError(f"{file_path}: missing")
        size, digest = file_digest(file_path)
        if size != files[name]["size"] or digest != files[name]["sha256"]:
            raise CheckpointError(
                f"{file_path}: corrupted ({size} bytes, sha256 {digest[:12]}…; the manifest says "
                f"{files[name]['size']} bytes, {files[name]['sha256'][:12]}…)"
            )
    return Checkpoint(path, num_timesteps, manifest)


def latest_checkpoint(directory: str | Path, verbose: int = 1) -> Checkpoint | None:
    """The newest complete and intact checkpoint in ``directory``, or ``None``.

    :param verbose: 1 warns about every newer checkpoint that was skipped, and why
    """
    for _, path in reversed(list_checkpoints(directory)):
        try:
            return verify_checkpoint(path)
        except CheckpointError as exc:
            if verbose:
                warnings.warn(f"skipping checkpoint: {exc}", stacklevel=2)
    return None


def prune_checkpoints(directory: str | Path, keep_last: int) -> list[Path]:
    """Delete all but the ``keep_last`` newest *good* checkpoints, and incomplete ones older than those.

    A manifest is deleted before the files it describes, so a crash while pruning never leaves a
    checkpoint that looks complete but is not.

    :return: the deleted directories
    """
    if keep_last < 1:
        raise ValueError(f"keep_last must be >= 1, got {keep_last}")
    entries = list_checkpoints(directory)
    good = [step for step, path in entries if (path / MANIFEST).is_file()]
    if len(good) <= keep_last:
        oldest_kept = good[0] if good else None
    else:
        oldest_kept = good[-keep_last]
    removed = []
    for step, path in entries:
        if oldest_kept is None or step >= oldest_kept:
            continue
        (path / MANIFEST).unlink(missing_ok=True)
        _fsync_dir(path)
        shutil.rmtree(path, ignore_errors=True)
        removed.append(path)
    return removed


# --------------------------------------------------------------------------- RNG and env state


def capture_rng_state(model: BaseAlgorithm | None = None) -> dict[str, Any]:
    """States of the global RNGs of ``random``, ``numpy``, ``torch`` (+ CUDA) and of the model's spaces."""
    state: dict[str, Any] = {
        "python": random.getstate(),
        "numpy": np.random.get_state(),  # noqa: NPY002 - SB3 and our algorithms draw from the global RNG
        "torch": th.get_rng_state(),
    }
    if th.cuda.is_available():
        state["torch_cuda"] = th.cuda.get_rng_state_all()
    if model is not None:
        for name in ("action_space", "observation_space"):
            space = getattr(model, name, None)
            rng = getattr(space, "_np_random", None)
            if rng is not None:
                state[name] = rng.bit_generator.state
    return state


def restore_rng_state(state: dict[str, Any], model: BaseAlgorithm | None = None) -> None:
    """Inverse of :func:`capture_rng_state`."""
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])  # noqa: NPY002
    th.set_rng_state(state["torch"])
    if "torch_cuda" in state and th.cuda.is_available():
        th.cuda.set_rng_state_all(state["torch_cuda"])
    if model is not None:
        for name in ("action_space", "observation_space"):
            space = getattr(model, name, None)
            if name in state and space is not None:
                space.seed(0)  # creates the generator, whose state is then replaced
                space._np_random.bit_generator.state = state[name]


def _unwrap(venv: VecEnv, cls: type) -> Any:
    env: Any = venv
    while True:
        if isinstance(env, cls):
            return env
        if not isinstance(env, VecEnvWrapper):
            return None
        env = env.venv


def _copy_slots(venv: VecEnv) -> list[int] | None:
    """The first slot of every env copy (one PettingZoo env per copy), or ``None`` for other vec envs."""
    try:
        n_agents = int(venv.n_agents)  # VecEnvWrapper.__getattr__ looks through the wrappers
    except (AttributeError, TypeError):
        return None
    return list(range(0, venv.num_envs, n_agents))


def capture_env_state(venv: VecEnv) -> dict[str, Any] | None:
    """Pickled state of every env copy (the PettingZoo env's ``__dict__``) and VecMonitor's counters.

    :return: ``None`` when a copy's state cannot be read or pickled (resume then starts new episodes)
    """
    slots = _copy_slots(venv)
    if slots is None:
        return None
    try:
        states = [
            pickle.dumps(d, protocol=pickle.HIGHEST_PROTOCOL)
            for d in venv.get_attr("__dict__", indices=slots)
        ]
    except Exception as exc:  # noqa: BLE001 - any env that cannot be pickled falls back to new episodes
        warnings.warn(
            f"the env state cannot be saved ({type(exc).__name__}: {exc}); a resumed run starts new episodes",
            stacklevel=3,
        )
        return None
    out: dict[str, Any] = {"slots": slots, "copies": states}
    monitor = _unwrap(venv, VecMonitor)
    if monitor is not None:
        out["monitor"] = {
            "episode_returns": monitor.episode_returns.copy(),
            "episode_lengths": monitor.episode_lengths.copy(),
            "episode_count": monitor.episode_count,
        }
    return out


def restore_env_state(venv: VecEnv, state: dict[str, Any] | None) -> bool:
    """Put the env copies back into the saved state. ``False`` (nothing changed) when there is none.

    :raises CheckpointError: when the vec env has a different number of copies than the saved one
    """
    if state is None:
        return False
    slots = _copy_slots(venv)
    if slots != state["slots"]:
        raise CheckpointError(
            f"the checkpoint holds {len(state['slots'])} env copies at slots {state['slots']}, the env has "
            f"{len(slots or [])}; resume with the run's own config (train.n_envs, env.n_agents)"
        )
    for slot, blob in zip(slots, state["copies"], strict=True):
        venv.set_attr("__dict__", pickle.loads(blob), indices=[slot])
    monitor = _unwrap(venv, VecMonitor)
    if monitor is not None and "monitor" in state:
        monitor.episode_returns = state["monitor"]["episode_returns"].copy()
        monitor.episode_lengths = state["monitor"]["episode_lengths"].copy()
        monitor.episode_count = state["monitor"]["episode_count"]
    return True


def mark_last_transitions_truncated(buffer: Any) -> None:
    """Mark the newest row of a :class:`~sb3_mapf.maddpg.buffers.JointReplayBuffer` as time-outs.

    Used when the envs restart their episodes on resume: the interrupted episodes end there, and
    their last next observation (stored in the following row with ``optimize_memory_usage``, which
    the first new step overwrites) is kept aside as the buffer does for real episode ends.
    """
    if not (buffer.full or buffer.pos > 0) or not hasattr(buffer, "final_observations"):
        return
    last = (buffer.pos - 1) % buffer.buffer_size
    if buffer.optimize_memory_usage:
        for copy in range(buffer.n_copies):
            if not buffer.dones[last, copy].any():
                buffer.final_observations[(last, copy)] = [
                    p[buffer.pos, copy].copy() for p in buffer.observations
                ]
    open_rows = buffer.dones[last] == 0
    buffer.timeouts[last][open_rows] = 1.0
    buffer.dones[last][open_rows] = 1.0


# --------------------------------------------------------------------------- save / load


def save_checkpoint(
    model: BaseAlgorithm,
    directory: str | Path,
    stateful: dict[str, Any] | None = None,
    keep_last: int | None = 3,
) -> Checkpoint:
    """Write a complete checkpoint of ``model`` (call it where the model's state is consistent, see above).

    :param model: an off-policy SB3 model (its replay buffer is saved too)
    :param directory: the checkpoints directory
    :param stateful: name -> object with ``state_dict()`` (e.g. the curriculum callback)
    :param keep_last: prune to this many good checkpoints afterwards (``None``: keep all)
    :return: the verified checkpoint
    """
    num_timesteps = int(model.num_timesteps)
    path = checkpoint_dir(directory, num_timesteps)
    path.mkdir(parents=True, exist_ok=True)
    (path / MANIFEST).unlink(missing_ok=True)  # re-saving a step: invalid until rewritten
    for stale in path.glob(".*.tmp-*"):  # left by a writer that was killed
        stale.unlink(missing_ok=True)
    _fsync_dir(Path(directory))

    def pause(phase: str) -> Callable[[], None]:
        return lambda: _pause(phase, num_timesteps)

    state = {
        "num_timesteps": num_timesteps,
        "rng": capture_rng_state(model),
        "env": capture_env_state(model.get_env()) if model.get_env() is not None else None,
        "callbacks": {name: obj.state_dict() for name, obj in (stateful or {}).items()},
    }
    atomic_write(path / MODEL_FILE, model.save, pause("model"))
    atomic_write(path / BUFFER_FILE, model.save_replay_buffer, pause("replay_buffer"))
    atomic_write(
        path / STATE_FILE, lambda fh: pickle.dump(state, fh, protocol=pickle.HIGHEST_PROTOCOL), pause("state")
    )
    files = {}
    for name in (MODEL_FILE, BUFFER_FILE, STATE_FILE):
        size, digest = file_digest(path / name)
        files[name] = {"size": size, "sha256": digest}
    _pause("manifest", num_timesteps)
    manifest = {
        "format": FORMAT_VERSION,
        "num_timesteps": num_timesteps,
        "algorithm": type(model).__name__,
        "env_state": "exact" if state["env"] is not None else "new episodes",
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "files": files,
    }
    atomic_write(path / MANIFEST, lambda fh: fh.write(json.dumps(manifest, indent=1).encode()))
    if keep_last is not None:
        prune_checkpoints(directory, keep_last)
    return Checkpoint(path, num_timesteps, manifest)


@dataclass
class Restored:
    """What :func:`load_checkpoint` gives back: the model on the env, and the state still to apply."""

    model: BaseAlgorithm
    checkpoint: Checkpoint
    state: dict[str, Any]
    exact_env: bool
    #: text of the run's ``progress.csv`` when resuming (read before the new logger truncates it)
    old_progress: str | None = None

    def restore_callbacks(self, stateful: dict[str, Any]) -> None:
        """Give each stateful callback its saved state (call before ``learn``)."""
        saved = self.state["callbacks"]
        for name, obj in stateful.items():
            if name not in saved:
                raise CheckpointError(
                    f"{self.checkpoint.path}: no saved state for {name!r} (the checkpoint has "
                    f"{sorted(saved)}); was the run's config changed?"
                )
            obj.load_state_dict(saved[name])

    def continue_log(self, logger: Any) -> int:
        """Keep the previous ``progress.csv`` rows up to the checkpoint (see :func:`continue_csv_log`)."""
        return continue_csv_log(logger, self.old_progress, self.checkpoint.num_timesteps)

    def restore_rng(self) -> None:
        """Put the global RNGs back (call last, right before the first step: see CheckpointCallback)."""
        restore_rng_state(self.state["rng"], self.model)


def load_checkpoint(
    checkpoint: Checkpoint, cls: type[BaseAlgorithm], env: VecEnv, device: str | th.device = "auto"
) -> Restored:
    """Load a checkpoint onto a freshly built training env of the same run.

    :param checkpoint: from :func:`latest_checkpoint`
    :param cls: the algorithm class (``MADDPG``, ``MATD3``)
    :param env: a vec env built as the run's config says (same copies and agents)
    :param device: torch device
    :raises CheckpointError: when the files do not fit ``cls`` or ``env``
    """
    state = checkpoint.load_state()
    exact_env = state["env"] is not None
    try:
        model = cls.load(checkpoint.model_path, env=env, device=device, force_reset=not exact_env)
    except (ValueError, KeyError, TypeError, RuntimeError) as exc:
        raise CheckpointError(
            f"{checkpoint.model_path}: cannot load as {cls.__name__} on this env ({exc})"
        ) from exc
    model.load_replay_buffer(checkpoint.buffer_path)
    if exact_env:
        restore_env_state(env, state["env"])
    else:
        mark_last_transitions_truncated(model.replay_buffer)
        if model.seed is not None:  # new episodes, not a replay of the run's first ones
            env.seed(int(model.seed) + checkpoint.num_timesteps)
    return Restored(model, checkpoint, state, exact_env)


def resume_model(config: Any, run_dir: str | Path, env: VecEnv, cls: type[BaseAlgorithm]) -> Restored:
    """The model of a run, restored from the newest good checkpoint in ``run_dir/checkpoints``.

    :param config: the run's :class:`~sb3_mapf.config.ExperimentConfig`
    :param run_dir: the run directory
    :param env: the training env built from ``config``
    :param cls: the config's algorithm class
    :raises CheckpointError: when there is no good checkpoint or it was written by another algorithm
    """
    directory = Path(run_dir) / "checkpoints"
    checkpoint = latest_checkpoint(directory)
    if checkpoint is None:
        found = len(list_checkpoints(directory))
        raise CheckpointError(
            f"cannot resume {run_dir}: no complete checkpoint in {directory} ({found} incomplete or "
            "damaged); start a new run instead (set train.checkpoint_freq to save checkpoints)"
        )
    saved_algo = checkpoint.manifest.get("algorithm")
    if saved_algo is not None and saved_algo != cls.__name__:
        raise CheckpointError(f"{checkpoint.path} holds a {saved_algo} model, the config says {cls.__name__}")
    restored = load_checkpoint(checkpoint, cls, env, device=config.algo.device)
    progress = Path(run_dir) / "progress.csv"
    restored.old_progress = progress.read_text() if progress.is_file() else None
    if config.train.verbose:
        kind = "exact" if restored.exact_env else "envs start new episodes"
        print(f"resuming from {checkpoint.path} at {checkpoint.num_timesteps} timesteps ({kind})", flush=True)
    return restored


# --------------------------------------------------------------------------- logger


def continue_csv_log(logger: Any, old_csv: str | None, num_timesteps: int) -> int:
    """Put the rows of a previous ``progress.csv`` up to ``num_timesteps`` back into a fresh CSV logger.

    SB3's CSV writer truncates its file when it opens it; a resumed run reads the old text first and
    calls this right after configuring its logger, so that ``progress.csv`` stays one continuous table
    (rows the killed process logged after the checkpoint are dropped: the resumed run logs those
    steps again).

    :param logger: the new SB3 logger
    :param old_csv: the previous file's text (``None``: nothing to keep)
    :param num_timesteps: the checkpoint's step count
    :return: the number of rows kept
    """
    import csv

    from stable_baselines3.common.logger import CSVOutputFormat

    writers = [f for f in getattr(logger, "output_formats", []) if isinstance(f, CSVOutputFormat)]
    if not writers or not old_csv:
        return 0
    with io.StringIO(old_csv) as text:
        reader = csv.reader(text)
        header = next(reader, None)
        rows = list(reader)
    if not header:
        return 0
    col = header.index("time/total_timesteps") if "time/total_timesteps" in header else None
    kept = [r for r in rows if col is None or (r[col] != "" and float(r[col]) <= num_timesteps)]
    writer = writers[0]
    writer.file.seek(0)
    writer.file.truncate()
    out = csv.writer(writer.file, lineterminator="\n")
    out.writerow(header)
    out.writerows(kept)
    writer.file.flush()
    writer.keys = list(header)
    return len(kept)


# --------------------------------------------------------------------------- the callback


class CheckpointCallback(BaseCallback):
    """Save a checkpoint every ``save_freq`` timesteps of ``learn``, at the end, and on SIGINT/SIGTERM.

    :param save_freq: period in ``model.num_timesteps`` units (what ``learn(total_timesteps)`` counts):
        a checkpoint at the first rollout start past every multiple of it; 0 saves only when
        interrupted by a signal
    :param directory: where the checkpoints go
    :param stateful: name -> object with ``state_dict()``/``load_state_dict()`` saved with the model
    :param keep_last: good checkpoints kept (older ones are deleted)
    :param handle_signals: save and stop on SIGINT/SIGTERM (only possible in the main thread)
    :param resume: what :func:`load_checkpoint` returned when resuming: its RNG states are put back
        at training start, after everything else that could draw random numbers
    :param verbose: 1 prints every save
    """

    def __init__(
        self,
        save_freq: int,
        directory: str | Path,
        stateful: dict[str, Any] | None = None,
        keep_last: int = 3,
        handle_signals: bool = True,
        resume: Restored | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if save_freq < 0:
            raise ValueError(f"save_freq must be >= 0 (0: only on interrupt), got {save_freq}")
        if keep_last < 1:
            raise ValueError(f"keep_last must be >= 1, got {keep_last}")
        self.save_freq = save_freq
        self.directory = Path(directory)
        self.stateful = dict(stateful or {})
        self.keep_last = keep_last
        self.handle_signals = handle_signals
        self.resume = resume
        self._last_saved = 0
        self._signal: int | None = None
        self._previous_handlers: dict[int, Any] = {}
        self.saved: list[Checkpoint] = []

    # -- signals -----------------------------------------------------------------------------------
    def _on_signal(self, signum: int, frame: Any) -> None:
        if self._signal is not None:  # asked twice: stop now (the atomic writes keep old checkpoints intact)
            self._restore_handlers()
            raise TrainingInterrupted(signum, None)
        self._signal = signum
        if self.verbose:
            print(
                f"{signal.Signals(signum).name}: saving a checkpoint at the next step, then stopping",
                flush=True,
            )

    def _install_handlers(self) -> None:
        if not self.handle_signals or threading.current_thread() is not threading.main_thread():
            return
        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous_handlers[signum] = signal.signal(signum, self._on_signal)

    def _restore_handlers(self) -> None:
        for signum, handler in self._previous_handlers.items():
            signal.signal(signum, handler)
        self._previous_handlers.clear()

    # -- SB3 hooks ---------------------------------------------------------------------------------
    def _on_training_start(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        self._last_saved = self.num_timesteps
        self._signal = None
        self._install_handlers()
        if self.resume is not None:
            self.resume.restore_rng()
            self.resume = None

    def _on_rollout_start(self) -> None:
        if self._signal is not None:
            signum = self._signal
            checkpoint = self.save()
            self._restore_handlers()
            raise TrainingInterrupted(signum, checkpoint)
        if self._due():
            self.save()

    def _due(self) -> bool:
        # at every multiple of save_freq crossed, so a resumed run keeps the original schedule
        period = self.save_freq
        return bool(period) and self.num_timesteps // period > self._last_saved // period

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self._restore_handlers()
        if self._due():
            self.save()

    def save(self) -> Checkpoint:
        """Write a checkpoint now."""
        checkpoint = save_checkpoint(self.model, self.directory, self.stateful, self.keep_last)
        self._last_saved = self.num_timesteps
        self.saved.append(checkpoint)
        if self.verbose:
            print(f"checkpoint: {checkpoint.path}", flush=True)
        return checkpoint
