"""Resuming a run: a checkpoint loaded onto a freshly built env, the rest of its state applied in order,
and the run's ``progress.csv`` continued (the files and their writing: :mod:`sb3_mapf.training.checkpoints`).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from sb3_mapf.models.loading import load
from sb3_mapf.training.checkpoints import Checkpoint, CheckpointError, latest_checkpoint, list_checkpoints
from sb3_mapf.training.resume_state import EnvStateMismatch, restore_env_state, restore_rng_state

__all__ = ["Restored", "continue_csv_log", "load_checkpoint", "resume_model"]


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
    checkpoint: Checkpoint,
    cls: type[BaseAlgorithm],
    env: VecEnv,
    device: str | th.device = "auto",
    trust_pickle: bool = False,
) -> Restored:
    """Load a checkpoint onto a freshly built training env of the same run.

    :param checkpoint: from :func:`latest_checkpoint`
    :param cls: the run's algorithm class (``MADDPG``, ``MATD3``): the model file must hold one
    :param env: a vec env built as the run's config says (same copies and agents)
    :param device: torch device
    :param trust_pickle: allow a format-1 checkpoint's pickles (and a model file that needs
        unpickling) to be loaded; unpickling runs whatever code the files hold
    :raises CheckpointError: when the files do not fit ``cls`` or ``env``, cannot be read, or need
        unpickling without ``trust_pickle``
    """
    state = checkpoint.load_state(trust_pickle)
    exact_env = state["env"] is not None
    try:
        model = load(
            checkpoint.model_path,
            env=env,
            device=device,
            force_reset=not exact_env,
            trust_pickle=trust_pickle,
            algorithm=cls,
        )
    except (ValueError, KeyError, TypeError, RuntimeError) as exc:
        raise CheckpointError(
            f"{checkpoint.model_path}: cannot load as {cls.__name__} on this env ({exc})"
        ) from exc
    try:
        model.load_replay_buffer(checkpoint.buffer_path, trust_pickle=trust_pickle)
    except ValueError as exc:
        raise CheckpointError(f"{checkpoint.buffer_path}: cannot load the replay buffer ({exc})") from exc
    if exact_env:
        try:
            restore_env_state(env, state["env"])
        except EnvStateMismatch as exc:
            raise CheckpointError(f"{checkpoint.path}: {exc}") from None
    else:
        model.replay_buffer.truncate_last_trajectory()
        if model.seed is not None:  # new episodes, not a replay of the run's first ones
            env.seed(int(model.seed) + checkpoint.num_timesteps)
    return Restored(model, checkpoint, state, exact_env)


def resume_model(
    config: Any, run_dir: str | Path, env: VecEnv, cls: type[BaseAlgorithm], trust_pickle: bool = False
) -> Restored:
    """The model of a run, restored from the newest good checkpoint in ``run_dir/checkpoints``.

    :param config: the run's :class:`~sb3_mapf.config.ExperimentConfig`
    :param run_dir: the run directory
    :param env: the training env built from ``config``
    :param cls: the config's algorithm class
    :param trust_pickle: see :func:`load_checkpoint`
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
    restored = load_checkpoint(checkpoint, cls, env, device=config.algo.device, trust_pickle=trust_pickle)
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
