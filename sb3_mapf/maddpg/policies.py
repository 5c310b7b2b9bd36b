"""Shared local actor and central critic for MADDPG / MATD3.

* :class:`SharedActor` maps one agent's observation to an action vector. It is shared by all agents
  (parameter sharing), so one forward pass over ``(..., obs_dim)`` acts for every slot, and it does not
  depend on the number of agents: a model trained with 3 agents acts with 4, 6 or 8.
* :class:`CentralCritic` gives ``Q_i`` for every agent ``i`` of one env copy with **shared weights and
  ego-first ordering**: agent ``i``'s input is ``[o_i, a_i, o_{i+1}, a_{i+1}, ..., o_{i-1}, a_{i-1}]``
  (indices mod N), so the first block always belongs to the agent whose value is estimated. The N
  rotations are stacked into the batch and evaluated with one matmul per layer.
* :class:`IndependentCritic` / :class:`IndependentPolicy`: the same with each agent's critic seeing only its
  own observation and action (the "independent DDPG/TD3" baseline).
* :class:`KNearestCritic` / :class:`KNearestPolicy`: agent ``i``'s critic sees ``i`` first and then its ``k``
  nearest agents within a radius (nearest first, "nobody" blocks when fewer are in range), so its input is
  ``(1 + k)`` blocks whatever N is and the update costs O(N * k) instead of O(N²).

How actor outputs become actions (what the critic sees, the executed action, exploration) is the action
scheme's: :mod:`sb3_mapf.maddpg.action_schemes`.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_mapf.maddpg.action_schemes import action_scheme_class
from sb3_mapf.maddpg.buffers import action_vector_dim
from sb3_mapf.maddpg.neighbours import nearest_agents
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
        observation (``obs_dim`` must be a layout's size) and feeds its features to the MLP
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        squash: bool = True,
        arch: str = "mlp",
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

    def forward(self, obs: th.Tensor) -> th.Tensor:
        # not while tracing for export: the traced graph has a fixed input size anyway
        if not th.jit.is_tracing() and obs.shape[-1] != self.obs_dim:
            raise ValueError(
                f"the actor takes observations of {self.obs_dim} values, got shape {tuple(obs.shape)}"
            )
        if self.encoder is None:
            return self.mu(obs)
        lead = obs.shape[:-1]  # (..., obs_dim): any batch and agent dimensions
        out = self.mu(self.encoder(obs.reshape(-1, self.obs_dim)))
        return out.reshape(*lead, self.action_dim)


class CentralCritic(nn.Module):
    """Central critic(s) ``Q_c(o_1..o_N, a_1..a_N) -> (Q_1..Q_N)`` with ego-first ordering, shared weights.

    :param obs_dim: observation size of one agent
    :param action_dim: action vector size of one agent
    :param n_agents: N, agents per env copy (fixed: the input is N * (obs_dim + action_dim))
    :param net_arch: hidden layer sizes
    :param activation_fn: activation between hidden layers
    :param n_critics: number of independent critics (2 for MATD3's clipped double Q)
    """

    #: Whether the weights fit any N (a growing-team curriculum needs it): not the full stack's N blocks.
    any_team_size: ClassVar[bool] = False

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        n_agents: int,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        n_critics: int = 2,
    ):
        super().__init__()
        self.obs_dim, self.action_dim, self.n_agents, self.n_critics = (
            obs_dim,
            action_dim,
            n_agents,
            n_critics,
        )
        in_dim = self.input_dim()
        self.q_networks = nn.ModuleList(
            [nn.Sequential(*create_mlp(in_dim, 1, net_arch, activation_fn)) for _ in range(n_critics)]
        )
        self._set_rotation(n_agents)

    def _set_rotation(self, n_agents: int) -> None:
        # rotation[i, k] = (i + k) mod N: block k of agent i's input comes from agent (i + k) mod N
        device = self.rotation.device if hasattr(self, "rotation") else None  # kept where .to() moved it
        idx = th.arange(n_agents, device=device)
        self.register_buffer("rotation", (idx[:, None] + idx[None, :]) % n_agents, persistent=False)

    def set_n_agents(self, n_agents: int) -> None:
        """Train on teams of ``n_agents`` from now on (critics whose weights fit any N only).

        :raises ValueError: for a critic whose input size is fixed by N (the full stack)
        """
        if not self.any_team_size:
            raise ValueError(
                f"{type(self).__name__} takes N * (obs + action) inputs, fixed at N = {self.n_agents}; "
                f"it cannot train with {n_agents} agents"
            )
        self.n_agents = int(n_agents)
        self._set_rotation(self.n_agents)

    def n_input_blocks(self) -> int:
        """How many agents' ``(observation, action)`` blocks one critic input holds: all N."""
        return self.n_agents

    def input_dim(self) -> int:
        """Size of one agent's critic input."""
        return self.n_input_blocks() * (self.obs_dim + self.action_dim)

    def joint_input(
        self, obs: th.Tensor, actions: th.Tensor, ego_actions: th.Tensor | None = None
    ) -> th.Tensor:
        """The stacked critic inputs of every agent: ``(B, N, N * (obs_dim + action_dim))``.

        :param obs: ``(B, N, obs_dim)`` observations of the N agents of one env copy at one time step
        :param actions: ``(B, N, action_dim)`` their actions
        :param ego_actions: if given, agent ``i``'s own action in its input is replaced by
            ``ego_actions[:, i]`` (the actor update: only ``a_i = mu(o_i)`` carries the gradient to ``Q_i``)
        """
        if obs.shape[1] != self.n_agents:
            raise ValueError(f"critic built for {self.n_agents} agents, got observations of {obs.shape[1]}")
        x = th.cat([obs, actions], dim=-1)[:, self.rotation]  # (B, N_ego, N_block, D + A)
        if ego_actions is not None:
            ego = th.cat([obs, ego_actions], dim=-1)  # block 0 of agent i is agent i itself
            x = th.cat([ego.unsqueeze(2), x[:, :, 1:]], dim=2)
        return x.reshape(obs.shape[0], self.n_agents, -1)

    def forward(
        self, obs: th.Tensor, actions: th.Tensor, ego_actions: th.Tensor | None = None
    ) -> tuple[th.Tensor, ...]:
        """Q values ``(B, N)`` of every agent, one tensor per critic."""
        x = self.joint_input(obs, actions, ego_actions)
        return tuple(q(x).squeeze(-1) for q in self.q_networks)

    def q1_forward(
        self, obs: th.Tensor, actions: th.Tensor, ego_actions: th.Tensor | None = None
    ) -> th.Tensor:
        """First critic only (the actor update of TD3)."""
        return self.q_networks[0](self.joint_input(obs, actions, ego_actions)).squeeze(-1)


class MATD3Policy(BasePolicy):
    """Actor, central critic(s) and their targets for MADDPG / MATD3.

    :param observation_space: one agent's observation space (flat Box)
    :param action_space: one agent's action space (Discrete or flat Box)
    :param lr_schedule: learning rate schedule (actor and critic)
    :param n_agents: agents per env copy (the critic's N)
    :param net_arch: ``dict(pi=[...], qf=[...])`` or one list for both. Default: actor ``[256, 256]``,
        critic ``[512, 512, 512, 512]``: the paper's "five layers of 512" read as five linear layers
        (four hidden of 512 and the output)
    :param activation_fn: activation function
    :param action_scheme: relaxation of Discrete actions, a key of
        :data:`~sb3_mapf.maddpg.action_schemes.ACTION_SCHEMES` (Box actions: always
        :class:`~sb3_mapf.maddpg.action_schemes.BoxActions`)
    :param n_critics: number of central critics
    :param optimizer_class: optimizer
    :param optimizer_kwargs: optimizer keyword arguments
    :param actor_arch: the shared actor's architecture, one of
        :data:`~sb3_mapf.maddpg.window_encoder.ACTOR_ARCHS` (``"mlp"``, the default, or ``"cnn"``: 3x3
        convolutions over the observation's 9x9 maps before the ``pi`` MLP; see :class:`SharedActor`)
    """

    #: The critic's class: what it sees of the joint observation (the central one sees all N agents).
    critic_class: type[CentralCritic] = CentralCritic

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        n_agents: int = 1,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        action_scheme: str = "gumbel_softmax",
        n_critics: int = 2,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        actor_arch: str = "mlp",
    ):
        if not (isinstance(observation_space, spaces.Box) and len(observation_space.shape) == 1):
            raise ValueError(f"MATD3Policy needs a flat Box observation space, got {observation_space}")
        self.actor_arch = check_actor_arch(actor_arch)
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
            net_arch = dict(pi=[256, 256], qf=[512, 512, 512, 512])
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


class IndependentCritic(CentralCritic):
    """Per-agent critic ``Q(o_i, a_i)``: same widths as the central critic, no other agent's input.

    Drop-in for :class:`CentralCritic` (same call signature and ``(B, N)`` outputs), so the MADDPG/MATD3
    update runs unchanged: that is what makes the comparison "central critic vs. not" and nothing else.
    """

    any_team_size = True

    def n_input_blocks(self) -> int:
        """One block: the agent's own observation and action."""
        return 1

    def joint_input(
        self, obs: th.Tensor, actions: th.Tensor, ego_actions: th.Tensor | None = None
    ) -> th.Tensor:
        """Each agent's own block only: ``(B, N, obs_dim + action_dim)``."""
        return th.cat([obs, actions if ego_actions is None else ego_actions], dim=-1)


class IndependentPolicy(MATD3Policy):
    """:class:`MATD3Policy` with :class:`IndependentCritic` critics (independent shared DDPG/TD3)."""

    critic_class = IndependentCritic


MlpPolicy = MATD3Policy


def _position_slice(value: Any, obs_dim: int) -> tuple[int, int]:
    """``(start, stop)`` of the position inside an observation of ``obs_dim`` values, checked."""
    if isinstance(value, slice):
        if value.step not in (None, 1):
            raise ValueError(f"critic_position_slice must be contiguous, got {value!r}")
        value = (0 if value.start is None else value.start, obs_dim if value.stop is None else value.stop)
    try:  # saved models hold it as a JSON list
        start, stop = (int(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"critic_position_slice must be (start, stop), got {value!r}") from None
    if not 0 <= start < stop <= obs_dim:
        raise ValueError(
            f"critic_position_slice {value!r} must satisfy 0 <= start < stop <= {obs_dim} "
            "(the observation size)"
        )
    return start, stop


class KNearestCritic(CentralCritic):
    """Central critic(s) over each agent and its ``k`` nearest agents: ``(1 + k)`` input blocks for any N.

    Agent ``i``'s input is ``[o_i, a_i, (p, p * o_j, p * a_j) for j in its k nearest, nearest first]`` with
    ``p = 1`` for a neighbour and ``p = 0`` for "nobody" (fewer than ``k`` other agents within ``radius``,
    including teams with ``N - 1 < k``): the flag tells an absent neighbour from one whose observation is
    zero. Same ego-first sharing as :class:`CentralCritic`: one network for every agent, the N agents
    stacked into the batch. The weights do not depend on N.

    Selection (:func:`~sb3_mapf.maddpg.neighbours.nearest_agents`): Euclidean distance between the
    observations' position values ``obs[..., position_slice]``; equal distances keep the ego-relative index
    order ``(j - i) mod N``. So ``Q_i`` does not depend on how the other agents are numbered whenever their
    distances to ``i`` differ. In mapf_v0 the position is ``(x / width, y / height)``, so ``radius`` is in
    those normalised units (on a 32 x 32 map, 0.25 is 8 cells; on a non-square map the units differ per axis).

    :param obs_dim: observation size of one agent
    :param action_dim: action vector size of one agent
    :param n_agents: N of the training env (kept for the interface; the network accepts any N)
    :param net_arch: hidden layer sizes
    :param activation_fn: activation between hidden layers
    :param n_critics: number of independent critics
    :param k: neighbours each agent's critic sees (>= 1)
    :param radius: only neighbours within this distance (units of the positions); ``None``: no limit
    :param position_slice: ``(start, stop)`` of the position values inside one observation
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        n_agents: int,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        n_critics: int = 2,
        k: int = 4,
        radius: float | None = None,
        position_slice: tuple[int, int] | slice = (0, 2),
    ):
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise ValueError(f"critic_k must be a positive integer, got {k!r}")
        if radius is not None and (
            isinstance(radius, bool) or not isinstance(radius, int | float | np.number) or not radius > 0
        ):
            raise ValueError(f"critic_radius must be a positive number or None (no limit), got {radius!r}")
        # set before CentralCritic.__init__, which sizes the networks with input_dim()
        self.k = int(k)
        self.radius = None if radius is None else float(radius)
        self.position_slice = _position_slice(position_slice, obs_dim)
        super().__init__(obs_dim, action_dim, n_agents, net_arch, activation_fn, n_critics)

    any_team_size = True

    def n_input_blocks(self) -> int:
        """The agent itself and its ``k`` neighbour slots."""
        return 1 + self.k

    def input_dim(self) -> int:
        """``(obs_dim + action_dim)`` for the ego, ``1 + obs_dim + action_dim`` per neighbour slot."""
        block = self.obs_dim + self.action_dim
        return block + self.k * (1 + block)

    def neighbours(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """``index (B, N, k)`` and ``present (B, N, k)`` of each agent's neighbour slots (no gradient)."""
        start, stop = self.position_slice
        return nearest_agents(obs[..., start:stop], self.k, self.radius)

    def joint_input(
        self, obs: th.Tensor, actions: th.Tensor, ego_actions: th.Tensor | None = None
    ) -> th.Tensor:
        """Each agent's block and its neighbours' flagged blocks: ``(B, N, input_dim())``, any N >= 1.

        :param obs: ``(B, N, obs_dim)`` observations of the N agents of one env copy at one time step
        :param actions: ``(B, N, action_dim)`` their actions (the neighbours' blocks)
        :param ego_actions: if given, agent ``i``'s own action (block 0) is ``ego_actions[:, i]``
        """
        batch, n_agents, _ = obs.shape
        index, present = self.neighbours(obs)
        x = th.cat([obs, actions], dim=-1)
        rows = th.arange(batch, device=obs.device)[:, None, None]
        # masked_fill rather than a product with the flag: a nobody block is exactly 0 even for inf inputs
        blocks = x[rows, index].masked_fill(~present.unsqueeze(-1), 0.0)  # (B, N, k, D + A)
        others = th.cat([present.unsqueeze(-1).to(x.dtype), blocks], dim=-1)  # (B, N, k, 1 + D + A)
        ego = x if ego_actions is None else th.cat([obs, ego_actions], dim=-1)
        return th.cat([ego, others.reshape(batch, n_agents, -1)], dim=-1)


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
