"""Expert guidance of the MADDPG family: guided warm-up, behaviour cloning and DAgger-style teacher rollouts.

:class:`GuidanceMixin` is mixed into :class:`~sb3_mapf.maddpg.matd3.MATD3` (before SB3's
``OffPolicyAlgorithm``), which keeps the TD3 update and calls the hooks here:

* **guided warm-up** (``warmup_expert_prob``): during ``learning_starts`` each slot takes the label's
  action instead of a uniformly random one with this probability;
* **behaviour cloning**: ``bc_pretrain_steps`` cross-entropy updates of the shared actor once, before the
  first RL update (:meth:`GuidanceMixin.pretrain_actor`), and ``bc_coef`` times the same loss in every
  actor update (:meth:`GuidanceMixin._bc_term`, scaled as in TD3+BC);
* **teacher rollouts** (``teacher_rollout_prob``, DAgger's beta): after the warm-up each slot executes the
  teacher's action instead of the actor's with this probability.

What is imitated is ``bc_source`` (:data:`~sb3_mapf.maddpg.labels.BC_SOURCES`): the observation's guide
slice (``expert_action_slice``, mapf_v0's A* one-hot) or the env's centralized teacher
(``info["teacher_action"]``, :mod:`sb3_mapf.maddpg.labels`).
"""

from __future__ import annotations

# ruff: noqa: NPY002 - SB3 seeds the global numpy RNG (set_random_seed); we draw from it so `seed=` reproduces runs
from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_mapf.maddpg.action_schemes import ActionScheme
from sb3_mapf.maddpg.labels import check_teacher_options, reset_infos, teacher_from_infos
from sb3_mapf.maddpg.obs_layout import obs_layout_slice

__all__ = ["GuidanceMixin", "check_guide_options"]

#: A value of ``teacher_rollout_prob``: a probability, a pair ``(start, end)`` or a schedule.
TeacherProb = float | tuple[float, float] | Callable[[float], float]


def check_guide_options(
    warmup_expert_prob: float,
    bc_pretrain_steps: int,
    bc_coef: float,
    bc_source: str,
    teacher_rollout_prob: TeacherProb,
) -> None:
    """Validate the guidance options (the slice they read is checked with the spaces, in
    :meth:`GuidanceMixin._setup_expert_slice`).

    :raises ValueError: naming the option, the bad value and what is allowed
    """
    if not 0.0 <= warmup_expert_prob <= 1.0:
        raise ValueError(f"warmup_expert_prob must be in [0, 1], got {warmup_expert_prob!r}")
    if not isinstance(bc_pretrain_steps, int | np.integer) or bc_pretrain_steps < 0:
        raise ValueError(f"bc_pretrain_steps must be a non-negative integer, got {bc_pretrain_steps!r}")
    if not bc_coef >= 0:
        raise ValueError(f"bc_coef must be >= 0, got {bc_coef!r}")
    check_teacher_options(bc_source, teacher_rollout_prob)


class GuidanceMixin:
    """Guided warm-up, behaviour cloning and teacher rollouts of an SB3 off-policy algorithm.

    The host class (:class:`~sb3_mapf.maddpg.matd3.MATD3`) provides SB3's attributes (``env``,
    ``policy``, ``actor``, ``replay_buffer``, ``_last_obs``, ``logger``, ...) and a ``scheme`` property;
    it calls :meth:`_init_guidance` in its constructor and :meth:`_setup_expert_slice` after its policy
    is built. The options are documented with MATD3's parameters.
    """

    # provided by the host algorithm (SB3's OffPolicyAlgorithm and MATD3)
    env: Any
    policy: Any
    actor: Any
    actor_target: Any
    replay_buffer: Any
    action_space: spaces.Space
    batch_size: int
    logger: Any
    _last_obs: Any
    _current_progress_remaining: float
    scheme: ActionScheme

    def _init_guidance(
        self,
        expert_action_slice: tuple[int, int] | None,
        warmup_expert_prob: float,
        bc_pretrain_steps: int,
        bc_coef: float,
        bc_source: str,
        teacher_rollout_prob: TeacherProb,
    ) -> None:
        """Store the guidance options (checked already by :func:`check_guide_options`)."""
        self.expert_action_slice = expert_action_slice
        self.warmup_expert_prob = float(warmup_expert_prob)
        self.bc_pretrain_steps = int(bc_pretrain_steps)
        self.bc_coef = float(bc_coef)
        self.bc_source = bc_source
        self.teacher_rollout_prob = teacher_rollout_prob
        # the teacher's action at the current state of each slot (-1: none), from the last infos
        self._last_teacher_actions: np.ndarray | None = None
        self._bc_pretrained = False

    # -- setup -------------------------------------------------------------------------------------
    def _guidance_buffer_kwargs(self, kwargs: dict[str, Any]) -> dict[str, Any]:
        """The replay buffer's arguments with what guidance needs: the teacher's labels when imitated."""
        if self.bc_source == "teacher":
            kwargs["teacher"] = True
        return kwargs

    def _setup_expert_slice(self) -> None:
        """Resolve ``expert_action_slice`` (the argument, else the env's ``obs_layout.expert``); check it."""
        guided = self.warmup_expert_prob > 0 or self.bc_pretrain_steps > 0 or self.bc_coef > 0
        guided = guided and self.bc_source == "guide"
        if self.bc_source == "teacher" and not isinstance(self.action_space, spaces.Discrete):
            raise ValueError(f"bc_source='teacher' needs a Discrete action space, got {self.action_space}")
        value: Any = self.expert_action_slice
        if value is None and guided:
            value = obs_layout_slice(self.env, "expert")
        if value is None:
            if guided:
                raise ValueError(
                    "warmup_expert_prob, bc_pretrain_steps and bc_coef need expert_action_slice="
                    "(start, stop), where the observation holds the guide's action, or an env whose "
                    "obs_layout has an 'expert' slice"
                )
            return
        if isinstance(value, slice):
            value = (0 if value.start is None else value.start, value.stop)
        try:  # saved models store the slice as a JSON list
            start, stop = (int(v) for v in value)
        except (TypeError, ValueError):
            raise ValueError(f"expert_action_slice must be (start, stop), got {value!r}") from None
        if not 0 <= start < stop:
            raise ValueError(f"expert_action_slice must have 0 <= start < stop, got {value!r}")
        if not isinstance(self.action_space, spaces.Discrete):
            raise ValueError(f"expert_action_slice needs a Discrete action space, got {self.action_space}")
        n_actions = int(self.action_space.n)
        if stop - start != n_actions or stop > self.policy.obs_dim:
            raise ValueError(
                f"expert_action_slice {(start, stop)} must cover {n_actions} values (one per action) inside "
                f"the observation of size {self.policy.obs_dim}"
            )
        self.expert_action_slice = (start, stop)

    # -- the labels --------------------------------------------------------------------------------
    def expert_actions(self, obs: np.ndarray | th.Tensor) -> Any:
        """The guide's action (argmax over ``expert_action_slice``) for each observation row."""
        if self.expert_action_slice is None:
            raise ValueError("this model has no expert_action_slice")
        start, stop = self.expert_action_slice
        return obs[..., start:stop].argmax(-1)

    def teacher_prob(self) -> float:
        """The current ``teacher_rollout_prob`` (DAgger's beta) at this point of ``learn``."""
        value, remaining = self.teacher_rollout_prob, self._current_progress_remaining
        if callable(value):
            return float(value(remaining))
        if isinstance(value, list | tuple):
            start, end = (float(v) for v in value)
            return end + (start - end) * remaining
        return float(value)

    def _teacher_labels(self, n: int) -> np.ndarray:
        """The teacher's action of every slot at the current state (-1 where the env gave none)."""
        labels = self._last_teacher_actions
        if labels is None and self.env is not None:
            # the first state of learn(): the reset's infos
            labels = teacher_from_infos(reset_infos(self.env), n)
            self._last_teacher_actions = labels
        if labels is None or not (labels >= 0).any():
            # the names of the teachers live with the planners, which this package does not import
            raise ValueError(
                "bc_source='teacher' and teacher_rollout_prob need an env with a centralized teacher "
                "(make_vec_env teacher= a name of sb3_mapf.planners.teacher.TEACHERS; config env.teacher); "
                "this env gives no info['teacher_action']"
            )
        return labels

    # -- acting ------------------------------------------------------------------------------------
    def _guided_warmup_action(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Warm-up mixing the guide's (or teacher's) action, probability ``warmup_expert_prob``, with
        uniform random ones."""
        random_actions = np.random.randint(0, self.policy.action_dim, size=n)
        guided = np.random.uniform(size=n) < self.warmup_expert_prob
        if self.bc_source == "teacher":
            labels = self._teacher_labels(n)
            guided &= labels >= 0
        else:
            labels = self.expert_actions(np.asarray(self._last_obs))
        actions = np.where(guided, labels, random_actions)
        return actions, self.scheme.encode(actions)

    def _teacher_rollout(
        self, actions: np.ndarray, vectors: np.ndarray, n: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """The actor's exploring actions with each slot's replaced by the teacher's, probability
        :meth:`teacher_prob` (DAgger's beta), where the env labels the state."""
        beta = self.teacher_prob()
        if beta > 0:
            labels = self._teacher_labels(n)
            taught = (np.random.uniform(size=n) < beta) & (labels >= 0)
            if taught.any():
                actions = np.where(taught, labels, actions)
                vectors = np.where(taught[:, None], self.scheme.encode(np.maximum(labels, 0)), vectors)
        return actions, vectors

    def _store_transition(
        self,
        replay_buffer: Any,
        buffer_action: np.ndarray,
        new_obs: Any,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        # keep the teacher's labels of the new current state (after an episode end SuperSuit's infos
        # carry the reset's, which label the new episode's first observation, i.e. new_obs)
        self._last_teacher_actions = teacher_from_infos(infos, len(infos))
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)  # type: ignore[misc]

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> Any:
        resets = reset_num_timesteps or self._last_obs is None  # SB3 resets the env then
        out = super()._setup_learn(  # type: ignore[misc]
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        if resets:
            self._last_teacher_actions = None  # the labels of the new states come from its reset_infos
        return out

    # -- behaviour cloning -------------------------------------------------------------------------
    def _bc_batch(self, batch_size: int) -> tuple[th.Tensor, th.Tensor]:
        """Observations and the actions to imitate on them: the guide's on replayed observations, or
        the teacher's on replayed next observations (only the labelled ones)."""
        data = self.replay_buffer.sample(batch_size)
        if self.bc_source == "guide":
            return data.observations, self.expert_actions(data.observations)
        keep = data.teacher_mask > 0
        return data.next_observations[keep], data.teacher_actions[keep]

    def pretrain_actor(self, steps: int, batch_size: int | None = None) -> float:
        """Behaviour cloning: ``steps`` cross-entropy updates of the actor to the labels on replayed obs.

        The target actor is copied from the actor afterwards.

        :param steps: number of updates
        :param batch_size: joint transitions per update (default: the model's ``batch_size``)
        :return: the last loss
        """
        batch_size = batch_size or self.batch_size
        scheme = self.scheme
        loss_value = float("nan")
        self.policy.set_training_mode(True)
        for _ in range(steps):
            obs, targets = self._bc_batch(batch_size)
            if len(obs) == 0:  # no labelled state in this batch
                continue
            loss = scheme.bc_loss(self.actor(obs), targets)
            self.actor.optimizer.zero_grad()
            loss.backward()
            self.actor.optimizer.step()
            loss_value = loss.item()
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.logger.record("train/bc_pretrain_loss", loss_value)
        return loss_value

    def _pretrain_once(self, batch_size: int) -> None:
        """Run the ``bc_pretrain_steps`` pretraining the first time it is due (the first RL update)."""
        if self.bc_pretrain_steps > 0 and not self._bc_pretrained:
            self._bc_pretrained = True
            self.pretrain_actor(self.bc_pretrain_steps, batch_size)

    def _bc_term(self, scheme: ActionScheme, actor_out: th.Tensor, data: Any) -> th.Tensor | None:
        """The behaviour-cloning loss of an actor update (``None``: no labelled state in the batch).

        :param scheme: the action scheme of the update
        :param actor_out: the actor's outputs on ``data.observations`` (reused for the guide's labels)
        :param data: the sampled joint transitions
        """
        if self.bc_source == "guide":
            return scheme.bc_loss(actor_out, self.expert_actions(data.observations))
        keep = data.teacher_mask > 0
        if not keep.any():
            return None
        # the labels are of the next observations: a second actor pass, on the labelled ones
        return scheme.bc_loss(self.actor(data.next_observations[keep]), data.teacher_actions[keep])
