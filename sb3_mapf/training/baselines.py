"""The independent critic: MADDPG/MATD3 with each agent's critic seeing only its own observation and action.

The benchmark's ``ddpg`` / ``td3`` methods (:data:`sb3_mapf.methods.METHODS`) use it as the policy alias
``"IndependentPolicy"`` of :class:`~sb3_mapf.MATD3` (and so of :class:`~sb3_mapf.MADDPG`).
"""

from __future__ import annotations

import torch as th

from sb3_mapf.maddpg.matd3 import MATD3
from sb3_mapf.maddpg.policies import CentralCritic, MATD3Policy

__all__ = ["IndependentCritic", "IndependentPolicy"]


class IndependentCritic(CentralCritic):
    """Per-agent critic ``Q(o_i, a_i)``: same widths as the central critic, no other agent's input.

    Drop-in for :class:`~sb3_mapf.maddpg.policies.CentralCritic` (same call signature and
    ``(B, N)`` outputs), so the MADDPG/MATD3 update runs unchanged: that is what makes the
    comparison "central critic vs. not" and nothing else.
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        n_agents: int,
        net_arch: list[int],
        activation_fn: type[th.nn.Module] = th.nn.ReLU,
        n_critics: int = 2,
    ) -> None:
        # built as a 1-agent central critic: input obs_dim + action_dim
        super().__init__(obs_dim, action_dim, 1, net_arch, activation_fn, n_critics)
        self.n_agents = n_agents

    def joint_input(
        self, obs: th.Tensor, actions: th.Tensor, ego_actions: th.Tensor | None = None
    ) -> th.Tensor:
        """Each agent's own block only: ``(B, N, obs_dim + action_dim)``."""
        return th.cat([obs, actions if ego_actions is None else ego_actions], dim=-1)


class IndependentPolicy(MATD3Policy):
    """:class:`~sb3_mapf.maddpg.policies.MATD3Policy` with :class:`IndependentCritic` critics."""

    critic_class = IndependentCritic


# The algorithm resolves policy names through its aliases, so configs and the registry name it by string.
MATD3.policy_aliases["IndependentPolicy"] = IndependentPolicy
