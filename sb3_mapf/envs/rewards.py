"""The reward of Eq. 19 (paper Table 2).

``r_i = s1 * exp(-k1 * d_goal) + s2 * c_i - exp(-k2 * g_min) + r_dir + r_stop`` with

- ``d_goal``: distance from the agent's centre to its target centre in **metres**
  (cells x ``cell_size``, 0.1 m per cell): with ``k1 = 10`` the goal term is worth 37 %
  of ``s1`` one cell away and fades within a few cells;
- ``c_i``: the agent's collisions so far in the episode (agent and wall, cumulative, so
  repeated collisions cost more and more);
- ``g_min``: the smallest surface-to-surface gap in **centimetres** between the agent's disc
  and any other disc or the nearest wall cell (within the 9x9 window); with ``k2 = 0.2``
  the repulsion is 1 when touching, 0.14 one cell (10 cm) away;
- ``r_dir = -k3`` when the agent took the expert's action (the one in its observation),
  else ``-k4``;
- ``r_stop = -k5`` when the agent chose action 0 (stop) while **not** on its target
  (stopping on the target is what it should do, so it is not punished there).

The env computes the terms in ``_kernels.account``; ``infos[agent]["reward_terms"]`` holds
the five *weighted* terms (``goal = s1 * exp(...)``, ``collision = s2 * c_i``, ...) and
``terminal`` (below), which sum to the agent's reward.

**Terminal completion** (``terminal``, our addition; ``success_discount=None`` in the env
turns it off). Eq. 19 pays ``s1 - k3 = 4.8`` every step an agent waits on its target, and the
episode *terminates* when all agents are on target — so ending the episode would cut off a
stream worth ``4.8 / (1 - gamma) = 96`` under gamma = 0.95, and a learner is taught that the
last agent should hover next to its target instead of arriving. At the terminating step each
agent therefore also receives ``r_i * gamma / (1 - gamma)``: the discounted value of its
final reward repeated for ever, i.e. exactly what waiting on target would have been worth.
With it, arriving is never worse than hovering, for any learner (MADDPG, PPO, DQN).
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass, fields

import numpy as np

#: The five terms of Eq. 19, in the order the kernel computes them.
EQ19_TERMS: tuple[str, ...] = ("goal", "collision", "collision_force", "dir", "stop")
#: Every key of ``infos[agent]["reward_terms"]``: Eq. 19 plus the terminal completion.
REWARD_TERMS: tuple[str, ...] = (*EQ19_TERMS, "terminal")


def terminal_completion(final_rewards: np.ndarray, success_discount: float) -> np.ndarray:
    """The reward added at the terminating step: ``r * gamma / (1 - gamma)`` per agent.

    :param final_rewards: each agent's Eq. 19 reward at the terminating step
    :param success_discount: the learner's discount gamma in [0, 1)
    """
    return final_rewards * (success_discount / (1.0 - success_discount))


@dataclass(frozen=True)
class RewardWeights:
    """The seven weights of Eq. 19 (defaults from the paper); what Optuna tunes.

    :param k1: goal-distance decay, 1/m
    :param k2: clearance decay of the collision force, 1/cm
    :param k3: cost of following the expert
    :param k4: cost of not following the expert
    :param k5: cost of stopping off target
    :param s1: scale of the goal term
    :param s2: scale of the cumulative collision count (negative: a penalty)
    """

    k1: float = 10.0
    k2: float = 0.2
    k3: float = 0.2
    k4: float = 0.4
    k5: float = 0.8
    s1: float = 5.0
    s2: float = -0.2

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise TypeError(f"RewardWeights.{f.name} must be a real number, got {value!r}")
            if not math.isfinite(float(value)):
                raise ValueError(f"RewardWeights.{f.name} must be finite, got {value!r}")
            object.__setattr__(self, f.name, float(value))

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def as_tuple(self) -> tuple[float, ...]:
        return astuple(self)
