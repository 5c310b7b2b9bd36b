"""The critics of the MADDPG family: what each agent's ``Q_i`` sees of the joint observation and actions.

* :class:`CentralCritic` gives ``Q_i`` for every agent ``i`` of one env copy with **shared weights and
  ego-first ordering**: agent ``i``'s input is ``[o_i, a_i, o_{i+1}, a_{i+1}, ..., o_{i-1}, a_{i-1}]``
  (indices mod N), so the first block always belongs to the agent whose value is estimated. The N
  rotations are stacked into the batch and evaluated with one matmul per layer.
* :class:`IndependentCritic`: the same with each agent's critic seeing only its own observation and action
  (the "independent DDPG/TD3" baseline).
* :class:`KNearestCritic`: agent ``i``'s critic sees ``i`` first and then its ``k`` nearest agents within a
  radius (nearest first, "nobody" blocks when fewer are in range), so its input is ``(1 + k)`` blocks
  whatever N is and the update costs O(N * k) instead of O(N²).

The policies that pair them with the shared actor: :mod:`sb3_mapf.maddpg.policies`.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn

from sb3_mapf.maddpg.neighbours import nearest_agents

__all__ = ["CentralCritic", "IndependentCritic", "KNearestCritic"]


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
