"""Shared local actor and the MADDPG / MATD3 policies (SB3 ``policy_aliases``) that pair it with a critic.

* :class:`SharedActor` maps one agent's observation to an action vector. It is shared by all agents
  (parameter sharing), so one forward pass over ``(..., obs_dim)`` acts for every slot, and it does not
  depend on the number of agents: a model trained with 3 agents acts with 4, 6 or 8.
* :class:`MATD3Policy` (``MlpPolicy``): the actor, the central critic(s) and their targets;
  :class:`IndependentPolicy` and :class:`KNearestPolicy` the same with the independent or the k-nearest
  critic. The critics themselves: :mod:`sb3_mapf.maddpg.critics`.

How actor outputs become actions (what the critic sees, the executed action, exploration) is the action
scheme's: :mod:`sb3_mapf.maddpg.action_schemes`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_mapf.defaults import default_net_arch
from sb3_mapf.envs.actions import N_ACTIONS
from sb3_mapf.maddpg.action_schemes import action_scheme_class
from sb3_mapf.maddpg.buffers import action_vector_dim
from sb3_mapf.maddpg.critics import CentralCritic, IndependentCritic, KNearestCritic
from sb3_mapf.maddpg.greedy_prior import RESIDUAL_BOUND, GreedyPrior
from sb3_mapf.maddpg.window_encoder import WindowEncoder, check_actor_arch

__all__ = [
    "CentralCritic",
    "IndependentCritic",
    "IndependentPolicy",
    "KNearestCritic",
    "KNearestPolicy",
    "MATD3Policy",
    "MlpPolicy",
    "SharedActor",
]


class SharedActor(nn.Module):
    """Local, parameter-shared actor: ``obs (..., obs_dim) -> action vector (..., action_dim)``.

    :param obs_dim: observation size of one agent
    :param action_dim: action vector size
    :param net_arch: hidden layer sizes
    :param activation_fn: activation between hidden layers
    :param squash: end with tanh (Box and ``gaussian_argmax``); ``False`` outputs logits (Gumbel-softmax)
    :param arch: one of :data:`~sb3_mapf.maddpg.window_encoder.ACTOR_ARCHS`: ``"mlp"`` feeds the flat
        observation to the MLP; ``"cnn"`` first runs
        :class:`~sb3_mapf.maddpg.window_encoder.WindowEncoder` over the 9x9 maps of a ``mapf_v0``
        observation (``obs_dim`` must be a layout's size) and feeds its features to the MLP;
        ``"greedy_prior"`` adds the MLP's output, bounded (``RESIDUAL_BOUND * tanh``), to
        :class:`~sb3_mapf.maddpg.greedy_prior.GreedyPrior`'s scores (logits only), its last layer
        starting at zero: a fresh actor ranks the moves as the greedy rule does behind the pibt shield,
        a trained one breaks that rule's ties
    :param obs_extras: the observation's optional channels (``env.obs_extras``): ``"greedy_prior"``
        reads its ``cost_to_go`` channel; the other architectures ignore it
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        squash: bool = True,
        arch: str = "mlp",
        obs_extras: Sequence[str] = (),
    ):
        super().__init__()
        self.obs_dim = obs_dim
        self.action_dim = action_dim
        self.squash = squash
        self.arch = check_actor_arch(arch)
        # "mlp" builds exactly what it always did (same modules, same order: same weights for a seed)
        self.encoder = WindowEncoder(obs_dim, activation_fn) if arch == "cnn" else None
        in_dim = obs_dim if self.encoder is None else self.encoder.out_dim
        self.mu = nn.Sequential(
            *create_mlp(in_dim, action_dim, net_arch, activation_fn, squash_output=squash)
        )
        self.prior = None
        if arch == "greedy_prior":
            if squash or action_dim != N_ACTIONS:
                raise ValueError(
                    f"actor_arch 'greedy_prior' scores the {N_ACTIONS} moves of a Discrete action (logits), "
                    f"got action_dim {action_dim}, squash {squash}"
                )
            self.prior = GreedyPrior(obs_dim, obs_extras)
            last = self.mu[-1]
            nn.init.zeros_(last.weight)  # the residual starts at zero: the greedy rule itself
            nn.init.zeros_(last.bias)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        # not while tracing for export: the traced graph has a fixed input size anyway
        if not th.jit.is_tracing() and obs.shape[-1] != self.obs_dim:
            raise ValueError(
                f"the actor takes observations of {self.obs_dim} values, got shape {tuple(obs.shape)}"
            )
        if self.prior is not None:
            return self.prior(obs) + RESIDUAL_BOUND * th.tanh(self.mu(obs))
        if self.encoder is None:
            return self.mu(obs)
        lead = obs.shape[:-1]  # (..., obs_dim): any batch and agent dimensions
        out = self.mu(self.encoder(obs.reshape(-1, self.obs_dim)))
        return out.reshape(*lead, self.action_dim)


class MATD3Policy(BasePolicy):
    """Actor, central critic(s) and their targets for MADDPG / MATD3.

    :param observation_space: one agent's observation space (flat Box)
    :param action_space: one agent's action space (Discrete or flat Box)
    :param lr_schedule: learning rate schedule (actor and critic)
    :param n_agents: agents per env copy (the critic's N)
    :param net_arch: ``dict(pi=[...], qf=[...])`` or one list for both. Default: the paper's,
        :func:`sb3_mapf.defaults.default_net_arch` (actor ``[256, 256]``, critic ``[512, 512, 512, 512]``)
    :param activation_fn: activation function
    :param action_scheme: relaxation of Discrete actions, a key of
        :data:`~sb3_mapf.maddpg.action_schemes.ACTION_SCHEMES` (Box actions: always
        :class:`~sb3_mapf.maddpg.action_schemes.BoxActions`)
    :param n_critics: number of central critics
    :param optimizer_class: optimizer
    :param optimizer_kwargs: optimizer keyword arguments
    :param actor_arch: the shared actor's architecture, one of
        :data:`~sb3_mapf.maddpg.window_encoder.ACTOR_ARCHS` (``"mlp"``, the default, or ``"cnn"``: 3x3
        convolutions over the observation's 9x9 maps before the ``pi`` MLP; or ``"greedy_prior"``;
        see :class:`SharedActor`)
    :param obs_extras: the observation's optional channels, for ``actor_arch="greedy_prior"``
    """

    #: The critic's class: what it sees of the joint observation (the central one sees all N agents).
    critic_class: type[CentralCritic] = CentralCritic

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        *,
        n_agents: int = 1,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        action_scheme: str = "gumbel_softmax",
        n_critics: int = 2,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        actor_arch: str = "mlp",
        obs_extras: Sequence[str] = (),
    ):
        if not (isinstance(observation_space, spaces.Box) and len(observation_space.shape) == 1):
            raise ValueError(f"MATD3Policy needs a flat Box observation space, got {observation_space}")
        self.actor_arch = check_actor_arch(actor_arch)
        self.obs_extras = list(obs_extras)
        #: :class:`~sb3_mapf.maddpg.action_schemes.ActionScheme` subclass: the actor's head, the greedy action
        self.scheme_class = action_scheme_class(action_scheme, action_space)
        self.discrete = isinstance(action_space, spaces.Discrete)
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=not self.discrete,
            normalize_images=False,
        )
        if net_arch is None:
            net_arch = default_net_arch()
        if isinstance(net_arch, list):
            net_arch = dict(pi=list(net_arch), qf=list(net_arch))
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.n_agents = n_agents
        self.action_scheme = action_scheme
        self.n_critics = n_critics
        self.obs_dim = int(observation_space.shape[0])
        self.action_dim = action_vector_dim(action_space)
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        def make_actor() -> SharedActor:
            return SharedActor(
                self.obs_dim,
                self.action_dim,
                self.net_arch["pi"],
                self.activation_fn,
                squash=self.scheme_class.squash,
                arch=self.actor_arch,
                obs_extras=self.obs_extras,
            )

        def make_critic() -> CentralCritic:
            return self.critic_class(
                self.obs_dim,
                self.action_dim,
                self.n_agents,
                self.net_arch["qf"],
                self.activation_fn,
                self.n_critics,
                **self._critic_kwargs(),
            )

        self.actor, self.actor_target = make_actor(), make_actor()
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.actor.optimizer = self.optimizer_class(
            self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )
        self.critic, self.critic_target = make_critic(), make_critic()
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic.optimizer = self.optimizer_class(
            self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )
        # target networks are never trained directly
        self.actor_target.train(False)
        self.critic_target.train(False)

    def _critic_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :attr:`critic_class` beyond the common ones (none for the full critic)."""
        return {}

    def set_n_agents(self, n_agents: int) -> None:
        """Train on teams of ``n_agents`` from now on: the critics and their targets keep their weights.

        :raises ValueError: when :attr:`critic_class` cannot (``any_team_size`` False: the full stack)
        """
        for critic in (self.critic, self.critic_target):
            critic.set_n_agents(n_agents)
        self.n_agents = int(n_agents)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                n_agents=self.n_agents,
                net_arch=self.net_arch,
                activation_fn=self.activation_fn,
                action_scheme=self.action_scheme,
                n_critics=self.n_critics,
                lr_schedule=self._dummy_schedule,
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                actor_arch=self.actor_arch,
                obs_extras=self.obs_extras,
            )
        )
        return data

    # -- acting ------------------------------------------------------------------------------------
    def forward(self, observation: th.Tensor, deterministic: bool = True) -> th.Tensor:
        return self._predict(observation, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        # exploration noise is added by the algorithm (training only); predict is always the greedy action
        return self.scheme_class.greedy(self.actor(observation))

    def set_training_mode(self, mode: bool) -> None:
        self.actor.train(mode)
        self.critic.train(mode)
        self.training = mode


class IndependentPolicy(MATD3Policy):
    """:class:`MATD3Policy` with :class:`IndependentCritic` critics (independent shared DDPG/TD3)."""

    critic_class = IndependentCritic


MlpPolicy = MATD3Policy


class KNearestPolicy(MATD3Policy):
    """:class:`MATD3Policy` with :class:`KNearestCritic` critics: the central critic for large teams.

    Parameters as :class:`MATD3Policy`, plus:

    :param critic_k: neighbours each agent's critic sees
    :param critic_radius: neighbour radius in the units of the observation's positions (mapf_v0: the
        normalised ``(x / width, y / height)``); ``None``: the ``critic_k`` nearest at any distance
    :param critic_position_slice: ``(start, stop)`` of the position inside one observation. MATD3 fills it
        from the env's ``obs_layout.position`` when not given, else ``(0, 2)`` (mapf_v0's personal vector)
    """

    critic_class = KNearestCritic

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        critic_k: int = 4,
        critic_radius: float | None = None,
        critic_position_slice: tuple[int, int] | slice = (0, 2),
        **kwargs: Any,
    ):
        # the critic checks and normalises them when _build constructs it
        self.critic_k = critic_k
        self.critic_radius = critic_radius
        self.critic_position_slice = critic_position_slice
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _critic_kwargs(self) -> dict[str, Any]:
        return dict(k=self.critic_k, radius=self.critic_radius, position_slice=self.critic_position_slice)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            critic_k=self.critic.k,
            critic_radius=self.critic.radius,
            critic_position_slice=self.critic.position_slice,
        )
        return data
