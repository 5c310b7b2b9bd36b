"""Which config settings a resumed run can change, and applying them.

A resumed run continues the saved model, buffer and env copies, so most settings are fixed by
what was saved: the networks (``algo.actor_net``), the env (``env.max_steps`` lives in the saved
env state), the curriculum's stages, the seed, the team. Changing one of those with
``sb3-mapf train --resume RUN_DIR --set KEY=VALUE`` would leave the run doing the old thing under
a ``config.yaml`` that says the new one, so :func:`check_resume_config` refuses it, naming the key.

What can change (:data:`RESUMABLE`): how long and how often (``train.total_timesteps``,
``train.checkpoint_freq``), what is logged (``train.log_interval``, ``train.loggers``,
``train.progress_bar``, ``train.verbose``), where it runs (``train.torch_threads``,
``train.num_cpus``, ``algo.device``), the learning rate (``algo.learning_rate``: set on both
optimizers from the next update on, by :func:`apply_resume_settings`), and what happens after
training (the ``eval``, ``render`` and ``benchmark`` sections).
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_mapf.config import ConfigError, ExperimentConfig

__all__ = ["RESUMABLE", "apply_resume_settings", "changed_settings", "check_resume_config"]

#: Settings (and whole sections) that ``--resume --set`` may change.
RESUMABLE = (
    "train.total_timesteps",
    "train.checkpoint_freq",
    "train.log_interval",
    "train.loggers",
    "train.progress_bar",
    "train.verbose",
    "train.torch_threads",
    "train.num_cpus",
    "algo.device",
    "algo.learning_rate",
    "eval",
    "render",
    "benchmark",
)


def _flatten(value: Any, prefix: str, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _flatten(item, f"{prefix}.{key}" if prefix else str(key), out)
    elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        out[f"{prefix}.length"] = len(value)
        for i, item in enumerate(value):
            _flatten(item, f"{prefix}.{i}", out)
    else:
        out[prefix] = value


def changed_settings(saved: ExperimentConfig, new: ExperimentConfig) -> list[str]:
    """Dotted keys whose values differ between two configs (list items of sections by index)."""
    a: dict[str, Any] = {}
    b: dict[str, Any] = {}
    _flatten(saved.model_dump(mode="json"), "", a)
    _flatten(new.model_dump(mode="json"), "", b)
    return sorted(k for k in a.keys() | b.keys() if a.get(k, None) != b.get(k, None) or (k in a) != (k in b))


def _resumable(key: str) -> bool:
    return any(key == p or key.startswith(p + ".") for p in RESUMABLE)


def check_resume_config(saved: ExperimentConfig, new: ExperimentConfig) -> list[str]:
    """The settings a resume changes; all must be in :data:`RESUMABLE`.

    :raises ConfigError: naming every changed key that a resumed run cannot apply
    """
    changed = changed_settings(saved, new)
    fixed = [k for k in changed if not _resumable(k)]
    if saved.algo.learning_rate is not None and new.algo.learning_rate is None:
        fixed.append("algo.learning_rate (cannot be unset)")
    if fixed:
        raise ConfigError(
            f"cannot change {', '.join(fixed)} when resuming: the saved model, buffer and env state fix "
            f"{'it' if len(fixed) == 1 else 'them'}; start a new run (--overwrite or another --run-dir) "
            f"instead. A resume can change: {', '.join(RESUMABLE)}"
        )
    return changed


def apply_resume_settings(model: BaseAlgorithm, config: ExperimentConfig) -> None:
    """Put the resumable settings that live in the model into it (the learning rate)."""
    if config.algo.learning_rate is not None and config.algo.learning_rate != model.learning_rate:
        model.learning_rate = config.algo.learning_rate
        model._setup_lr_schedule()  # SB3 sets every optimizer's lr from the schedule before each update
