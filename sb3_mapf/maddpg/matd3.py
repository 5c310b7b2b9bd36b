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

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, RolloutReturn, Schedule, TrainFreq
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.common.vec_env import VecEnv

from sb3_mapf.defaults import GAMMA
from sb3_mapf.maddpg.action_schemes import ActionScheme
from sb3_mapf.maddpg.buffers import JointReplayBuffer
from sb3_mapf.maddpg.guidance import GuidanceMixin, TeacherProb, check_guide_options
from sb3_mapf.maddpg.labels import BC_SOURCES
from sb3_mapf.maddpg.obs_layout import auto_obs_segments, obs_layout_slice
from sb3_mapf.maddpg.persistence import PersistenceMixin
from sb3_mapf.maddpg.policies import IndependentPolicy, KNearestPolicy, MATD3Policy, MlpPolicy
from sb3_mapf.vec_env import get_n_agents

SelfMATD3 = TypeVar("SelfMATD3", bound="MATD3")

# obs_layout_slice and auto_obs_segments live in sb3_mapf.maddpg.obs_layout; named here for older imports
__all__ = ["BC_SOURCES", "MATD3", "PRECISIONS", "auto_obs_segments", "obs_layout_slice"]

#: Values of ``precision``: the arithmetic of the gradient updates.
PRECISIONS = ("float32", "bfloat16")


class MATD3(GuidanceMixin, PersistenceMixin, OffPolicyAlgorithm):
    """Multi-agent TD3 (and, configured as :class:`~sb3_mapf.MADDPG`, MADDPG) for parameter-shared envs.

    One shared actor acts from each agent's own observation (decentralized execution); the central
    critic(s) see the observations and actions of all N agents of one env copy and give one Q value per
    agent for per-agent rewards (see :mod:`sb3_mapf.maddpg.policies`). The expert guidance options
    (``expert_action_slice`` to ``teacher_rollout_prob``): :class:`~sb3_mapf.maddpg.guidance.GuidanceMixin`.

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
    :param gamma: discount (the paper's, :data:`sb3_mapf.defaults.GAMMA`)
    :param train_freq: update every ``train_freq`` vec-env steps
    :param gradient_steps: updates per rollout; -1: one per joint transition collected
    :param action_noise: exploration noise for Box actions (an SB3 ``ActionNoise`` of the action shape;
        it is vectorized over slots automatically). ``None``: Gaussian with ``exploration_std``
    :param exploration_std: std of the Gaussian exploration noise on the actor's outputs in [-1, 1]
        (Box actions without ``action_noise``, and the 9 outputs in ``gaussian_argmax``)
    :param action_scheme: relaxation of Discrete actions, a key of
        :data:`~sb3_mapf.maddpg.action_schemes.ACTION_SCHEMES`: ``"gumbel_softmax"`` (default, chosen by
        ``benchmarks/discrete_relaxation.py``, see docs/results/DISCRETE_RELAXATION.md) or
        ``"gaussian_argmax"`` (the paper's); ignored for Box actions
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
        ``expert_action_slice``; ``"teacher"`` the centralized teacher (``make_vec_env(teacher=...)``):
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
    :param precision: arithmetic of the networks' forward and backward passes in ``train``, one of
        :data:`PRECISIONS`: ``"float32"``, or ``"bfloat16"`` autocast (weights, optimiser and losses stay
        float32). bfloat16 pays only where the hardware multiplies it natively (AVX-512 BF16 / AMX CPUs,
        recent GPUs): ``benchmarks/train_throughput.py`` prints both on the machine at hand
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
    precision: str = "float32"  # for files saved before it existed

    def __init__(
        self,
        policy: str | type[MATD3Policy],
        env: GymEnv | None,
        learning_rate: float | Schedule = 1e-3,
        buffer_size: int = 1_000_000,
        learning_starts: int = 2_000,
        batch_size: int = 1024,
        tau: float = 0.01,
        gamma: float = GAMMA,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        *,
        action_noise: ActionNoise | None = None,
        exploration_std: float = 0.1,
        action_scheme: str = "gumbel_softmax",
        expert_action_slice: tuple[int, int] | None = None,
        warmup_expert_prob: float = 0.0,
        bc_pretrain_steps: int = 0,
        bc_coef: float = 0.0,
        bc_source: str = "guide",
        teacher_rollout_prob: TeacherProb = 0.0,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = True,
        policy_delay: int = 2,
        target_policy_noise: float = 0.2,
        target_noise_clip: float = 0.5,
        n_critics: int = 2,
        precision: str = "float32",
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
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {list(PRECISIONS)}, got {precision!r}")
        check_guide_options(warmup_expert_prob, bc_pretrain_steps, bc_coef, bc_source, teacher_rollout_prob)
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
        self.precision = precision
        self._init_guidance(
            expert_action_slice,
            warmup_expert_prob,
            bc_pretrain_steps,
            bc_coef,
            bc_source,
            teacher_rollout_prob,
        )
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
        self.replay_buffer_kwargs = self._guidance_buffer_kwargs(
            {**self.replay_buffer_kwargs, "n_agents": self.n_agents}
        )
        if self.replay_buffer_kwargs.get("obs_segments", "auto") == "auto":
            self.replay_buffer_kwargs["obs_segments"] = auto_obs_segments(
                self.env, int(self.observation_space.shape[0])
            )
        super()._setup_model()
        self._create_aliases()
        self._setup_expert_slice()

    def _create_aliases(self) -> None:
        self.actor = self.policy.actor
        self.actor_target = self.policy.actor_target
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """Set a new env (same observation/action spaces and the same number of agents per copy)."""
        self._check_env_agents(env)  # type: ignore[arg-type]
        super().set_env(env, force_reset=force_reset)

    # -- acting ------------------------------------------------------------------------------------
    @property
    def scheme(self) -> ActionScheme:
        """The action scheme with this model's current exploration and smoothing settings."""
        return self.policy.scheme_class(
            self.action_space,
            exploration_std=self.exploration_std,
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
        return self._teacher_rollout(actions, vectors, n_envs)

    # -- learning ----------------------------------------------------------------------------------
    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        if self.env is not None:
            self._check_env_agents(self.env)
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """SB3's rollout, reporting the *joint* transitions collected as ``episode_timesteps``.

        SB3's ``learn`` reads ``episode_timesteps`` only to size ``gradient_steps=-1`` (one update per
        step collected); a step here is ``n_envs * N`` agent-steps but ``n_envs`` joint transitions, and
        one update per joint transition is what ``-1`` means for this algorithm. So ``learn`` is SB3's.
        """
        rollout = super().collect_rollouts(
            env, callback, train_freq, replay_buffer, action_noise, learning_starts, log_interval
        )
        assert self.n_agents is not None
        return RolloutReturn(
            rollout.episode_timesteps // self.n_agents, rollout.n_episodes, rollout.continue_training
        )

    def _autocast(self) -> th.autocast:
        """The ``precision`` context of the networks' passes (a no-op for float32)."""
        return th.autocast(self.device.type, dtype=th.bfloat16, enabled=self.precision == "bfloat16")

    def train(self, gradient_steps: int, batch_size: int = 1024) -> None:
        self._pretrain_once(batch_size)
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        scheme = self.scheme
        actor_losses, critic_losses, agent_losses, bc_losses = [], [], [], []

        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample(batch_size)  # joint transitions: (B, N, ...)

            # Targets: y_i = r_i + gamma * (1 - d_i) * min_c Q'_c,i(o', mu'(o'))
            with th.no_grad(), self._autocast():
                next_actions = scheme.target(self.actor_target(data.next_observations))
                next_q = th.stack(self.critic_target(data.next_observations, next_actions)).min(dim=0).values
            target_q = data.rewards + (1.0 - data.dones) * self.gamma * next_q.float()

            # Critic: squared Bellman error per agent, summed over critics (as SB3's TD3)
            with self._autocast():
                current_q = self.critic(data.observations, data.actions)
            per_agent = sum(((q.float() - target_q) ** 2).mean(dim=0) for q in current_q)
            critic_loss = per_agent.mean()
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()
            critic_losses.append(critic_loss.item())
            agent_losses.append(per_agent.detach().cpu().numpy())

            # Actor (delayed): maximise Q_i with only agent i's own action from the current policy
            if self._n_updates % self.policy_delay == 0:
                with self._autocast():
                    actor_out = self.actor(data.observations)
                    q = self.critic.q1_forward(data.observations, data.actions, scheme.relax(actor_out))
                actor_out, q = actor_out.float(), q.float()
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
        """Train for ``total_timesteps`` agent-steps (see the module docstring for what is counted)."""
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
