"""The centralized teacher of training: a planner's action for every agent at any world state.

A teacher sees the whole map and team (knowledge no robot has) and labels the states a learner's own
rollouts visit (DAgger-style). ``mapf_v0(teacher=...)`` asks it after every reset and step and writes
its action to ``infos[agent]["teacher_action"]``; nothing of it reaches the observation.

* ``"pibt"``: :class:`OneStepPIBT`, one PIBT step (Okumura et al. 2022, ``pymapf``'s ``pibt_step``)
  from the agents' current cells, with PIBT's priorities carried from step to step as in iterative
  PIBT. Each decision plans only the next grid step, so a learner that leaves the plan at every step
  costs one PIBT step per grid step, not a complete solve.
* ``"lacam"``: :class:`~sb3_mapf.planners.policy.PlannerPolicy` with LaCAM, which makes a complete
  plan and replans whenever the world leaves it (dearer while the learner deviates).

Both track their plan with the env's actions and first re-centre robots that are off a cell centre
(:mod:`sb3_mapf.planners.tracking`). Figures: ``benchmarks/teacher_cost.py``.
"""

from __future__ import annotations

import random
import time

import numpy as np
from pymapf.algorithms import pibt_step
from pymapf.algorithms.search import distance_table

from sb3_mapf.planners.policy import PlannerPolicy
from sb3_mapf.planners.solvers import GridPlan, pymapf_grid
from sb3_mapf.planners.tracking import plan_actions, steps_per_cell

__all__ = ["TEACHERS", "OneStepPIBT", "make_teacher"]

#: Values of ``mapf_v0``'s ``teacher`` argument (besides ``None``).
TEACHERS = ("pibt", "lacam")

# (map key, goal (row, col)) -> BFS distances; the same targets recur across episodes on small maps
_DISTANCES: dict[tuple[str, tuple[int, int]], dict] = {}
_MAX_DISTANCES = 8192


def _distance_table(grid_map, goal: tuple[int, int]) -> dict:
    key = (grid_map.key, goal)
    table = _DISTANCES.get(key)
    if table is None:
        if len(_DISTANCES) >= _MAX_DISTANCES:
            _DISTANCES.clear()
        table = _DISTANCES[key] = distance_table(pymapf_grid(grid_map), goal)
    return table


class OneStepPIBT(PlannerPolicy):
    """Iterative PIBT: each grid plan is a single PIBT step from the current cells.

    The step is tracked like any plan of :class:`~sb3_mapf.planners.policy.PlannerPolicy` (its
    ``m = 1 / max_speed`` env steps are read from the cache while the world follows it); at its end,
    or as soon as the world leaves it, the next PIBT step is planned from where the robots are.
    Priorities grow by one per grid step while an agent is away from its target and drop back to
    its base (a tie-breaking rank) when it arrives; they are kept for the whole episode.

    :param seed: tie-breaking seed (combined with the episode seed at ``reset``)
    """

    def __init__(self, seed: int = 0) -> None:
        super().__init__("pibt", seed=seed)
        self.name = "pibt-step"

    def clear(self) -> None:
        super().clear()
        self._priorities: dict[str, float] = {}
        self._rng = random.Random(self.seed * 1_000_003 + getattr(self, "_episode_seed", 0))

    def _make_plan(self, world, cells: np.ndarray) -> None:
        started = time.perf_counter()
        n = len(cells)
        names = [str(i) for i in range(n)]
        if len(self._priorities) != n:
            self._priorities = {name: i / (n + 1) for i, name in enumerate(names)}
        positions = {names[i]: (int(cells[i, 1]), int(cells[i, 0])) for i in range(n)}
        goals = {names[i]: (int(world.target_cells[i, 1]), int(world.target_cells[i, 0])) for i in range(n)}
        tables = {name: _distance_table(world.grid_map, goals[name]) for name in names}

        def distance(name: str, cell: tuple[int, int]) -> float:
            return tables[name].get(cell, float("inf"))

        grid = pymapf_grid(world.grid_map)
        nxt = pibt_step(grid, names, positions, goals, self._priorities, distance, rng=self._rng)
        if nxt is None:  # PIBT found no step for everyone: all wait this grid step
            nxt = positions
        for i, name in enumerate(names):
            base = i / (n + 1)
            self._priorities[name] = base if nxt[name] == goals[name] else self._priorities[name] + 1
        step = np.array([(nxt[s][1], nxt[s][0]) for s in names], dtype=np.int64)
        cells_2 = np.stack([cells, step])
        seconds = time.perf_counter() - started
        self.plan = GridPlan(cells_2, "pibt-step", bool((step == world.target_cells).all()), seconds)
        self.n_plans += 1
        self.plan_seconds += seconds
        acts = plan_actions(cells_2, steps_per_cell(world.max_speed))
        if len(acts) == 0:
            acts = np.zeros((1, n), dtype=np.int64)
        expected = np.empty((len(acts) + 1, n, 2))
        expected[0] = world.pos
        for k in range(len(acts)):
            expected[k + 1] = expected[k] + world.moves[acts[k]]
        self._actions = acts
        self._expected = expected


def make_teacher(name: str, seed: int = 0) -> PlannerPolicy:
    """The teacher ``name`` (one of :data:`TEACHERS`).

    :raises ValueError: naming the allowed teachers
    """
    if name == "pibt":
        return OneStepPIBT(seed=seed)
    if name == "lacam":
        return PlannerPolicy("lacam", seed=seed, time_limit=1.0)
    raise ValueError(f"unknown teacher {name!r}; allowed: None, {', '.join(map(repr, TEACHERS))}")
