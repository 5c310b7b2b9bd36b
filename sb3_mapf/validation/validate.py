"""Validation runs: the same fixed-seed episodes in the training world and on MuJoCo robots.

:func:`evaluate_engine` is :func:`sb3_mapf.evaluation.evaluate` with the env built by an engine
(``"train"``: ``mapf_v0``; ``"mujoco"``: :class:`~sb3_mapf.validation.mujoco_env.MujocoMAPFEnv`);
episode ``e`` is reset with ``seed + e`` in both, so starts and targets are the same.
:func:`comparison_markdown` puts the two results of each method side by side.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_mapf.evaluation.evaluation import as_policy, run_episode
from sb3_mapf.evaluation.metrics import EpisodeRecord
from sb3_mapf.evaluation.tables import EvalResult, format_value, markdown_table
from sb3_mapf.validation.mujoco_world import MujocoDynamics

__all__ = ["ENGINES", "comparison_markdown", "evaluate_engine", "make_engine_env", "save_episode_png"]

#: Physics engines a validation can run on (``train``: the training world itself, the reference).
ENGINES = ("mujoco",)


def make_engine_env(engine: str, map_name: str, n_agents: int, dynamics: MujocoDynamics | None, **env_kwargs):
    """The raw ParallelEnv of ``engine`` (``"train"`` or one of :data:`ENGINES`).

    :raises ValueError: for an unknown engine, naming the allowed ones
    """
    env_kwargs.pop("teacher", None)  # a wrapper of training envs, never of what is validated
    if engine == "train":
        from sb3_mapf.envs import mapf_v0

        return mapf_v0.parallel_env(n_agents=n_agents, map_name=map_name, **env_kwargs)
    if engine == "mujoco":
        from sb3_mapf.validation.mujoco_env import MujocoMAPFEnv

        return MujocoMAPFEnv(dynamics=dynamics, n_agents=n_agents, map_name=map_name, **env_kwargs)
    raise ValueError(f"unknown engine {engine!r}; allowed: {', '.join(ENGINES)}")


def evaluate_engine(
    model: Any,
    engine: str,
    maps: Sequence[str],
    n_agents: Sequence[int],
    episodes: int,
    seed: int,
    method: str,
    dynamics: MujocoDynamics | None = None,
    deterministic: bool = True,
    **env_kwargs: Any,
) -> EvalResult:
    """Fixed-seed episodes of ``model`` on ``engine``, per map and team size.

    :param model: an SB3 model or a policy ``obs_dict -> action_dict``
    :param engine: ``"train"`` or one of :data:`ENGINES`
    :param maps: map names, in table order
    :param n_agents: team sizes
    :param episodes: episodes per map and team size (>= 1)
    :param seed: episode ``e`` is reset with ``seed + e``
    :param method: the label of the tables
    :param dynamics: the MuJoCo robots (ignored by ``"train"``)
    :param deterministic: greedy actions for models
    :param env_kwargs: further ``mapf_v0`` arguments
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    policy = as_policy(model, deterministic)
    groups: dict[tuple[int, str], list[EpisodeRecord]] = {}
    for n in n_agents:
        for map_name in maps:
            env = make_engine_env(engine, map_name, int(n), dynamics, **env_kwargs)
            try:
                records = [run_episode(env, policy, seed + e) for e in range(episodes)]
            finally:
                env.close()
            for r in records:
                r.map_name = str(map_name)
            groups[(int(n), str(map_name))] = records
    return EvalResult.from_episodes(groups, method=method)


def save_episode_png(
    model: Any,
    engine: str,
    map_name: str,
    n_agents: int,
    seed: int,
    path: str | os.PathLike,
    dynamics: MujocoDynamics | None = None,
    deterministic: bool = True,
    **env_kwargs: Any,
) -> EpisodeRecord:
    """Play episode ``seed`` on ``engine`` and save its trajectory picture (true positions) to ``path``."""
    from sb3_mapf.envs.rendering import save_trajectory_png

    env = make_engine_env(engine, map_name, n_agents, dynamics, **env_kwargs)
    try:
        record = run_episode(env, as_policy(model, deterministic), seed)
        verdict = "success" if record.success else "failure"
        title = f"{engine}: {map_name}, {n_agents} robots, seed {seed}, {record.steps} steps, {verdict}"
        save_trajectory_png(env.trajectory(), path, title=title)
    finally:
        env.close()
    return record


def comparison_markdown(pairs: Sequence[tuple[EvalResult, EvalResult]], engine: str) -> str:
    """Per method, map and team size: success, contacts (% of agent-episodes) and mean time, training
    world beside ``engine``.

    :param pairs: ``(training-world result, engine result)`` per method, on the same episodes
    """
    header = [
        "method",
        "agents",
        "map",
        "episodes",
        "success (train)",
        f"success ({engine})",
        "collisions / agent-episode (train)",
        f"contacts / agent-episode ({engine})",
        "mean time s (train)",
        f"mean time s ({engine})",
    ]
    keys = (("success_rate", "%"), ("agent_collision_rate", "%"), ("mean_time", "s"))
    rows = []
    for train, other in pairs:
        for n in train.team_sizes:
            both = [(m.aggregates, other.get(m.map_name, n).aggregates, m) for m in train.for_team(n)]
            for a, b, m in both:
                values = [format_value(d[k], unit) for k, unit in keys for d in (a, b)]
                rows.append([train.method, str(n), m.map_name, str(m.episodes), *values])
            if len(both) > 1:  # the maps' mean (every map has the same number of episodes)
                means = [
                    format_value(float(np.mean([pair[j][k] for pair in both])), unit)
                    for k, unit in keys
                    for j in (0, 1)
                ]
                episodes = sum(m.episodes for _, _, m in both)
                rows.append([train.method, str(n), "**all maps**", str(episodes), *means])
    return markdown_table(header, rows) + "\n"
