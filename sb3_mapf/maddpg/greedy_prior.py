"""The greedy rule as scores: the prior of the shared actor's ``"greedy_prior"`` architecture.

Behind the ``pibt`` shield a robot ranks its 9 moves. CS-PIBT's greedy ranking (the ``cs-pibt``
method) puts the guide's move first, then the others by the cost-to-go of the cell they reach.
:class:`GreedyPrior` computes scores that rank the moves the same way, from the observation alone:

* ``-COST_TO_GO_SCALE * cost_to_go[reached cell]``, the reached cell's distance in cells less the
  robot's own (the ``cost_to_go`` channel, :mod:`sb3_mapf.envs.layout`), so a nearer cell scores
  higher;
* plus :data:`FIRST_BONUS` on the guide's move (the ``expert`` one-hot). The A* move is the first step
  of a shortest path, so its cell is at most ``sqrt 2 - 1`` farther than the cell of any other move the
  map allows (the difference of the two step lengths). A bonus above that puts it first among them, and
  one below 1 changes no other place in the order. (A diagonal that would cut a wall's corner may
  reach a cell up to 2 nearer, its distance running round the corner; the shield never ranks it.)

The shield breaks ties of scores as it breaks the greedy rule's ties (a hash of robot, move and step).
So an actor whose scores are the prior plus a residual that starts at zero *is* the greedy rule at the
start, and learning changes the ranking only where the residual outweighs a difference of the prior.
The ranking may still differ from the greedy rule's on moves whose distances differ by less than the
``float32`` rounding of the channel (about ``1e-6`` cells).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch as th
from torch import nn

from sb3_mapf.envs.layout import COST_TO_GO_SCALE, REACHED_CELL, obs_layout

__all__ = ["FIRST_BONUS", "GreedyPrior"]

#: Score added to the guide's move, cells of distance: above ``sqrt 2 - 1``, below 1.
FIRST_BONUS = 0.5


class GreedyPrior(nn.Module):
    """``obs (B, obs_dim) -> (B, 9)`` scores that rank the moves as the greedy rule does.

    :param obs_dim: observation size of one agent
    :param obs_extras: the observation's optional channels (``env.obs_extras``); must hold ``cost_to_go``
    :raises ValueError: naming the channels or the size when the observation has no cost-to-go channel
        or is not that layout's size
    """

    def __init__(self, obs_dim: int, obs_extras: Sequence[str]) -> None:
        super().__init__()
        extras = list(obs_extras)
        if "cost_to_go" not in extras:
            raise ValueError(
                f"actor_arch 'greedy_prior' reads the cost_to_go channel: obs_extras must hold it, "
                f"got {extras}"
            )
        layout = obs_layout(extras)
        if obs_dim != layout.size:
            raise ValueError(
                f"actor_arch 'greedy_prior' with obs_extras {extras} needs observations of {layout.size} "
                f"values, got {obs_dim}"
            )
        reached = th.as_tensor(REACHED_CELL, dtype=th.long) + layout.cost_to_go.start
        self.register_buffer("reached", reached, persistent=False)
        self.expert = layout.expert

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return FIRST_BONUS * obs[..., self.expert] - COST_TO_GO_SCALE * obs[..., self.reached]
