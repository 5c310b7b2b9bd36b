"""Decentralized execution helpers: act for a PettingZoo observation dict with the shared actor."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = ["predict_actions"]


def predict_actions(
    model: BaseAlgorithm, obs_dict: dict[str, Any], deterministic: bool = True
) -> dict[str, Any]:
    """Actions of every agent of a PettingZoo observation dict, in one forward pass of the shared actor.

    Works with any number of agents (the actor is local), e.g. a model trained with 3 agents on an env
    with 6. MADDPG/MATD3 actions are always greedy (exploration noise is added only during training).

    :param model: a trained :class:`~sb3_mapf.MADDPG` / :class:`~sb3_mapf.MATD3` (or any SB3 model)
    :param obs_dict: ``{agent: observation}`` as returned by ``ParallelEnv.reset``/``step``
    :param deterministic: passed to ``model.predict``
    :return: ``{agent: action}`` (``int`` for Discrete action spaces, ``np.ndarray`` for Box)
    """
    if not isinstance(obs_dict, dict):
        raise TypeError(f"obs_dict must be a dict {{agent: observation}}, got {type(obs_dict).__name__}")
    agents = list(obs_dict)
    if not agents:
        return {}
    obs = np.stack([np.asarray(obs_dict[a], dtype=np.float32) for a in agents])
    expected = model.observation_space.shape
    if obs.shape[1:] != tuple(expected):
        raise ValueError(f"observations of shape {obs.shape[1:]} given, the model expects {tuple(expected)}")
    actions, _ = model.predict(obs, deterministic=deterministic)
    if isinstance(model.action_space, spaces.Discrete):
        return {a: int(act) for a, act in zip(agents, actions, strict=True)}
    return {a: np.asarray(act) for a, act in zip(agents, actions, strict=True)}
