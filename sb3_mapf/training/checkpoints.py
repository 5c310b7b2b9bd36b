"""Crash-safe checkpoints of a training run: their files, writing, checking and pruning (resuming from one:
:mod:`sb3_mapf.training.resume`; the callback that writes them: :mod:`sb3_mapf.training.checkpoint_callback`).

A checkpoint at ``model.num_timesteps = T`` is a directory ``checkpoints/step_<T, 12 digits>/``::

    model.zip           the SB3 model: policy, target networks, both optimizers, counters, _last_obs
                        (with its plain description: loads without unpickling, see maddpg.model_file)
    replay_buffer.npz   the joint replay buffer (model.save_replay_buffer: arrays and settings)
    state.npz           RNG states, the env copies' states, VecMonitor counters, callback states
                        (sb3_mapf.training.resume_state, plain data)
    manifest.json       written last: size and SHA-256 of the three files; marks the checkpoint complete

**No code in the files.** None of the four is a pickle, so resuming from a checkpoint someone else
wrote runs none of their code. Checkpoints of format 1 (older versions) hold ``state.pkl`` and
``replay_buffer.pkl``; they load only with ``trust_pickle=True`` (``sb3-mapf train --resume RUN_DIR
--trust-pickle``), because unpickling runs whatever the file says. The SHA-256 in the manifest
detects files damaged on disk, not files replaced on purpose.

**Atomic.** Every file is written with :func:`~sb3_mapf.training.atomic.atomic_write` (temporary
file, ``fsync``, ``os.replace``, directory ``fsync``) and the manifest is the last file written. A
kill at any moment therefore leaves either a complete checkpoint or a directory without a valid
manifest, which :func:`latest_checkpoint` skips (it also re-hashes the files, so a checkpoint
corrupted later on disk is skipped too). The ``keep_last`` newest good checkpoints are kept; older
ones lose their manifest first, then their files.

**When.** :class:`~sb3_mapf.training.checkpoint_callback.CheckpointCallback` saves at the *start of
a rollout* (and at the end of training), the one point of SB3's loop where the env, ``_last_obs``,
the buffer and the networks agree: the previous rollout is stored and trained on, the next step
has not been taken. (SB3's ``on_step`` runs after ``env.step`` but before the transition is
stored.) SIGINT and SIGTERM set a flag; the next rollout start saves a checkpoint and raises
:class:`TrainingInterrupted`; a second signal interrupts at once.

**What is restored bit-exactly** (checked by ``tests/test_checkpoints.py``: an interrupted and
resumed run ends with the same parameters as an uninterrupted one):

* model parameters, target networks, Adam states, ``num_timesteps``, ``_n_updates``,
  ``_episode_num``, the episode-statistics window, ``_last_obs`` (SB3's own ``save``);
* the replay buffer, including its write position and time-out bookkeeping;
* the global RNGs and the spaces' RNGs, every env copy mid-episode, VecMonitor's running returns
  and lengths (:mod:`sb3_mapf.training.resume_state`);
* the state of stateful callbacks (the curriculum's episode count).

**What is not:** an SB3 ``ActionNoise`` is reset by every ``learn`` call (Gaussian noise has no
state; Ornstein-Uhlenbeck noise restarts); wall-clock values (``time/fps``, the Monitor's ``t``);
the logger's values recorded since the last dump. If an env's state is not plain data (a ``human``
render window, a custom env holding a handle), the checkpoint stores no env state: on resume the
envs start new episodes and the replay buffer's open episodes end as time-outs (bootstrapped from
their stored next observation), which is correct for learning but not bit-exact.

Test hook: ``SB3_MAPF_CHECKPOINT_PAUSE=<phase>:<seconds>[:<min T>]`` makes the writer print
``CHECKPOINT_PAUSE <phase> <T>`` to stderr and sleep at ``phase`` (``model``, ``replay_buffer``,
``state``: the temporary file is written but not yet in place; ``manifest``: all files are in
place, the manifest is not written), for checkpoints at ``T >= min T``, so that a test can kill
the process there deterministically.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import signal
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_mapf.maddpg.model_file import TRUST_HINT
from sb3_mapf.plain_data import PlainDataError
from sb3_mapf.training.atomic import TMP_GLOB, atomic_write, file_digest, fsync_dir
from sb3_mapf.training.resume_state import (
    capture_env_state,
    capture_rng_state,
    read_state,
    write_state,
)
from sb3_mapf.untrusted import MAX_JSON_BYTES, quote

__all__ = [
    "Checkpoint",
    "CheckpointError",
    "TrainingInterrupted",
    "latest_checkpoint",
    "list_checkpoints",
    "prune_checkpoints",
    "save_checkpoint",
    "verify_checkpoint",
]

FORMAT_VERSION = 2
MANIFEST = "manifest.json"
MODEL_FILE = "model.zip"
BUFFER_FILE = "replay_buffer.npz"
STATE_FILE = "state.npz"
#: The files of each checkpoint format this version reads (1: pickles, read only when trusted).
FORMAT_FILES = {
    1: {"model": MODEL_FILE, "buffer": "replay_buffer.pkl", "state": "state.pkl"},
    2: {"model": MODEL_FILE, "buffer": BUFFER_FILE, "state": STATE_FILE},
}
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
    def format(self) -> int:
        return int(self.manifest["format"])

    @property
    def model_path(self) -> Path:
        return self.path / FORMAT_FILES[self.format]["model"]

    @property
    def buffer_path(self) -> Path:
        return self.path / FORMAT_FILES[self.format]["buffer"]

    @property
    def state_path(self) -> Path:
        return self.path / FORMAT_FILES[self.format]["state"]

    @property
    def needs_pickle(self) -> bool:
        """Written by an older version as pickles (loading them can run code)."""
        return self.format == 1

    def load_state(self, trust_pickle: bool = False) -> dict[str, Any]:
        """The saved RNG, env and callback states.

        :param trust_pickle: allow a format-1 ``state.pkl`` to be unpickled
        :raises CheckpointError: an unreadable state file, or a pickle without ``trust_pickle``
        """
        if self.needs_pickle:
            self._refuse_pickle(trust_pickle)
            with self.state_path.open("rb") as fh:
                state = pickle.load(fh)  # only with trust_pickle, see _refuse_pickle
            if not isinstance(state, dict) or "rng" not in state:
                raise CheckpointError(f"{self.state_path}: not a checkpoint state")
            if state.get("env") is not None:  # format 1 pickled each env copy's __dict__ on its own
                state["env"]["copies"] = [pickle.loads(blob) for blob in state["env"]["copies"]]
            return state
        try:
            return read_state(self.state_path)
        except PlainDataError as exc:
            raise CheckpointError(f"{self.state_path}: unreadable state ({exc})") from None

    def _refuse_pickle(self, trust_pickle: bool) -> None:
        if not trust_pickle:
            files = FORMAT_FILES[self.format]
            raise CheckpointError(
                f"{self.path}: an older checkpoint whose {files['state']} and {files['buffer']} are pickles; "
                f"{TRUST_HINT}"
            )


# --------------------------------------------------------------------------- finding checkpoints


def _pause(phase: str, num_timesteps: int) -> None:
    """The test hook of the module docstring."""
    spec = os.environ.get(PAUSE_ENV)
    if not spec:
        return
    want, seconds, min_step = ([*spec.split(":"), "", ""])[:3]
    if want == phase and num_timesteps >= int(min_step or 0):
        print(f"CHECKPOINT_PAUSE {phase} {num_timesteps}", file=sys.stderr, flush=True)
        time.sleep(float(seconds or 60))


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
        if manifest_path.stat().st_size > MAX_JSON_BYTES:
            raise ValueError(f"larger than {MAX_JSON_BYTES} bytes")
        manifest = json.loads(manifest_path.read_text())
        files = manifest["files"]
        num_timesteps = int(manifest["num_timesteps"])
        if not isinstance(files, dict) or not all(
            isinstance(entry, dict)
            and isinstance(entry.get("size"), int)
            and isinstance(entry.get("sha256"), str)
            for entry in files.values()
        ):
            raise ValueError("'files' is not a mapping of names to sizes and digests")
    except (ValueError, KeyError, TypeError, RecursionError, UnicodeDecodeError) as exc:
        raise CheckpointError(
            f"{manifest_path}: unreadable manifest ({type(exc).__name__}: {quote(str(exc))})"
        ) from None
    version = manifest.get("format")
    if type(version) is not int or version not in FORMAT_FILES:  # a crafted one may be unhashable
        raise CheckpointError(
            f"{manifest_path}: format {quote(version)}, this version reads {sorted(FORMAT_FILES)}"
        )
    for name in FORMAT_FILES[manifest["format"]].values():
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
        fsync_dir(path)
        shutil.rmtree(path, ignore_errors=True)
        removed.append(path)
    return removed


# --------------------------------------------------------------------------- save / load


def save_checkpoint(
    model: BaseAlgorithm,
    directory: str | Path,
    stateful: dict[str, Any] | None = None,
    keep_last: int | None = 3,
    env_state: bool = True,
) -> Checkpoint:
    """Write a complete checkpoint of ``model`` (call it where the model's state is consistent, see above).

    :param model: an off-policy SB3 model (its replay buffer is saved too)
    :param directory: the checkpoints directory
    :param stateful: name -> object with ``state_dict()`` (e.g. the curriculum callback)
    :param keep_last: prune to this many good checkpoints afterwards (``None``: keep all)
    :param env_state: store the env copies mid-episode; ``False`` (a checkpoint written after a crash,
        when the envs may be mid-step) makes a resumed run start new episodes and mark the buffer's
        open episodes as time-outs, as for an env that cannot be stored
    :return: the verified checkpoint
    """
    num_timesteps = int(model.num_timesteps)
    path = checkpoint_dir(directory, num_timesteps)
    path.mkdir(parents=True, exist_ok=True)
    (path / MANIFEST).unlink(missing_ok=True)  # re-saving a step: invalid until rewritten
    for stale in path.glob(TMP_GLOB):  # left by a writer that was killed
        stale.unlink(missing_ok=True)
    fsync_dir(Path(directory))

    def pause(phase: str) -> Callable[[], None]:
        return lambda: _pause(phase, num_timesteps)

    state = {
        "num_timesteps": num_timesteps,
        "rng": capture_rng_state(model),
        "env": capture_env_state(model.get_env()) if env_state and model.get_env() is not None else None,
        "callbacks": {name: obj.state_dict() for name, obj in (stateful or {}).items()},
    }
    atomic_write(path / MODEL_FILE, model.save, pause("model"))
    atomic_write(path / BUFFER_FILE, model.save_replay_buffer, pause("replay_buffer"))
    atomic_write(path / STATE_FILE, lambda fh: write_state(fh, state), pause("state"))
    files = {}
    for name in FORMAT_FILES[FORMAT_VERSION].values():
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
