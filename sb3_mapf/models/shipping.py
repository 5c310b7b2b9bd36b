"""Turning a trained run into a shipped model file: the inference copy, small and plain data.

A run's ``model.zip`` carries what only continued training needs: Adam's two moment estimates per
weight, target networks a ``tau`` step behind the online ones, and the last observations and episode
statistics of the training envs. :func:`ship` writes a copy without them: the optimizers' state is
empty (their settings stay), the target networks are the online networks and are stored once (the
tensors share storage, which ``torch.save`` writes once), and the rollout leftovers are not saved. The
copy loads like any model file (``sb3_mapf.load``, ``MADDPG.load``) and
acts exactly as the run's model; training it further restarts Adam from zero.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from sb3_mapf.models import HERE, get, sha256_of
from sb3_mapf.models.loading import CONFIG_FILE, MODEL_FILE, load

__all__ = ["inference_copy", "ship"]

#: Attributes of a model that only the running training loop uses (rebuilt by ``learn``).
ROLLOUT_LEFTOVERS = ["_last_obs", "_last_original_obs", "_last_episode_starts", "ep_info_buffer",
                     "ep_success_buffer"]  # fmt: skip


def inference_copy(model: Any, path: str | Path) -> None:
    """Save ``model`` (a loaded MADDPG/MATD3) to ``path`` without optimizer state, target-network copies
    or rollout leftovers. The model itself is changed (its optimizers forget their moments, its targets
    become its online networks): use it only to save.

    :param model: the model to ship
    :param path: the ``.zip`` to write
    """
    import torch as th

    policy = model.policy
    for optimizer in (policy.actor.optimizer, policy.critic.optimizer):
        optimizer.state.clear()
    with th.no_grad():
        for online, target in ((policy.actor, policy.actor_target), (policy.critic, policy.critic_target)):
            for param, target_param in zip(online.parameters(), target.parameters(), strict=True):
                target_param.data = param.data  # one storage: torch.save writes it once
    model.save(path, exclude=ROLLOUT_LEFTOVERS)


def ship(run: str | Path, name: str, out_dir: str | Path = HERE) -> dict[str, Any]:
    """Write the shipped files of registry entry ``name`` from a training run directory.

    Writes the inference copy of ``run/model.zip`` to the entry's ``file`` and ``run/config.yaml`` (the
    resolved config the run trained with) to its ``config``, both in ``out_dir``.

    :param run: the run directory (``sb3-mapf train --run-dir``)
    :param name: the registry entry (:data:`sb3_mapf.models.MODELS`)
    :param out_dir: where to write (default: the package's models folder)
    :return: ``{"file", "config", "sha256", "bytes"}``: put the digest into the registry entry
    :raises FileNotFoundError: the run has no model.zip or config.yaml
    """
    entry = get(name)
    run, out_dir = Path(run), Path(out_dir)
    model_file, config_file = run / MODEL_FILE, run / CONFIG_FILE
    for needed in (model_file, config_file):
        if not needed.is_file():
            raise FileNotFoundError(f"{needed} does not exist: give the directory of a finished training run")
    model = load(model_file, device="cpu")  # a file of CPU tensors, whatever the machine
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / entry.file
    inference_copy(model, target)
    shutil.copyfile(config_file, out_dir / entry.config)
    return {
        "file": target,
        "config": out_dir / entry.config,
        "sha256": sha256_of(target),
        "bytes": target.stat().st_size,
    }
