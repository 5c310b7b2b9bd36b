"""Evaluation metrics: the paper's Tables 3–4 and the usual MAPF figures, from recorded episodes.

Conventions (also in the README):

* **Time to target** of an agent is the simulated time of its *first* arrival on its
  target. An agent that never arrives counts with the episode's time limit
  (``max_steps × dt``): a censored, pessimistic value, so that failing never looks fast.
  The share of agents that arrived is reported next to it.
* **Collision rate** of an agent (Table 4) is the share of episodes in which it collided
  at least once (with an agent or a wall). The paper's "Total" row is the sum of an
  agent's rates over the maps (0 + 0 + 7 + 9 + 18 = 34 %); we compute it the same way.
  Per map we also report the share of episodes with *any* collision.
* **Success**: every agent is on its target at the end of the episode and nobody collided.
* **Sum of costs / makespan**: sum / maximum over agents of the time to target (censored
  as above), averaged over episodes, in simulated seconds.
* **A* lower bound** of an agent: its shortest-path length at reset divided by the
  maximum speed, times ``dt`` — the time it would take alone at full speed. The ratio is
  mean time / mean lower bound over all agents and episodes of a map.
* **Messages per decision** (``pibt`` shield only): the messages the robots sent over the episodes
  of a map (each to a robot within 2 cells) over the decisions they took (one per robot and step at
  a cell centre); **longest chain**: the longest inheritance chain of any step of those episodes.
  Both are NaN ("–" in tables) for episodes without the shield.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["AGGREGATE_METRICS", "EpisodeRecord", "MapMetrics", "compute_map_metrics"]

# Name -> (column title, unit) of the per-map aggregate metrics, in table order.
AGGREGATE_METRICS: dict[str, tuple[str, str]] = {
    "success_rate": ("success", "%"),
    "on_target_share": ("on target", "%"),
    "collision_rate": ("episodes w/ collision", "%"),
    "agent_collision_rate": ("collision rate / agent", "%"),
    "mean_time": ("mean time (s)", "s"),
    "lower_bound": ("A* bound (s)", "s"),
    "ratio_to_lower_bound": ("time / A* bound", "x"),
    "sum_of_costs": ("sum of costs (s)", "s"),
    "makespan": ("makespan (s)", "s"),
    "messages_per_decision": ("msgs / decision (pibt shield)", ""),
    "max_chain": ("longest chain (pibt shield)", "count"),
}


@dataclass
class EpisodeRecord:
    """What one evaluation episode leaves behind, per agent (arrays of length ``n_agents``).

    :param map_name: the map
    :param seed: the reset seed (same seed → same starts and targets for every method)
    :param steps: env steps the episode lasted
    :param time_limit: ``max_steps × dt``, the time charged to agents that never arrive
    :param time_to_target: simulated seconds of first arrival, ``inf`` or ``nan`` if never
    :param on_target: on its target when the episode ended
    :param collisions: collisions of the agent during the episode
    :param lower_bound: shortest-path time alone at full speed (s)
    :param path_length: cells travelled
    :param messages: messages the agent sent over the episode under the ``pibt`` shield (empty: no shield)
    :param decisions: decisions the agent took under the ``pibt`` shield (empty: no shield)
    :param max_chain: the episode's longest inheritance chain of the ``pibt`` shield (0: no shield)
    """

    map_name: str
    seed: int
    steps: int
    time_limit: float
    time_to_target: np.ndarray
    on_target: np.ndarray
    collisions: np.ndarray
    lower_bound: np.ndarray
    path_length: np.ndarray = field(default_factory=lambda: np.zeros(0))
    messages: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    decisions: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    max_chain: int = 0

    def __post_init__(self) -> None:
        self.time_to_target = np.asarray(self.time_to_target, dtype=float)
        self.on_target = np.asarray(self.on_target, dtype=bool)
        self.collisions = np.asarray(self.collisions, dtype=int)
        self.lower_bound = np.asarray(self.lower_bound, dtype=float)
        self.path_length = np.asarray(self.path_length, dtype=float)
        self.messages = np.asarray(self.messages, dtype=int)
        self.decisions = np.asarray(self.decisions, dtype=int)
        self.max_chain = int(self.max_chain)
        n = len(self.time_to_target)
        for name in ("on_target", "collisions", "lower_bound"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"EpisodeRecord.{name} has {len(getattr(self, name))} entries, expected {n}")
        for name in ("messages", "decisions"):  # optional: empty without the shield
            if len(getattr(self, name)) not in (0, n):
                raise ValueError(
                    f"EpisodeRecord.{name} has {len(getattr(self, name))} entries, expected 0 or {n}"
                )
        if len(self.messages) != len(self.decisions):
            raise ValueError(
                f"EpisodeRecord.messages and .decisions are both given or both empty, got "
                f"{len(self.messages)} and {len(self.decisions)} entries"
            )

    @property
    def n_agents(self) -> int:
        return len(self.time_to_target)

    @property
    def charged_time(self) -> np.ndarray:
        """Time to target with never-arrived agents charged the time limit."""
        return np.where(np.isfinite(self.time_to_target), self.time_to_target, self.time_limit)

    @property
    def success(self) -> bool:
        return bool(self.on_target.all() and (self.collisions == 0).all())

    @property
    def shielded(self) -> bool:
        """Whether the episode ran under the ``pibt`` shield (its messages and decisions are recorded)."""
        return len(self.decisions) > 0

    def to_dict(self) -> dict[str, Any]:
        return {
            "map_name": self.map_name,
            "seed": self.seed,
            "steps": self.steps,
            "time_limit": self.time_limit,
            "time_to_target": [float(t) if np.isfinite(t) else None for t in self.time_to_target],
            "on_target": self.on_target.tolist(),
            "collisions": self.collisions.tolist(),
            "lower_bound": self.lower_bound.tolist(),
            "path_length": self.path_length.tolist(),
            "messages": self.messages.tolist(),
            "decisions": self.decisions.tolist(),
            "max_chain": self.max_chain,
        }


@dataclass
class MapMetrics:
    """Metrics of one map at one team size.

    Per-agent arrays (index = agent): ``time`` (Table 3), ``collision_rate`` (Table 4),
    ``on_target_rate``, ``lower_bound``. Scalars: see :data:`AGGREGATE_METRICS`.
    """

    map_name: str
    n_agents: int
    episodes: int
    time: np.ndarray
    collision_rate: np.ndarray
    on_target_rate: np.ndarray
    agent_lower_bound: np.ndarray
    aggregates: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        return {
            "map_name": self.map_name,
            "n_agents": self.n_agents,
            "episodes": self.episodes,
            "per_agent": {
                "time_to_target": self.time.tolist(),
                "collision_rate": self.collision_rate.tolist(),
                "on_target_rate": self.on_target_rate.tolist(),
                "lower_bound": self.agent_lower_bound.tolist(),
            },
            **{k: _json_float(v) for k, v in self.aggregates.items()},
        }


def _json_float(value: float) -> float | None:
    return None if not np.isfinite(value) else float(value)


def compute_map_metrics(records: list[EpisodeRecord]) -> MapMetrics:
    """Aggregate the episodes of one map and team size.

    :param records: at least one episode, all with the same map and number of agents
    """
    if not records:
        raise ValueError("compute_map_metrics needs at least one episode")
    names = {r.map_name for r in records}
    sizes = {r.n_agents for r in records}
    if len(names) != 1 or len(sizes) != 1:
        raise ValueError(f"episodes mix maps {sorted(names)} or team sizes {sorted(sizes)}; group them first")
    times = np.stack([r.charged_time for r in records])  # (episodes, agents)
    collided = np.stack([r.collisions > 0 for r in records])
    on_target = np.stack([r.on_target for r in records])
    bounds = np.stack([r.lower_bound for r in records])
    mean_bound = float(bounds.mean())
    mean_time = float(times.mean())
    shielded = [r for r in records if r.shielded]
    decisions = sum(int(r.decisions.sum()) for r in shielded)
    messages = sum(int(r.messages.sum()) for r in shielded)
    aggregates = {
        "success_rate": float(np.mean([r.success for r in records])),
        "on_target_share": float(on_target.mean()),
        "collision_rate": float(collided.any(axis=1).mean()),
        "agent_collision_rate": float(collided.mean()),
        "mean_time": mean_time,
        "lower_bound": mean_bound,
        "ratio_to_lower_bound": mean_time / mean_bound if mean_bound > 0 else float("nan"),
        "sum_of_costs": float(times.sum(axis=1).mean()),
        "makespan": float(times.max(axis=1).mean()),
        "messages_per_decision": messages / decisions if decisions > 0 else float("nan"),
        "max_chain": float(max(r.max_chain for r in shielded)) if shielded else float("nan"),
    }
    return MapMetrics(
        map_name=names.pop(),
        n_agents=sizes.pop(),
        episodes=len(records),
        time=times.mean(axis=0),
        collision_rate=collided.mean(axis=0),
        on_target_rate=on_target.mean(axis=0),
        agent_lower_bound=bounds.mean(axis=0),
        aggregates=aggregates,
    )
