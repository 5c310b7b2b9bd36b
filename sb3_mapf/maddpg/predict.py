"""Decentralized execution helpers: act for a PettingZoo observation dict with the shared actor."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = ["predict_actions", "predict_scores"]


def _stack(model: BaseAlgorithm, obs_dict: dict[str, Any]) -> tuple[list[str], np.ndarray]:
    """The agents of ``obs_dict`` and their observations as one ``(N, obs_dim)`` float32 batch."""
    if not isinstance(obs_dict, dict):
        raise TypeError(f"obs_dict must be a dict {{agent: observation}}, got {type(obs_dict).__name__}")
    agents = list(obs_dict)
    if not agents:
        return agents, np.zeros((0, *model.observation_space.shape), dtype=np.float32)
    obs = np.stack([np.asarray(obs_dict[a], dtype=np.float32) for a in agents])
    expected = model.observation_space.shape
    if obs.shape[1:] != tuple(expected):
        raise ValueError(f"observations of shape {obs.shape[1:]} given, the model expects {tuple(expected)}")
    return agents, obs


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
    agents, obs = _stack(model, obs_dict)
    if not agents:
        return {}
    actions, _ = model.predict(obs, deterministic=deterministic)
    if isinstance(model.action_space, spaces.Discrete):
        return {a: int(act) for a, act in zip(agents, actions, strict=True)}
    return {a: np.asarray(act) for a, act in zip(agents, actions, strict=True)}


def predict_scores(model: BaseAlgorithm, obs_dict: dict[str, Any]) -> dict[str, np.ndarray]:
    """Per-action scores of every agent, in one forward pass: what a ranking shield (``shield="pibt"``)
    orders the moves by, best first; the argmax of each row is :func:`predict_actions`' action.

    The scores are the shared actor's outputs for the MADDPG family (logits for Gumbel-softmax, the
    tanh vector for ``gaussian_argmax``), the action logits for PPO/A2C and the Q-values for DQN.

    :param model: an SB3 model with a Discrete action space
    :param obs_dict: ``{agent: observation}`` as returned by ``ParallelEnv.reset``/``step``
    :return: ``{agent: float64 array of action_space.n scores}``
    :raises ValueError: for a model without Discrete actions or without a known score head
    """
    if not isinstance(model.action_space, spaces.Discrete):
        raise ValueError(f"per-action scores need a Discrete action space, got {model.action_space}")
    agents, obs = _stack(model, obs_dict)
    if not agents:
        return {}
    policy = model.policy
    with th.no_grad():
        batch = th.as_tensor(obs, device=policy.device)
        if hasattr(policy, "actor") and hasattr(policy, "scheme_class"):  # MADDPG / MATD3
            scores = policy.actor(batch)
        elif hasattr(policy, "q_net"):  # DQN
            scores = policy.q_net(batch)
        elif hasattr(policy, "get_distribution"):  # PPO / A2C
            scores = policy.get_distribution(batch).distribution.logits
        else:
            raise ValueError(
                f"no per-action scores for a {type(model).__name__} with policy {type(policy).__name__}: "
                "known are the MADDPG family's actor, DQN's q_net and an actor-critic's distribution"
            )
    rows = scores.detach().cpu().numpy().astype(np.float64)
    return {a: rows[i] for i, a in enumerate(agents)}
