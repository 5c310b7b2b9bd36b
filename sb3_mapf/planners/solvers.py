"""Grid MAPF solvers for the whole team: a compiled PIBT, and LaCAM (and PIBT) of ``pymapf``.

* ``"pibt"``: the compiled PIBT of :mod:`sb3_mapf.planners.grid_pibt` (the ``pibt`` shield's step on
  4-connected candidates); it also plans the window fallback of every solver.
* ``"lacam"``: ``pymapf``'s LaCAM (its own PIBT inside is ``pymapf``'s ``pibt_step``).
* ``"pibt-pymapf"``: ``pymapf``'s PIBT, kept beside the compiled one (its plans differ by the
  tie-breaking; its complete-solve success is about the same, see ``docs/PLANNERS.md``).

``pymapf`` (PyPI, MIT) is pure Python. Its search is used as it is; its per-agent distance tables
(a pure-Python Dijkstra per goal, which stopped the planners at about 512 agents) are replaced by
the compiled 4-connected BFS of :mod:`sb3_mapf.planners.distances`, passed in through the
subclasses of :mod:`sb3_mapf.planners.field_solvers`, so their plans are the ones ``pymapf``'s own
classes make. 1 024 agents on ``Berlin_1_256`` plan in seconds (``benchmarks/planner_speed.py``,
figures in ``docs/PLANNERS.md``). Cells are ``(col, row)`` in the env's frame; ``pymapf`` indexes
``grid[row][col]`` and its cells are ``(row, col)``, which is the same grid read the other way
round, so no flip is needed (only MovingAI ``.scen`` files count rows from the top).

Moves are 4-connected: a straight grid move at the env's speed is a whole number of env steps, a
diagonal one is not (its length is sqrt 2), and the tracking proof needs every robot at a cell
centre at every grid step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pymapf.core import Agent, MAPFProblem, Solution, find_first_conflict
from pymapf.core import GridMap as PymapfGrid

from sb3_mapf.envs.maps import GridMap
from sb3_mapf.planners.field_solvers import FieldLaCAM, FieldPIBT
from sb3_mapf.planners.grid_pibt import pibt_plan
from sb3_mapf.planners.validity import plan_conflicts

__all__ = ["SOLVERS", "GridPlan", "pymapf_grid", "pymapf_problem", "solution_cells", "solve"]

#: Names of the grid solvers.
SOLVERS = ("pibt", "lacam", "pibt-pymapf")


@dataclass
class GridPlan:
    """A joint plan on the grid.

    :param cells: ``(T + 1, N, 2)`` int ``(col, row)``; row ``t`` is the configuration at grid step ``t``
    :param solver: which solver made it (one of :data:`SOLVERS`, or ``"pibt-window"`` when the
        complete solve failed and a window of compiled PIBT steps was planned instead)
    :param complete: every agent is at its goal in the last row
    :param seconds: planning wall time
    """

    cells: np.ndarray
    solver: str
    complete: bool
    seconds: float

    def as_paths(self) -> dict[str, list[tuple[int, int]]]:
        """The plan in ``pymapf``'s form ``{agent: [(row, col), ...]}`` (for its own validity check)."""
        return {str(i): [(int(r), int(c)) for c, r in self.cells[:, i]] for i in range(self.cells.shape[1])}


_GRIDS: dict[str, PymapfGrid] = {}


def pymapf_grid(grid_map: GridMap) -> PymapfGrid:
    """``pymapf``'s grid of ``grid_map`` (cached per map content)."""
    grid = _GRIDS.get(grid_map.key)
    if grid is None:
        grid = _GRIDS[grid_map.key] = PymapfGrid(grid_map.blocked)
    return grid


def pymapf_problem(grid_map: GridMap, starts: np.ndarray, goals: np.ndarray) -> MAPFProblem:
    """``pymapf``'s problem for ``(N, 2)`` ``(col, row)`` starts and goals, agent ``i`` named ``str(i)``.

    :param grid_map: the map
    :param starts: ``(N, 2)`` start cells
    :param goals: ``(N, 2)`` goal cells
    """
    agents = [
        Agent(str(i), (int(starts[i, 1]), int(starts[i, 0])), (int(goals[i, 1]), int(goals[i, 0])))
        for i in range(len(starts))
    ]
    return MAPFProblem(pymapf_grid(grid_map), agents)


def solution_cells(solution: Solution, n: int) -> np.ndarray:
    """``pymapf``'s trimmed per-agent paths (each parks on its goal) padded into one ``(T + 1, N, 2)``
    ``(col, row)`` array.

    :param solution: the paths of agents ``"0"`` ... ``str(n - 1)``
    :param n: the number of agents
    """
    paths = [solution.paths[str(i)] for i in range(n)]
    horizon = max(len(p) for p in paths)
    out = np.empty((horizon, n, 2), dtype=np.int64)
    for i, path in enumerate(paths):
        arr = np.array([(c, r) for r, c in path], dtype=np.int64)
        out[: len(arr), i] = arr
        out[len(arr) :, i] = arr[-1]
    return out


def _pibt_window(
    grid_map: GridMap, starts: np.ndarray, goals: np.ndarray, steps: int, seed: int
) -> np.ndarray:
    """``steps`` steps of PIBT (iterative MAPF, Okumura et al. 2022), the compiled one of
    :func:`~sb3_mapf.planners.grid_pibt.pibt_plan`.

    What PIBT does when it is not asked for a complete plan: every step moves every agent, and
    priorities grow while an agent is away from its goal, so a partial plan still makes progress.
    """
    return pibt_plan(grid_map, starts, goals, seed=seed, max_steps=steps)[0]


def _complete(
    solver: str, grid_map: GridMap, starts: np.ndarray, goals: np.ndarray, seed: int, time_limit: float
) -> np.ndarray | None:
    """The complete solve's cells, ``None`` when it failed."""
    if solver == "pibt":
        cells, complete = pibt_plan(grid_map, starts, goals, seed=seed, time_limit=time_limit)
        return cells if complete else None
    problem = pymapf_problem(grid_map, starts, goals)
    if solver == "pibt-pymapf":
        engine = FieldPIBT(grid_map, seed=seed, time_limit=time_limit)
    else:
        engine = FieldLaCAM(grid_map, time_limit=time_limit, seed=seed)
    solution = engine.solve(problem)
    return None if solution is None else solution_cells(solution, len(starts))


def solve(
    solver: str,
    grid_map: GridMap,
    starts: np.ndarray,
    goals: np.ndarray,
    seed: int = 0,
    time_limit: float = 10.0,
    window: int = 64,
    solver_check: bool = False,
) -> GridPlan:
    """Plan every agent from ``starts`` to ``goals`` (both ``(N, 2)`` distinct free ``(col, row)`` cells).

    The complete solve (the compiled PIBT, ``pymapf``'s ``LaCAM`` or ``PIBT``) is tried first; when it
    fails (PIBT can livelock, both can run out of ``time_limit``), ``window`` steps of the compiled
    PIBT are planned instead, so
    the robots keep moving and the policy plans again at the window's end. Every plan is checked by
    :func:`~sb3_mapf.planners.validity.plan_conflicts` (vectorised), and with ``solver_check`` also
    by ``pymapf``'s own ``find_first_conflict`` (pure Python over all pairs and steps: 6 s at 256
    agents on ``random-64-64-10``, so tests and benchmarks use it, the policy does not); an invalid
    plan raises, it is never executed.

    :param solver: one of :data:`SOLVERS`
    :param grid_map: the map
    :param starts: ``(N, 2)`` start cells
    :param goals: ``(N, 2)`` goal cells
    :param seed: tie-breaking seed of the solver (``>= 0``)
    :param time_limit: seconds of the complete solve
    :param window: PIBT steps of the fallback plan
    :param solver_check: also run ``pymapf``'s own validity check
    :return: the plan
    """
    if solver not in SOLVERS:
        raise ValueError(f"unknown grid solver {solver!r}; allowed: {', '.join(SOLVERS)}")
    starts = np.asarray(starts, dtype=np.int64)
    goals = np.asarray(goals, dtype=np.int64)
    started = time.perf_counter()
    cells = _complete(solver, grid_map, starts, goals, seed, time_limit)
    name = solver
    if cells is None:
        cells = _pibt_window(grid_map, starts, goals, window, seed)
        name = "pibt-window"
    plan = GridPlan(cells, name, bool((cells[-1] == goals).all()), time.perf_counter() - started)
    conflict = find_first_conflict(plan.as_paths()) if solver_check else None
    if conflict is not None:
        raise RuntimeError(f"{name} made a plan pymapf's own check rejects: {conflict}")
    problems = plan_conflicts(cells, grid_map.blocked)
    if problems or not (cells[0] == starts).all():
        raise RuntimeError(f"{name} plan is invalid: {problems or 'it does not start at the starts'}")
    return plan
