"""A study's identity: what all its trials share, so that their scores can be compared.

A study is created with its identity stored as study attributes, and resuming it with a
different one is refused (:class:`~sb3_mapf.tuning.study.StudySettings` ``must_match``), with
an error naming the setting and both values. The identity is

- the base config: the text of the file and the ``--set`` overrides, hashed (trials read a
  snapshot of that text, so editing the file while a study runs changes nothing);
- the search space, as written;
- the evaluation every trial is scored on (:data:`EVALUATION_KEYS`): the final and intermediate
  episodes per map and team size, their seed, and the number of intermediate evaluations
  reported to the pruner. Each trial records these values too.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from sb3_mapf.tuning.search_space import SearchSpace

__all__ = [
    "EVALUATION_KEYS",
    "check_base_config",
    "config_digest",
    "snapshot_base_config",
    "study_identity",
]

#: The evaluation settings in a study's identity and in every trial's record.
EVALUATION_KEYS = ("eval_episodes", "intermediate_episodes", "eval_seed", "evaluations")


def config_digest(text: str, overrides: Sequence[str]) -> str:
    """:return: the SHA-256 of the base config's text and its overrides (hex)."""
    return hashlib.sha256("\n".join([text, *overrides]).encode()).hexdigest()


def _midpoints(space: SearchSpace) -> dict[str, float | int]:
    # One value per parameter inside its range, to check every target path against the config schema.
    values: dict[str, float | int] = {}
    for p in space.params:
        mid = (p.low * p.high) ** 0.5 if p.log else (p.low + p.high) / 2
        values[p.name] = int(round(mid)) if p.kind == "int" else mid
    return values


def check_base_config(
    path: str | Path, overrides: Sequence[str], space: SearchSpace, load: Callable[..., Any]
) -> str:
    """Validate the base config with the overrides, and with a value of every tuned parameter.

    A bad base config or a search-space target the config does not have fails here, once, and
    not in every trial.

    :param path: the base config file
    :param overrides: the user's ``--set`` overrides
    :param space: the search space
    :param load: :func:`sb3_mapf.config.load_config`
    :return: the file's text
    :raises sb3_mapf.config.ConfigError: for a missing file or an invalid config
    """
    load(path, list(overrides))
    load(path, [*overrides, *space.overrides(_midpoints(space))])
    return Path(path).read_text()


def snapshot_base_config(folder: str | Path, text: str, digest: str) -> Path:
    """Write the base config's text into the study folder, named by its digest (never a stale one).

    :return: the snapshot the trials read
    """
    snapshot = Path(folder) / f"base_config-{digest[:12]}.yaml"
    snapshot.parent.mkdir(parents=True, exist_ok=True)
    snapshot.write_text(text)
    return snapshot


def study_identity(digest: str, space: SearchSpace, evaluation: dict[str, Any]) -> dict[str, Any]:
    """The study attributes a resumed study must have with the same values.

    :param digest: :func:`config_digest` of the base config
    :param space: the search space
    :param evaluation: the evaluation settings by :data:`EVALUATION_KEYS`
        (:meth:`~sb3_mapf.tuning.objective.TrainingObjective.evaluation_settings`)
    """
    missing = sorted(set(EVALUATION_KEYS) - set(evaluation))
    if missing:
        raise ValueError(f"the evaluation settings lack {missing}")
    return {
        "base_config_sha256": digest,
        "search_space": space.raw,
        **{key: evaluation[key] for key in EVALUATION_KEYS},
    }
