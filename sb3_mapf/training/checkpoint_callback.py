"""The callback that writes a run's checkpoints: every ``save_freq`` timesteps, at the end, and on
SIGINT/SIGTERM, at the start of a rollout (the one point of SB3's loop where env, ``_last_obs``,
buffer and networks agree; :mod:`sb3_mapf.training.checkpoints` says why).
"""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sb3_mapf.training.checkpoints import Checkpoint, TrainingInterrupted, save_checkpoint
from sb3_mapf.training.resume import Restored
from sb3_mapf.untrusted import DiskFullError

__all__ = ["CheckpointCallback"]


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

    def save_after_crash(self) -> Checkpoint | None:
        """After an exception inside ``learn``: keep what was learned since the last checkpoint.

        The envs may be mid-step, so their state is not stored (a resumed run starts new episodes).
        Returns ``None`` when nothing new was learned or the checkpoint itself fails (the original
        exception is what the user must see).
        """
        self._restore_handlers()
        if self.model is None or self.num_timesteps <= self._last_saved:
            return None
        try:
            return self.save(env_state=False)
        except DiskFullError:
            return None  # the disk is full: the user sees that once, from the write that failed first
        except Exception as exc:  # noqa: BLE001 - a second failure must not hide the first
            print(
                f"could not write a checkpoint after the failure: {type(exc).__name__}: {exc}",
                file=sys.stderr,
            )
            return None

    def _on_training_end(self) -> None:
        self._restore_handlers()
        if self._due():
            self.save()

    def save(self, env_state: bool = True) -> Checkpoint:
        """Write a checkpoint now (``env_state``: see :func:`save_checkpoint`)."""
        checkpoint = save_checkpoint(self.model, self.directory, self.stateful, self.keep_last, env_state)
        self._last_saved = self.num_timesteps
        self.saved.append(checkpoint)
        if self.verbose:
            print(f"checkpoint: {checkpoint.path}", flush=True)
        return checkpoint
