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

The actor adds a learned residual, bounded: ``RESIDUAL_BOUND * tanh(mlp(obs))``, its last layer
starting at zero. The shield counts scores within
:data:`~sb3_mapf.envs.guides.pibt_kernels.SCORE_TIES` of each other as tied and draws their order at each
step, as it draws the greedy rule's ties. So a fresh actor *is* the greedy rule (``cs-pibt``), and a
trained one can only reorder moves whose distances differ by less than ``SCORE_TIES + 2 *
RESIDUAL_BOUND = 0.1`` cells: it learns how to break the greedy rule's ties, tilting the odds of the
drawn order, never to rank a farther move above a nearer one (distinct neighbour distances closer than
0.1, such as ``7 - 5 sqrt 2 ~ 0.07``, are rare). An unbounded residual breaks those ties by a fixed
function of the observation, and the greedy rule fails in crowds without its drawn ties
(:data:`~sb3_mapf.envs.guides.pibt_kernels.SCORE_TIES`): RL through the shield from an unbounded
residual lost every validation episode within 60 iterations.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch as th
from torch import nn

from sb3_mapf.envs.guides.pibt_kernels import SCORE_TIES
from sb3_mapf.envs.layout import COST_TO_GO_SCALE, REACHED_CELL, obs_layout

__all__ = ["FIRST_BONUS", "RESIDUAL_BOUND", "GreedyPrior"]

#: Score added to the guide's move, cells of distance: above ``sqrt 2 - 1``, below 1.
FIRST_BONUS = 0.5
#: Bound of the learned residual on each score: half the shield's tie width, so two moves' residuals
#: differ by at most one tie width.
RESIDUAL_BOUND = SCORE_TIES / 2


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
