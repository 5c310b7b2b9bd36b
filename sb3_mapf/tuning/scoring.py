"""What a trial is worth: task metrics that do not depend on the reward weights being tried.

Comparing trials by their episode reward would be meaningless, since every trial changes
the reward. A trial is scored on fixed evaluation episodes (same maps, same seeds) by

- **single objective** (maximised): ``success − 1e-3 · collision_rate − 1e-6 · mean_time``.
  ``success`` is the share of episodes in which every agent reached its target without a
  collision, ``collision_rate`` the share of (episode, agent) pairs with a collision, and
  ``mean_time`` the mean simulated seconds an agent needed to reach its target, counting an
  agent that never arrived with the episode's time limit. The collision term is at most
  0.001, less than one success in fewer than 1000 evaluation episodes, so success always
  decides first. Between equal success and collision rates time decides; time beats one
  collided agent-episode only when episodes × agents × time limit (s) ≥ 1000 (e.g. not for
  50 episodes × 4 agents × 2 s). A lexicographic order written as one number, which the
  pruner needs.
- **multi-objective**: ``(success ↑, mean_time ↓)``; Optuna keeps the Pareto front.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

COLLISION_WEIGHT = 1e-3
TIME_WEIGHT = 1e-6
MODES = ("single", "multi")
DIRECTIONS: dict[str, tuple[str, ...]] = {"single": ("maximize",), "multi": ("maximize", "minimize")}


@dataclass(frozen=True)
class TaskMetrics:
    """The weight-independent outcome of an evaluation.

    :param success_rate: share of episodes where all agents reached their targets collision-free, in [0, 1]
    :param collision_rate: share of (episode, agent) pairs with at least one collision, in [0, 1]
    :param mean_time: mean simulated seconds to reach the target; an agent that never arrives
        counts the episode's time limit
    """

    success_rate: float
    collision_rate: float
    mean_time: float

    def as_dict(self) -> dict[str, float]:
        """:return: the metrics by name (stored as the trial's user attributes)."""
        return asdict(self)

    def is_finite(self) -> bool:
        """:return: whether every metric is a finite number."""
        return all(math.isfinite(v) for v in asdict(self).values())


def scalar_score(metrics: TaskMetrics) -> float:
    """:return: the single-objective value, ``success − 1e-3·collision − 1e-6·time`` (higher is better)."""
    return metrics.success_rate - COLLISION_WEIGHT * metrics.collision_rate - TIME_WEIGHT * metrics.mean_time


def objective_values(metrics: TaskMetrics, mode: str) -> float | tuple[float, float]:
    """:return: what the objective returns to Optuna in ``mode`` (``"single"`` or ``"multi"``)."""
    if mode == "single":
        return scalar_score(metrics)
    if mode == "multi":
        return (metrics.success_rate, metrics.mean_time)
    raise ValueError(f"objective mode {mode!r} is not one of {MODES}")
