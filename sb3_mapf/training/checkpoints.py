"""Periodic checkpoints of a training run: the model and the state of stateful callbacks.

Everything about checkpoint files lives here, so that making them atomic and resumable
(issue 6) changes one module. A checkpoint at ``num_timesteps = T`` is
``checkpoints/step_T.zip`` (the SB3 model) plus ``checkpoints/step_T.json`` (the state of
every callback that has ``state_dict``, e.g. the curriculum, keyed by its name).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["CheckpointCallback", "checkpoint_paths", "latest_checkpoint"]


def checkpoint_paths(directory: str | Path, num_timesteps: int) -> tuple[Path, Path]:
    """The model and state paths of the checkpoint at ``num_timesteps``."""
    directory = Path(directory)
    return directory / f"step_{num_timesteps}.zip", directory / f"step_{num_timesteps}.json"


def latest_checkpoint(directory: str | Path) -> tuple[Path, Path] | None:
    """The newest checkpoint in ``directory`` (by step count), or ``None``."""
    steps = [int(p.stem.split("_", 1)[1]) for p in Path(directory).glob("step_*.zip") if p.stem[5:].isdigit()]
    return checkpoint_paths(directory, max(steps)) if steps else None


class CheckpointCallback(BaseCallback):
    """Save the model (and the stateful callbacks) every ``save_freq`` timesteps of ``learn``.

    :param save_freq: period in ``model.num_timesteps`` units (what ``learn(total_timesteps)`` counts)
    :param directory: where the checkpoints go
    :param stateful: name -> object with ``state_dict()`` saved beside the model
    :param verbose: 1 prints every save
    """

    def __init__(
        self, save_freq: int, directory: str | Path, stateful: dict[str, Any] | None = None, verbose: int = 0
    ) -> None:
        super().__init__(verbose)
        if save_freq < 1:
            raise ValueError(f"save_freq must be >= 1, got {save_freq}")
        self.save_freq = save_freq
        self.directory = Path(directory)
        self.stateful = dict(stateful or {})
        self._last_saved = 0
        self.saved: list[Path] = []

    def _on_training_start(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        self._last_saved = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last_saved >= self.save_freq:
            self.save()
        return True

    def save(self) -> Path:
        """Write a checkpoint now; returns the model path."""
        model_path, state_path = checkpoint_paths(self.directory, self.num_timesteps)
        self.model.save(model_path)
        state = {"num_timesteps": self.num_timesteps, **{k: v.state_dict() for k, v in self.stateful.items()}}
        state_path.write_text(json.dumps(state))
        self._last_saved = self.num_timesteps
        self.saved.append(model_path)
        if self.verbose:
            print(f"checkpoint: {model_path}")
        return model_path
