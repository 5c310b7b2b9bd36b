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

The env computes the terms with :func:`account` (its loop: :mod:`~sb3_mapf.envs.rewards.kernels`);
``infos[agent]["reward_terms"]`` holds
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
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from sb3_mapf.envs.rewards import kernels

if TYPE_CHECKING:  # the weights are read by the config, which needs no world
    from sb3_mapf.envs.world import World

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


@dataclass
class EpisodeCounters:
    """The per-agent counters of an episode that :func:`account` updates in place (the infos' values).

    :param coll_agents: agent collisions so far (int64)
    :param coll_walls: wall collisions so far (int64)
    :param path_length: cells travelled
    :param time_to_target: simulated seconds of first arrival (``inf`` before)
    """

    coll_agents: np.ndarray
    coll_walls: np.ndarray
    path_length: np.ndarray
    time_to_target: np.ndarray

    @classmethod
    def zeros(cls, n_agents: int) -> EpisodeCounters:
        """The counters of a fresh episode of ``n_agents`` agents."""
        return cls(
            np.zeros(n_agents, dtype=np.int64),
            np.zeros(n_agents, dtype=np.int64),
            np.zeros(n_agents),
            np.full(n_agents, np.inf),
        )

    def arrived(self) -> np.ndarray:
        """``(N,)`` bool: the agents that have reached their target at least once this episode."""
        return np.isfinite(self.time_to_target)

    def infos(
        self, agents: list[str], on_target: np.ndarray, shortest: list[float], terms: list[dict]
    ) -> dict[str, dict]:
        """The env's per-agent infos: the counters, the on-target flags, the shortest path lengths
        (cells, at reset) and each agent's reward terms."""
        on = on_target.tolist()
        ttt = self.time_to_target.tolist()
        ca = self.coll_agents.tolist()
        cw = self.coll_walls.tolist()
        pl = self.path_length.tolist()
        return {
            a: {
                "on_target": on[i],
                "time_to_target": ttt[i],
                "collisions": ca[i] + cw[i],
                "collisions_agents": ca[i],
                "collisions_walls": cw[i],
                "path_length": pl[i],
                "shortest_path_length": shortest[i],
                "reward_terms": terms[i],
            }
            for i, a in enumerate(agents)
        }


class StepFacts(NamedTuple):  # built every step: a NamedTuple costs a fifth of a frozen dataclass
    """What the reward of a step reads besides the world after it.

    :param time_now: simulated seconds at the end of the step
    :param min_gap: ``(N,)`` each disc's clearance to the nearest disc or wall (cells)
    :param actions: ``(N,)`` int64 actions executed
    :param expert_before: ``(N,)`` the guide's actions shown before the step
    :param on_before: ``(N,)`` on-target flags before the step
    """

    time_now: float
    min_gap: np.ndarray
    actions: np.ndarray
    expert_before: np.ndarray
    on_before: np.ndarray


def account(
    world: World, counters: EpisodeCounters, facts: StepFacts, *, weights: np.ndarray, cell_size: float
) -> tuple[np.ndarray, np.ndarray, int]:
    """Update ``counters`` with the step the world just made, then compute its Eq. 19 terms.

    :param world: the world after the step
    :param counters: the episode's counters (updated in place)
    :param facts: the step's clearances, actions and the state before it
    :param weights: ``(k1, k2, k3, k4, k5, s1, s2)`` float64 (:meth:`RewardWeights.as_tuple`)
    :param cell_size: metres per cell
    :return: ``terms`` ``(N, 5)`` (weighted :data:`EQ19_TERMS`), ``total`` ``(N,)`` and the number of
        agents on target
    """
    n = world.n_agents
    terms = np.empty((n, len(EQ19_TERMS)))
    total = np.empty(n)
    n_on = kernels.account(
        world.pos,
        world.vel,
        world.target_cells,
        world.wall_hit,
        world.agent_hit,
        world.on_target,
        facts.time_now,
        counters.coll_agents,
        counters.coll_walls,
        counters.path_length,
        counters.time_to_target,
        facts.min_gap,
        facts.actions,
        facts.expert_before,
        facts.on_before,
        weights,
        cell_size,
        terms,
        total,
    )
    return terms, total, int(n_on)


def settle(
    arrival: str,
    counters: EpisodeCounters,
    done_before: np.ndarray | None,
    terms: np.ndarray,
    total: np.ndarray,
    n_on: int,
    success_discount: float | None,
) -> tuple[bool, list[float], np.ndarray]:
    """The step's ends, after :func:`account`: the team's termination, the terminal completion (added
    to ``total`` in place) and each robot's own end (:data:`~sb3_mapf.envs.options.ARRIVALS`).

    :param arrival: ``"team"``, ``"parked"`` or ``"acting"``
    :param counters: the episode's counters after the step
    :param done_before: ``(N,)`` the robots that had arrived before the step (``None`` under ``"team"``);
        under a per-robot ``arrival`` their ``terms`` and ``total`` are zeroed in place
    :param terms: ``(N, 5)`` the weighted Eq. 19 terms
    :param total: ``(N,)`` their sums
    :param n_on: agents on target after the step
    :param success_discount: gamma of the terminal completion (team arrival only), or ``None``
    :return: ``(terminated, terminal completion per agent, robots whose own episode ended at this step)``
    """
    n = len(total)
    if arrival == "team":
        terminated = n_on == n
        if terminated and success_discount is not None:
            terminal = terminal_completion(total, success_discount)
            total += terminal
            return terminated, terminal.tolist(), np.zeros(n, dtype=bool)
        return terminated, [0.0] * n, np.zeros(n, dtype=bool)
    terms[done_before] = 0.0
    total[done_before] = 0.0
    done_now = counters.arrived()
    return bool(done_now.all()), [0.0] * n, done_now & ~done_before
