"""Behaviour-cloning pretraining of SB3's PPO and DQN on the parameter-shared vec env.

The MADDPG family imitates a label source inside its own ``learn`` (``bc_pretrain_steps`` updates of
the shared actor on its warm-up buffer, :class:`~sb3_mapf.maddpg.matd3.MATD3`). The parameter-shared
SB3 learners get the same labels here, once, before their ``learn``, so that a benchmark compares the
algorithms and not who got the guidance:

1. :func:`collect_labeled_states` runs rollouts on the vec env the way MATD3's guided warm-up does:
   each slot executes the label with probability ``label_prob`` and a uniformly random action
   otherwise, and every visited state is stored with its label. The labels come from the same
   sources as ``bc_source``: ``"guide"`` the one-hot ``obs[env.obs_layout.expert]`` (the slice MATD3
   reads), ``"teacher"`` the centralized planner's ``info["teacher_action"]`` (the infos of a step
   label the observation that step returns, the reset's infos the first one, as in MATD3).
2. :func:`bc_pretrain` then takes ``steps`` gradient steps, each on ``batch_size`` agent-states drawn
   from them: cross-entropy on PPO's action logits (``policy.get_distribution``), and for DQN the
   large-margin loss of DQfD on the Q-values (:func:`large_margin_loss`; why not cross-entropy: see
   there). DQN's target network is copied from the trained Q-network afterwards, as MATD3 copies its
   target actor.

Units: ``steps`` counts gradient steps (one optimizer step each, MATD3's ``bc_pretrain_steps``);
``n_states`` counts agent-steps of the labelled rollouts (vec-env slots, SB3's ``num_timesteps``
unit; MATD3 clones on its ``learning_starts`` agent-steps of warm-up); ``batch_size`` counts
agent-states (one MATD3 batch of ``B`` joint transitions of ``N`` agents is ``B * N`` of them).
The labelled rollouts are env steps outside ``learn``: they are not in ``total_timesteps``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecEnv

# The label sources, their names and checks are the MADDPG family's: one meaning of bc_source.
from sb3_mapf.maddpg.labels import check_teacher_options, reset_infos, teacher_from_infos
from sb3_mapf.maddpg.obs_layout import obs_layout_slice
from sb3_mapf.planners.teacher import TEACHERS

__all__ = [
    "DQFD_MARGIN",
    "LabeledStates",
    "PretrainResult",
    "bc_loss",
    "bc_pretrain",
    "collect_labeled_states",
    "greedy_agreement",
    "large_margin_loss",
]

#: DQfD's margin l(a_E, a) for a != a_E (Hester et al. 2018, "Deep Q-learning from Demonstrations").
DQFD_MARGIN = 0.8

_NOT_DISCRETE = "behaviour-cloning pretraining needs a Discrete action space, got {}"
_NO_TEACHER = (
    "bc_source='teacher' needs an env with a centralized teacher (make_vec_env teacher= one of "
    f"{', '.join(map(repr, TEACHERS))}; config env.teacher); this env gives no info['teacher_action']"
)


@dataclass(frozen=True)
class LabeledStates:
    """Visited states and the label source's action on each.

    :param observations: ``(n, obs_dim)`` float32 observations, one per agent-state
    :param labels: ``(n,)`` int64 actions to imitate
    :param agent_steps: agent-steps the rollouts took (>= ``n``: states without a label are skipped)
    """

    observations: np.ndarray
    labels: np.ndarray
    agent_steps: int

    def __len__(self) -> int:
        return len(self.labels)


@dataclass
class PretrainResult:
    """What :func:`bc_pretrain` did.

    :param losses: the loss of every gradient step, in order
    :param agent_steps: agent-steps of the labelled rollouts
    :param n_labeled: labelled agent-states trained on
    """

    losses: list[float] = field(default_factory=list)
    agent_steps: int = 0
    n_labeled: int = 0


def _check_count(name: str, value: Any, least: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
        kind = "positive" if least == 1 else "non-negative"
        raise ValueError(f"{name} must be a {kind} integer, got {value!r}")


def _check_prob(label_prob: Any) -> None:
    try:
        ok = not isinstance(label_prob, bool) and 0.0 <= float(label_prob) <= 1.0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(
            f"label_prob (warmup_expert_prob) must be a probability in [0, 1], got {label_prob!r}"
        )


def _guide_slice(venv: VecEnv, n_actions: int, obs_dim: int) -> slice:
    """The env's ``obs_layout.expert`` slice (the guide's one-hot), checked against the spaces."""
    part = obs_layout_slice(venv, "expert")
    if part is None:
        raise ValueError(
            "bc_source='guide' needs an env whose obs_layout has an 'expert' slice (mapf_v0: the guide's "
            "one-hot in every observation); use bc_source='teacher' with an env that has a teacher"
        )
    start, stop = part.start or 0, part.stop
    if stop is None or stop - start != n_actions or stop > obs_dim:
        raise ValueError(
            f"the env's expert slice {part} must cover {n_actions} values (one per action) inside the "
            f"observation of size {obs_dim}"
        )
    return slice(start, stop)


def collect_labeled_states(
    venv: VecEnv, n_states: int, source: str = "guide", label_prob: float = 1.0, seed: int | None = None
) -> LabeledStates:
    """Rollouts on ``venv`` that execute the label with probability ``label_prob`` (uniformly random
    actions otherwise, as MATD3's warm-up with ``warmup_expert_prob``); every visited state is kept
    with its label.

    The env is reset first and left mid-episode (SB3's ``learn`` resets it again).

    :param venv: the parameter-shared vec env (:func:`sb3_mapf.make_vec_env`), Discrete actions
    :param n_states: agent-steps to run (rounded up to whole vec-env steps)
    :param source: ``"guide"`` (the observation's expert one-hot) or ``"teacher"``
        (``info["teacher_action"]``)
    :param label_prob: probability that a slot executes its label (0: uniform random rollouts)
    :param seed: seed of the random actions and of the coin flips
    :raises ValueError: bad values, an action space that is not Discrete, a source the env cannot give
    """
    _check_count("n_states", n_states)
    check_teacher_options(source, 0.0)
    _check_prob(label_prob)
    if not isinstance(venv.action_space, spaces.Discrete):
        raise ValueError(_NOT_DISCRETE.format(venv.action_space))
    n_actions, slots = int(venv.action_space.n), venv.num_envs
    obs_dim = int(np.prod(venv.observation_space.shape))
    guide = _guide_slice(venv, n_actions, obs_dim) if source == "guide" else None
    rng = np.random.default_rng(seed)
    obs = np.asarray(venv.reset(), dtype=np.float32).reshape(slots, obs_dim)
    infos = reset_infos(venv)
    observations, labels, steps = [], [], 0
    while steps < n_states:
        if guide is not None:
            label = obs[:, guide].argmax(-1)
        else:
            label = teacher_from_infos(infos, slots)
            if steps == 0 and not (label >= 0).any():
                raise ValueError(_NO_TEACHER)
        known = label >= 0
        observations.append(obs[known])
        labels.append(label[known])
        driven = known & (rng.uniform(size=slots) < label_prob)
        actions = np.where(driven, label, rng.integers(0, n_actions, size=slots))
        new_obs, _, _, infos = venv.step(actions)
        obs = np.asarray(new_obs, dtype=np.float32).reshape(slots, obs_dim)
        steps += slots
    return LabeledStates(
        np.concatenate(observations), np.concatenate(labels).astype(np.int64), agent_steps=steps
    )


def large_margin_loss(q_values: th.Tensor, labels: th.Tensor, margin: float = DQFD_MARGIN) -> th.Tensor:
    """DQfD's supervised loss ``max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)``, ``l = margin`` for ``a != a_E``.

    Chosen for DQN over cross-entropy on ``softmax(Q)``: cross-entropy only reaches zero when the label's
    Q leads the others by an infinite gap, so it keeps pushing the Q-values apart, away from the scale of
    the returns that TD learning must then bring them back to. This loss is zero once the label leads by
    ``margin`` and leaves such states alone, so the values stay near their initial scale (the reason
    DQfD uses it).

    :param q_values: ``(batch, n_actions)``
    :param labels: ``(batch,)`` int64 actions to imitate
    :param margin: the margin ``l`` (>= 0)
    :return: the mean over the batch
    """
    penalty = th.full_like(q_values, float(margin))
    penalty.scatter_(1, labels[:, None], 0.0)
    expert_q = q_values.gather(1, labels[:, None]).squeeze(1)
    return ((q_values + penalty).max(dim=1).values - expert_q).mean()


def _action_scores(model: BaseAlgorithm, obs: th.Tensor) -> th.Tensor:
    """DQN: the Q-values; an actor-critic policy (PPO, A2C): the categorical action logits."""
    if isinstance(model, DQN):
        return model.q_net(obs)
    return model.policy.get_distribution(obs).distribution.logits


def bc_loss(model: BaseAlgorithm, obs: th.Tensor, labels: th.Tensor) -> th.Tensor:
    """The pretraining loss of ``model`` on a batch: DQN's large-margin loss, PPO's cross-entropy."""
    scores = _action_scores(model, obs)
    if isinstance(model, DQN):
        return large_margin_loss(scores, labels)
    return F.cross_entropy(scores, labels)


def greedy_agreement(model: BaseAlgorithm, states: LabeledStates) -> float:
    """Share of the states on which ``model.predict(deterministic=True)`` is the label."""
    actions, _ = model.predict(states.observations, deterministic=True)
    return float(np.mean(np.asarray(actions).reshape(-1) == states.labels))


def _check_model(model: BaseAlgorithm) -> None:
    if isinstance(model, DQN):
        return
    if not isinstance(model.policy, ActorCriticPolicy):
        raise ValueError(
            f"behaviour-cloning pretraining supports SB3's DQN and actor-critic learners (PPO, A2C), "
            f"got {type(model).__name__} (the MADDPG family pretrains itself: bc_pretrain_steps)"
        )
    if not isinstance(model.action_space, spaces.Discrete):
        raise ValueError(_NOT_DISCRETE.format(model.action_space))


def bc_pretrain(
    model: BaseAlgorithm,
    steps: int,
    source: str = "guide",
    n_states: int = 2000,
    label_prob: float = 1.0,
    batch_size: int = 256,
    states: LabeledStates | None = None,
) -> PretrainResult:
    """Behaviour cloning of a PPO or DQN model on its own env before ``learn`` (see the module docstring).

    :param model: an SB3 ``PPO``/``A2C`` (categorical policy) or ``DQN`` with its training vec env
    :param steps: gradient steps (0: nothing is collected or trained)
    :param source: ``"guide"`` or ``"teacher"``, as MATD3's ``bc_source``
    :param n_states: agent-steps of labelled rollouts (MATD3 clones on its ``learning_starts`` of warm-up)
    :param label_prob: share of the rollout actions that are the label (MATD3's ``warmup_expert_prob``)
    :param batch_size: agent-states per gradient step
    :param states: labelled states to train on instead of collecting them (``n_states``, ``label_prob``
        and ``source`` are then only checked)
    :return: the losses of the gradient steps and what was collected
    :raises ValueError: bad values (each named), a model or env the pretraining cannot serve
    """
    _check_count("steps (bc_pretrain_steps)", steps, least=0)
    check_teacher_options(source, 0.0)
    _check_prob(label_prob)
    _check_count("batch_size", batch_size)
    _check_count("n_states", n_states)
    _check_model(model)
    result = PretrainResult()
    if steps == 0:
        return result
    if states is None:
        if model.env is None:
            raise ValueError("bc_pretrain needs a model with an env (its labelled rollouts run on it)")
        states = collect_labeled_states(model.env, n_states, source, label_prob, seed=model.seed)
    if len(states) == 0:
        raise ValueError("the labelled rollouts gave no labelled state to train on")
    result.agent_steps, result.n_labeled = states.agent_steps, len(states)
    obs = th.as_tensor(states.observations, device=model.device)
    labels = th.as_tensor(states.labels, device=model.device)
    generator = th.Generator().manual_seed(0 if model.seed is None else int(model.seed))
    model.policy.set_training_mode(True)
    optimizer = model.policy.optimizer
    for _ in range(int(steps)):
        index = th.randint(len(labels), (batch_size,), generator=generator).to(model.device)
        loss = bc_loss(model, obs[index], labels[index])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        result.losses.append(loss.item())
    model.policy.set_training_mode(False)
    if isinstance(model, DQN):
        model.q_net_target.load_state_dict(model.q_net.state_dict())
    return result
