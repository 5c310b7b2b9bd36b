"""MATD3: multi-agent TD3 with a shared local actor and twin central critics (SB3 off-policy algorithm).

Counters (N agents per env copy, ``n_envs`` copies, so ``venv.num_envs = n_envs * N`` slots):

* ``total_timesteps``, ``learning_starts`` and ``model.num_timesteps`` count **agent-steps** (vec-env
  slots), SB3's meaning: one ``venv.step`` adds ``n_envs * N``.
* ``train_freq`` counts **vec-env steps** (each stores ``n_envs`` joint transitions), as in SB3.
* ``gradient_steps`` is the number of gradient updates (batches of ``batch_size`` *joint* transitions)
  after each ``train_freq`` rollout; ``-1`` means one update per joint transition collected
  (``n_envs * train_freq``), not one per agent-step as SB3 would compute it.
* ``buffer_size`` counts joint transitions.
"""

from __future__ import annotations

# ruff: noqa: NPY002 - SB3 seeds the global numpy RNG (set_random_seed); we draw from it so `seed=` reproduces runs
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule, TrainFreq
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.common.vec_env import VecEnv

from sb3_mapf.maddpg.action_schemes import ActionScheme
from sb3_mapf.maddpg.buffers import JointReplayBuffer, ObsSegment
from sb3_mapf.maddpg.labels import BC_SOURCES, check_teacher_options, reset_infos, teacher_from_infos
from sb3_mapf.maddpg.model_file import (
    EXCLUDED_ATTRIBUTES,
    TORCH_MEMBERS,
    load_archive,
    read_archive,
    read_model_bytes,
    read_replay_buffer,
    write_model_zip,
)
from sb3_mapf.maddpg.policies import IndependentPolicy, KNearestPolicy, MATD3Policy, MlpPolicy
from sb3_mapf.planners.teacher import TEACHERS
from sb3_mapf.vec_env import get_n_agents

SelfMATD3 = TypeVar("SelfMATD3", bound="MATD3")

__all__ = ["BC_SOURCES", "MATD3", "auto_obs_segments", "obs_layout_slice"]

#: Values of ``bc_source``: the observation's guide slice, or the env's centralized teacher labels.


def obs_layout_slice(env: VecEnv | None, name: str) -> slice | None:
    """The slice ``name`` of the ``obs_layout`` an env publishes (``mapf_v0``'s ObsLayout), or ``None``.

    :param env: the vec env (``None``, or an env without ``obs_layout``: ``None``)
    :param name: a part of the observation, e.g. ``"lattice"`` or ``"expert"``
    """
    if env is None:
        return None
    try:
        layout = env.get_attr("obs_layout", indices=[0])[0]
    except (AttributeError, TypeError):
        return None
    part = layout.get(name) if isinstance(layout, dict) else getattr(layout, name, None)
    return part if isinstance(part, slice) else None


def auto_obs_segments(env: VecEnv | None, obs_dim: int) -> list[ObsSegment] | None:
    """Compact storage for envs that publish an ``obs_layout`` with a ``lattice`` slice (``mapf_v0``).

    The lattice maps take values in multiples of 0.5 in [0, 127.5] and are stored as ``uint8`` of
    ``2 * x`` (exact: checked on every insert, promoted to float32 otherwise); the rest stays float32.
    Any other env: ``None`` (float32).
    """
    lattice = obs_layout_slice(env, "lattice")
    if lattice is None:
        return None
    start, stop = lattice.start or 0, lattice.stop if lattice.stop is not None else obs_dim
    segments = [ObsSegment(start, stop, "uint8", 0.5)]
    if start > 0:
        segments.insert(0, ObsSegment(0, start, "float32", 1.0))
    if stop < obs_dim:
        segments.append(ObsSegment(stop, obs_dim, "float32", 1.0))
    return segments


def _check_guide_options(warmup_expert_prob: float, bc_pretrain_steps: int, bc_coef: float) -> None:
    """Validate the expert-guidance options (the slice they read is checked with the spaces)."""
    if not 0.0 <= warmup_expert_prob <= 1.0:
        raise ValueError(f"warmup_expert_prob must be in [0, 1], got {warmup_expert_prob!r}")
    if not isinstance(bc_pretrain_steps, int | np.integer) or bc_pretrain_steps < 0:
        raise ValueError(f"bc_pretrain_steps must be a non-negative integer, got {bc_pretrain_steps!r}")
    if not bc_coef >= 0:
        raise ValueError(f"bc_coef must be >= 0, got {bc_coef!r}")


class MATD3(OffPolicyAlgorithm):
    """Multi-agent TD3 (and, configured as :class:`~sb3_mapf.MADDPG`, MADDPG) for parameter-shared envs.

    One shared actor acts from each agent's own observation (decentralized execution); the central
    critic(s) see the observations and actions of all N agents of one env copy and give one Q value per
    agent for per-agent rewards (see :mod:`sb3_mapf.maddpg.policies`).

    :param policy: ``"MlpPolicy"`` (central critic of all N agents), ``"KNearestPolicy"`` (each agent's
        critic sees it and its ``critic_k`` nearest agents within ``critic_radius``, policy kwargs: the
        central critic for large teams), ``"IndependentPolicy"`` (each agent's critic sees only its own
        observation and action) or a :class:`~sb3_mapf.maddpg.policies.MATD3Policy` subclass
    :param env: a vec env from :func:`sb3_mapf.make_vec_env` (it knows N); ``None`` only for loading
    :param learning_rate: learning rate of actor and critic (Adam), constant or schedule
    :param buffer_size: replay capacity in joint transitions
    :param learning_starts: agent-steps of uniformly random actions before learning starts
    :param batch_size: joint transitions per gradient update (paper: 1024)
    :param tau: Polyak coefficient of the target networks (paper: 0.01)
    :param gamma: discount (paper: 0.95)
    :param train_freq: update every ``train_freq`` vec-env steps
    :param gradient_steps: updates per rollout; -1: one per joint transition collected
    :param action_noise: exploration noise for Box actions (an SB3 ``ActionNoise`` of the action shape;
        it is vectorized over slots automatically). ``None``: Gaussian with ``exploration_std``
    :param exploration_std: std of the Gaussian exploration noise on the actor's outputs in [-1, 1]
        (Box actions without ``action_noise``, and the 9 outputs in ``gaussian_argmax``)
    :param action_scheme: relaxation of Discrete actions, a key of
        :data:`~sb3_mapf.maddpg.action_schemes.ACTION_SCHEMES`: ``"gumbel_softmax"`` (default, chosen by
        ``benchmarks/discrete_relaxation.py``, see docs/TRAIN_BENCHMARK.md) or ``"gaussian_argmax"`` (the
        paper's); ignored for Box actions
    :param gumbel_temperature: temperature of the Gumbel-softmax samples
    :param expert_action_slice: ``(start, stop)`` of a guide action inside each agent's observation (a
        one-hot or score vector over the Discrete actions); its argmax is the guide's action. Needed by
        the three options below; Discrete only. ``None``: the env's ``obs_layout.expert`` slice when one
        of those options is used (mapf_v0's A* expert direction)
    :param warmup_expert_prob: during ``learning_starts``, each slot takes the guide's action with this
        probability instead of a uniformly random one (0: SB3's uniform warm-up)
    :param bc_pretrain_steps: behaviour-cloning updates of the shared actor (cross-entropy to the guide's
        action on replayed observations) run once, just before the first RL update
    :param bc_coef: weight of the same cross-entropy added to every actor loss, scaled by ``mean |Q|`` of
        the batch as in TD3+BC (Fujimoto & Gu 2021) so that it does not depend on the reward scale
    :param bc_source: what the three options above imitate: ``"guide"`` the observation's
        ``expert_action_slice``; ``"teacher"`` the env's centralized teacher (``mapf_v0(teacher=...)``):
        the warm-up takes ``info["teacher_action"]`` of the current state, behaviour cloning uses the
        buffer's teacher labels of the next observations (states the rollouts visited, DAgger-style;
        the buffer is built with ``teacher=True``)
    :param teacher_rollout_prob: after ``learning_starts``, each slot executes the teacher's action
        instead of the actor's with this probability (DAgger's beta): a number in [0, 1], a pair
        ``(start, end)`` interpolated linearly over ``learn`` (``(1, 0)``: teacher-driven rollouts first,
        learner-driven later), or a schedule ``progress_remaining -> probability`` (SB3's convention).
        Needs an env with a teacher
    :param replay_buffer_kwargs: for :class:`~sb3_mapf.maddpg.buffers.JointReplayBuffer`: ``obs_segments``
        (``"auto"``: compact lattice storage when the env publishes ``obs_layout``; ``None``: float32) and
        ``strict``
    :param optimize_memory_usage: store each observation once (time-outs stay correct, see the buffer)
    :param policy_delay: critic updates per actor and target update
    :param target_policy_noise: std of the target policy smoothing noise
    :param target_noise_clip: clip of that noise
    :param n_critics: central critics (2: clipped double Q)
    :param stats_window_size: episodes averaged in the rollout logs
    :param tensorboard_log: tensorboard log folder
    :param policy_kwargs: passed to the policy (``net_arch``, ``activation_fn``, ...)
    :param verbose: 0 none, 1 info, 2 debug
    :param seed: seed of torch, numpy, the action space and the env (copy ``c`` gets ``seed + c``)
    :param device: torch device
    :param _init_setup_model: build the networks now
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "IndependentPolicy": IndependentPolicy,
        "KNearestPolicy": KNearestPolicy,
    }
    policy: MATD3Policy
    replay_buffer: JointReplayBuffer

    def __init__(
        self,
        policy: str | type[MATD3Policy],
        env: GymEnv | None,
        learning_rate: float | Schedule = 1e-3,
        buffer_size: int = 1_000_000,
        learning_starts: int = 2_000,
        batch_size: int = 1024,
        tau: float = 0.01,
        gamma: float = 0.95,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        exploration_std: float = 0.1,
        action_scheme: str = "gumbel_softmax",
        gumbel_temperature: float = 1.0,
        expert_action_slice: tuple[int, int] | None = None,
        warmup_expert_prob: float = 0.0,
        bc_pretrain_steps: int = 0,
        bc_coef: float = 0.0,
        bc_source: str = "guide",
        teacher_rollout_prob: float | tuple[float, float] | Callable[[float], float] = 0.0,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = True,
        policy_delay: int = 2,
        target_policy_noise: float = 0.2,
        target_noise_clip: float = 0.5,
        n_critics: int = 2,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        if isinstance(env, str):
            raise TypeError(f"env must be a vec env from sb3_mapf.make_vec_env, not a name ({env!r})")
        for name, value in dict(
            batch_size=batch_size, policy_delay=policy_delay, n_critics=n_critics
        ).items():
            if not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not 0.0 < tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {tau!r}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
        if exploration_std < 0:
            raise ValueError(f"exploration_std must be >= 0, got {exploration_std!r}")
        _check_guide_options(warmup_expert_prob, bc_pretrain_steps, bc_coef)
        check_teacher_options(bc_source, teacher_rollout_prob)
        super().__init__(
            policy,
            env,  # type: ignore[arg-type]
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=JointReplayBuffer,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Box, spaces.Discrete),
            support_multi_env=True,
        )
        self.n_agents: int | None = get_n_agents(self.env) if self.env is not None else None
        self.exploration_std = exploration_std
        self.action_scheme = action_scheme
        self.gumbel_temperature = gumbel_temperature
        self.expert_action_slice = expert_action_slice
        self.warmup_expert_prob = float(warmup_expert_prob)
        self.bc_pretrain_steps = int(bc_pretrain_steps)
        self.bc_coef = float(bc_coef)
        self.bc_source = bc_source
        self.teacher_rollout_prob = teacher_rollout_prob
        # the teacher's action at the current state of each slot (-1: none), from the last infos
        self._last_teacher_actions: np.ndarray | None = None
        self._bc_pretrained = False
        self.policy_delay = policy_delay
        self.target_policy_noise = target_policy_noise
        self.target_noise_clip = target_noise_clip
        self.n_critics = n_critics
        if _init_setup_model:
            self._setup_model()

    # -- setup -------------------------------------------------------------------------------------
    def _check_env_agents(self, env: VecEnv) -> None:
        env_agents = get_n_agents(env)
        if self.n_agents is not None and env_agents != self.n_agents:
            raise ValueError(
                f"This model's central critic was trained with {self.n_agents} agents per env copy, the env "
                f"has {env_agents}. The shared actor acts with any number of agents: load without an env "
                f"({type(self).__name__}.load(path)) and use predict/predict_actions; continuing training "
                f"needs an env with {self.n_agents} agents."
            )

    def _setup_model(self) -> None:
        if self.env is not None:
            self._check_env_agents(self.env)
        if self.n_agents is None:
            raise ValueError("MATD3 needs an env (or a saved model) to know the number of agents")
        if self.n_envs % self.n_agents != 0:
            raise ValueError(f"{self.n_envs} vec-env slots is not a multiple of {self.n_agents} agents")
        self.policy_kwargs.update(
            n_agents=self.n_agents, action_scheme=self.action_scheme, n_critics=self.n_critics
        )
        knn = issubclass(self.policy_class, KNearestPolicy)
        if knn and "critic_position_slice" not in self.policy_kwargs:
            # the k-nearest critic measures distances between the agents' positions in the observation
            position = obs_layout_slice(self.env, "position") or slice(0, 2)
            # a new dict, so that a caller's dict reused for another env does not keep this env's slice
            position_slice = (position.start or 0, position.stop)
            self.policy_kwargs = {**self.policy_kwargs, "critic_position_slice": position_slice}
        # a new dict: SB3 keeps the caller's, which may be shared with other models
        self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "n_agents": self.n_agents}
        if self.bc_source == "teacher":
            self.replay_buffer_kwargs["teacher"] = True
        if self.replay_buffer_kwargs.get("obs_segments", "auto") == "auto":
            self.replay_buffer_kwargs["obs_segments"] = auto_obs_segments(
                self.env, int(self.observation_space.shape[0])
            )
        super()._setup_model()
        self._create_aliases()
        self._setup_expert_slice()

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

    def _create_aliases(self) -> None:
        self.actor = self.policy.actor
        self.actor_target = self.policy.actor_target
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """Set a new env (same observation/action spaces and the same number of agents per copy)."""
        self._check_env_agents(env)  # type: ignore[arg-type]
        super().set_env(env, force_reset=force_reset)

    def save_replay_buffer(self, path: Any) -> None:
        """Save the replay buffer as an ``.npz`` that holds no code (:meth:`JointReplayBuffer.save`)."""
        self.replay_buffer.save(path)

    def load_replay_buffer(
        self, path: Any, truncate_last_traj: bool = True, trust_pickle: bool = False
    ) -> None:
        """Load a buffer written by :meth:`save_replay_buffer` (or, with ``trust_pickle``, an old pickle;
        :func:`sb3_mapf.maddpg.model_file.read_replay_buffer`).

        :param truncate_last_traj: SB3's option for HER buffers; a JointReplayBuffer is loaded as it was
            saved (call ``replay_buffer.truncate_last_trajectory()`` when the env starts new episodes)
        :param trust_pickle: also accept a pickled buffer (SB3's format, which can run code when loaded)
        """

        def load_pickled(file: Path) -> Any:
            super(MATD3, self).load_replay_buffer(file, truncate_last_traj)
            return self.replay_buffer

        self.replay_buffer = read_replay_buffer(path, self.n_agents, self.device, trust_pickle, load_pickled)

    # -- acting ------------------------------------------------------------------------------------
    @property
    def scheme(self) -> ActionScheme:
        """The action scheme with this model's current exploration and smoothing settings."""
        return self.policy.scheme_class(
            self.action_space,
            exploration_std=self.exploration_std,
            temperature=self.gumbel_temperature,
            target_noise=self.target_policy_noise,
            target_noise_clip=self.target_noise_clip,
        )

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """Exploration: return (actions for the env, action vectors for the buffer), one row per slot."""
        if self.num_timesteps < learning_starts:
            if self.warmup_expert_prob > 0:
                return self._guided_warmup_action(n_envs)
            return self.scheme.random(n_envs)
        with th.no_grad():
            obs = th.as_tensor(self._last_obs, dtype=th.float32, device=self.device)
            out = self.actor(obs).cpu().numpy()
        actions, vectors = self.scheme.explore(out, action_noise)
        beta = self.teacher_prob()
        if beta > 0:
            labels = self._teacher_labels(n_envs)
            taught = (np.random.uniform(size=n_envs) < beta) & (labels >= 0)
            if taught.any():
                actions = np.where(taught, labels, actions)
                vectors = np.where(taught[:, None], self.scheme.encode(np.maximum(labels, 0)), vectors)
        return actions, vectors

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
            raise ValueError(
                "bc_source='teacher' and teacher_rollout_prob need an env with a centralized teacher "
                f"(mapf_v0 teacher= one of {', '.join(map(repr, TEACHERS))}; config env.teacher); this "
                "env gives no info['teacher_action']"
            )
        return labels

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
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> Any:
        resets = reset_num_timesteps or self._last_obs is None  # SB3 resets the env then
        out = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        if resets:
            self._last_teacher_actions = None  # the labels of the new states come from its reset_infos
        return out

    def expert_actions(self, obs: np.ndarray | th.Tensor) -> Any:
        """The guide's action (argmax over ``expert_action_slice``) for each observation row."""
        if self.expert_action_slice is None:
            raise ValueError("this model has no expert_action_slice")
        start, stop = self.expert_action_slice
        return obs[..., start:stop].argmax(-1)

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

    def _bc_batch(self, batch_size: int) -> tuple[th.Tensor, th.Tensor]:
        """Observations and the actions to imitate on them: the guide's on replayed observations, or
        the teacher's on replayed next observations (only the labelled ones)."""
        data = self.replay_buffer.sample(batch_size)
        if self.bc_source == "guide":
            return data.observations, self.expert_actions(data.observations)
        keep = data.teacher_mask > 0
        return data.next_observations[keep], data.teacher_actions[keep]

    # -- learning ----------------------------------------------------------------------------------
    def pretrain_actor(self, steps: int, batch_size: int | None = None) -> float:
        """Behaviour cloning: ``steps`` cross-entropy updates of the actor to the guide on replayed obs.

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

    def _bc_term(self, scheme: ActionScheme, actor_out: th.Tensor, data: Any) -> th.Tensor | None:
        """The behaviour-cloning loss of an actor update (``None``: no labelled state in the batch)."""
        if self.bc_source == "guide":
            return scheme.bc_loss(actor_out, self.expert_actions(data.observations))
        keep = data.teacher_mask > 0
        if not keep.any():
            return None
        # the labels are of the next observations: a second actor pass, on the labelled ones
        return scheme.bc_loss(self.actor(data.next_observations[keep]), data.teacher_actions[keep])

    def train(self, gradient_steps: int, batch_size: int = 1024) -> None:
        if self.bc_pretrain_steps > 0 and not self._bc_pretrained:
            self._bc_pretrained = True
            self.pretrain_actor(self.bc_pretrain_steps, batch_size)
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        scheme = self.scheme
        actor_losses, critic_losses, agent_losses, bc_losses = [], [], [], []

        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample(batch_size)  # joint transitions: (B, N, ...)

            # Targets: y_i = r_i + gamma * (1 - d_i) * min_c Q'_c,i(o', mu'(o'))
            with th.no_grad():
                next_actions = scheme.target(self.actor_target(data.next_observations))
                next_q = th.stack(self.critic_target(data.next_observations, next_actions)).min(dim=0).values
                target_q = data.rewards + (1.0 - data.dones) * self.gamma * next_q

            # Critic: squared Bellman error per agent, summed over critics (as SB3's TD3)
            current_q = self.critic(data.observations, data.actions)
            per_agent = sum(((q - target_q) ** 2).mean(dim=0) for q in current_q)
            critic_loss = per_agent.mean()
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()
            critic_losses.append(critic_loss.item())
            agent_losses.append(per_agent.detach().cpu().numpy())

            # Actor (delayed): maximise Q_i with only agent i's own action from the current policy
            if self._n_updates % self.policy_delay == 0:
                actor_out = self.actor(data.observations)
                ego_actions = scheme.relax(actor_out)
                q = self.critic.q1_forward(data.observations, data.actions, ego_actions)
                actor_loss = -q.mean()
                if self.bc_coef > 0:
                    bc = self._bc_term(scheme, actor_out, data)
                    if bc is not None:
                        actor_loss = actor_loss + self.bc_coef * q.abs().mean().detach() * bc
                        bc_losses.append(bc.item())
                self.actor.optimizer.zero_grad()
                actor_loss.backward()
                self.actor.optimizer.step()
                actor_losses.append(actor_loss.item())
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/critic_loss", float(np.mean(critic_losses)))
        for i, loss in enumerate(np.mean(agent_losses, axis=0)):
            self.logger.record(f"train/critic_loss_agent_{i}", float(loss))
        if actor_losses:
            self.logger.record("train/actor_loss", float(np.mean(actor_losses)))
        if bc_losses:
            self.logger.record("train/bc_loss", float(np.mean(bc_losses)))

    def learn(
        self: SelfMATD3,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "MATD3",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMATD3:
        """Train for ``total_timesteps`` agent-steps (see the module docstring for what is counted).

        SB3's loop, except that ``gradient_steps=-1`` means one update per *joint* transition collected.
        """
        if self.env is not None:
            self._check_env_agents(self.env)
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        callback.on_training_start(locals(), globals())
        assert self.env is not None, "You must set the environment before calling learn()"
        assert isinstance(self.train_freq, TrainFreq)
        while self.num_timesteps < total_timesteps:
            rollout = self.collect_rollouts(
                self.env,
                train_freq=self.train_freq,
                action_noise=self.action_noise,
                callback=callback,
                learning_starts=self.learning_starts,
                replay_buffer=self.replay_buffer,
                log_interval=log_interval,
            )
            if not rollout.continue_training:
                break
            if self.num_timesteps > 0 and self.num_timesteps > self.learning_starts:
                joint_transitions = rollout.episode_timesteps // self.n_agents
                gradient_steps = self.gradient_steps if self.gradient_steps >= 0 else joint_transitions
                if gradient_steps > 0:
                    self.train(batch_size=self.batch_size, gradient_steps=gradient_steps)
        callback.on_training_end()
        return self

    # -- the model file (its format, reading and checks: sb3_mapf.maddpg.model_file) --------------------
    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), *EXCLUDED_ATTRIBUTES]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return list(TORCH_MEMBERS), []

    def save(self, path: Any, exclude: Any = None, include: Any = None) -> None:
        """SB3's zip plus ``sb3_mapf.json``, a plain description of the entries SB3 pickles, so that
        :meth:`load` never needs to unpickle a file this method wrote."""
        write_model_zip(self, path, lambda buffer: super(MATD3, self).save(buffer, exclude, include))

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfMATD3],
        path: Any,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        trust_pickle: bool = False,
        **kwargs: Any,
    ) -> SelfMATD3:
        """SB3's ``load`` without unpickling (:func:`sb3_mapf.maddpg.model_file.load_archive`, which
        :func:`sb3_mapf.load` runs too): the file is read once, the pickled ``data`` entries are rebuilt
        from ``sb3_mapf.json``, and the file must hold a model of this class.

        :param trust_pickle: let SB3 unpickle the entries the file does not describe (files of older
            versions or other code; unpickling can run arbitrary code: only for files you trust)
        :raises PickleRequiredError: (a ``ValueError``) the file needs unpickling and ``trust_pickle`` is off
        :raises ModelFileError: (a ``ValueError``) naming the file: damaged, of another class, or not
            fitting ``env``
        """
        return load_archive(
            read_archive(*read_model_bytes(path)),
            cls,
            env,
            device=device,
            trust_pickle=trust_pickle,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
        )
