"""MADDPG: a configuration of :class:`~sb3_mapf.maddpg.matd3.MATD3`, as SB3's DDPG is of TD3.

One central critic, the actor updated at every critic update, no target policy smoothing.
"""

from __future__ import annotations

from typing import Any, TypeVar

import torch as th
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_mapf.defaults import GAMMA
from sb3_mapf.maddpg.guidance import TeacherProb
from sb3_mapf.maddpg.matd3 import MATD3
from sb3_mapf.maddpg.policies import MATD3Policy

SelfMADDPG = TypeVar("SelfMADDPG", bound="MADDPG")

__all__ = ["MADDPG"]


class MADDPG(MATD3):
    """Multi-agent DDPG with a shared local actor and one central critic (Lowe et al. 2017; the paper).

    Parameters as :class:`~sb3_mapf.maddpg.matd3.MATD3` without ``policy_delay``, ``target_policy_noise``,
    ``target_noise_clip`` and ``n_critics`` (fixed to 1, 0, 0 and 1).
    """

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
        precision: str = "float32",
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        super().__init__(
            policy=policy,
            env=env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            exploration_std=exploration_std,
            action_scheme=action_scheme,
            expert_action_slice=expert_action_slice,
            warmup_expert_prob=warmup_expert_prob,
            bc_pretrain_steps=bc_pretrain_steps,
            bc_coef=bc_coef,
            bc_source=bc_source,
            teacher_rollout_prob=teacher_rollout_prob,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            policy_delay=1,
            target_policy_noise=0.0,
            target_noise_clip=0.0,
            n_critics=1,
            precision=precision,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        if _init_setup_model:
            self._setup_model()

    def learn(
        self: SelfMADDPG,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "MADDPG",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMADDPG:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
