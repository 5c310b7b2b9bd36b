"""The actions a user gives ``mapf_v0.step``, checked: one integer in ``[0, N_ACTIONS)`` per live agent,
or, under a shield that ranks moves by scores (``shield="pibt"``), also ``N_ACTIONS`` finite per-action
scores for an agent (e.g. an actor's probabilities).

Errors name the agent, the value and what is allowed.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from sb3_mapf.envs.actions import N_ACTIONS
from sb3_mapf.envs.physics.kernels import first_bad_action

__all__ = ["parse_actions", "parse_scored_actions"]


def parse_actions(actions: Mapping[str, Any], agents: list[str], known: Mapping[str, int]) -> np.ndarray:
    """The actions of ``agents`` as int64 ``(N,)``, in ``agents`` order.

    :param actions: ``{agent: action}``, one for every live agent
    :param agents: the live agents
    :param known: every possible agent (for the error naming unknown ones)
    :raises ValueError: naming the agent and the value
    """
    if not isinstance(actions, Mapping):
        raise ValueError(
            f"actions must be a dict {{agent: int in [0, {N_ACTIONS - 1}]}}, got {type(actions).__name__}"
        )
    try:
        values = [actions[a] for a in agents]
        # bool is an int subclass that numpy would silently turn into 0/1
        acts = np.array(values) if bool not in map(type, values) else np.empty(0)
    except KeyError:
        missing = [a for a in agents if a not in actions]
        raise ValueError(f"missing actions for agents {missing}; every live agent needs one") from None
    except (ValueError, OverflowError):  # ragged input, or an integer beyond int64
        acts = np.empty(0)
    if len(actions) != len(agents):
        unknown = sorted(str(a) for a in actions if a not in known)
        raise ValueError(f"actions for unknown agents {unknown}; agents are {agents}")
    if acts.dtype.kind not in "iu" or acts.shape != (len(agents),):
        acts = np.array([_check_one(a, actions[a]) for a in agents], dtype=np.int64)
    elif acts.dtype != np.int64:
        acts = acts.astype(np.int64)
    i = first_bad_action(acts, N_ACTIONS)
    if i >= 0:
        raise ValueError(
            # the value as given: a uint64 beyond int64 shows wrapped in acts
            f"action for {agents[i]} must be an integer in [0, {N_ACTIONS - 1}], got {actions[agents[i]]!r}"
        )
    return acts


def parse_scored_actions(
    actions: Mapping[str, Any], agents: list[str], known: Mapping[str, int]
) -> tuple[np.ndarray, np.ndarray | None]:
    """The actions of ``agents`` as int64 ``(N,)`` (``-1`` for an agent given scores) and their scores
    ``(N, N_ACTIONS)`` float64 (``None`` when every agent was given an action).

    :param actions: ``{agent: action or N_ACTIONS scores}``, one for every live agent
    :param agents: the live agents
    :param known: every possible agent (for the error naming unknown ones)
    :raises ValueError: naming the agent and the value
    """
    if isinstance(actions, Mapping) and not any(_is_scores(actions.get(a)) for a in agents):
        return parse_actions(actions, agents, known), None
    ints = {a: 0 if _is_scores(v) else v for a, v in actions.items()}
    acts = parse_actions(ints, agents, known)  # checks the agents and the int actions
    scores = np.zeros((len(agents), N_ACTIONS))
    for i, a in enumerate(agents):
        value = actions[a]
        if _is_scores(value):
            row = np.asarray(value, dtype=np.float64)
            if not np.isfinite(row).all():
                raise ValueError(f"scores for {a} must be {N_ACTIONS} finite numbers, got {value!r}")
            scores[i] = row
            acts[i] = -1
    return acts, scores


def _is_scores(value: Any) -> bool:
    """Whether ``value`` is ``N_ACTIONS`` real numbers (a list, tuple or array of them)."""
    if isinstance(value, np.ndarray):
        return value.shape == (N_ACTIONS,) and value.dtype.kind in "iuf"
    if isinstance(value, (list, tuple)) and len(value) == N_ACTIONS:
        return all(
            isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in value
        )
    return False


def _check_one(agent: str, value: Any) -> int:
    if _is_scores(value):
        raise ValueError(
            f"action for {agent} must be an integer in [0, {N_ACTIONS - 1}], got {N_ACTIONS} scores "
            f"{value!r}: per-action scores need shield='pibt'"
        )
    v = value
    if isinstance(v, np.ndarray) and v.size == 1:
        v = v.reshape(()).item() if v.dtype.kind in "iu" else v
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or not 0 <= v < N_ACTIONS:
        # the range check here, not after the int64 cast: 2**70 would overflow the cast
        raise ValueError(
            f"action for {agent} must be an integer in [0, {N_ACTIONS - 1}], "
            f"got {value!r} ({type(value).__name__})"
        )
    return int(v)
