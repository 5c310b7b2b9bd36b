"""Compiled PIBT on the 4-connected grid: the ``pibt`` planner, its window fallback and the PIBT teachers.

The step is the ``pibt`` shield's (:func:`~sb3_mapf.envs.guides.pibt_kernels.pibt_grid_step`, through
:mod:`sb3_mapf.envs.guides.pibt_grid_kernels`), given each robot's stay and 4 side moves ranked by the
compiled BFS distances of :mod:`sb3_mapf.planners.distances` with a seeded hash tie-break; priorities
are PIBT's (``i / (N + 1)`` at first, +1 per step off the goal, back to it on the goal), as in
``pymapf``'s ``PIBT``. Plans therefore differ from ``pymapf``'s PIBT by the tie-breaking stream, and by
one rule of ``pymapf``'s implementation: it undoes every claim of a failed inheritance chain, where
PIBT (and this step) leaves a robot that found no cell on its own cell. ``pymapf``'s PIBT stays
available as the solver ``"pibt-pymapf"`` (:mod:`sb3_mapf.planners.solvers`).

The whole run of steps is compiled (:func:`~sb3_mapf.envs.guides.pibt_grid_kernels.pibt_grid4_run`,
in chunks of :data:`CHUNK` steps, so memory follows the plan's length, not the step limit).
"""

from __future__ import annotations

import time

import numpy as np

from sb3_mapf.envs.guides import pibt_grid_kernels
from sb3_mapf.envs.maps import GridMap
from sb3_mapf.planners.distances import distance_dtype, distance_stack

__all__ = ["CHUNK", "GridPIBT", "base_priorities", "default_max_steps", "pibt_plan"]

#: Steps per compiled call of a complete solve (between two calls the time limit is checked).
CHUNK = 256
_SALT_MOD = 2**62


def base_priorities(n: int) -> np.ndarray:
    """PIBT's initial tie-breakers ``i / (N + 1)`` (``pymapf``'s too): distinct, below 1."""
    return np.arange(n, dtype=np.float64) / (n + 1)


def default_max_steps(grid_map: GridMap, n: int) -> int:
    """``pymapf``'s step limit of PIBT: free cells + 4 N + 8."""
    return int((~grid_map.blocked).sum()) + 4 * n + 8


def _flat(grid_map: GridMap, cells: np.ndarray, what: str) -> np.ndarray:
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    col, row = cells[:, 0], cells[:, 1]
    inside = (col >= 0) & (col < grid_map.width) & (row >= 0) & (row < grid_map.height)
    if not inside.all():
        bad = cells[np.argmin(inside)].tolist()
        raise ValueError(f"{what} cell {bad} is off the {grid_map.height}x{grid_map.width} map")
    flat = row * grid_map.width + col
    blocked = grid_map.blocked.ravel()[flat]
    if blocked.any():
        raise ValueError(f"{what} cell {cells[np.argmax(blocked)].tolist()} is blocked on {grid_map.name!r}")
    if len(np.unique(flat)) != len(flat):
        raise ValueError(f"{what} cells must be distinct, got {len(flat) - len(np.unique(flat))} repeated")
    return flat


def _cells(grid_map: GridMap, flat: np.ndarray) -> np.ndarray:
    return np.stack([flat % grid_map.width, flat // grid_map.width], axis=-1)


def pibt_plan(
    grid_map: GridMap,
    starts: np.ndarray,
    goals: np.ndarray,
    seed: int = 0,
    max_steps: int | None = None,
    time_limit: float | None = None,
) -> tuple[np.ndarray, bool]:
    """Iterative PIBT from ``starts`` until every robot is on its goal, or ``max_steps`` steps, or
    ``time_limit`` seconds.

    :param grid_map: the map
    :param starts: ``(N, 2)`` distinct free ``(col, row)`` cells
    :param goals: ``(N, 2)`` distinct free ``(col, row)`` cells
    :param seed: tie-breaking seed (any int; taken modulo ``2 ** 62``)
    :param max_steps: step limit (``None``: :func:`default_max_steps`)
    :param time_limit: seconds (``None``: none), checked every :data:`CHUNK` steps
    :return: ``(cells, complete)``: ``(T + 1, N, 2)`` int64 configurations from the starts, and whether
        the last is the goals (a robot whose goal is unreachable from its start makes it ``False``
        without a step)
    :raises ValueError: a cell off the map, blocked or repeated; a negative step limit
    """
    seed = int(seed) % _SALT_MOD
    started = time.perf_counter()
    cur = _flat(grid_map, starts, "start")
    goal = _flat(grid_map, goals, "goal")
    if len(cur) != len(goal):
        raise ValueError(f"{len(cur)} starts but {len(goal)} goals")
    limit = default_max_steps(grid_map, len(cur)) if max_steps is None else int(max_steps)
    if limit < 0:
        raise ValueError(f"max_steps must be >= 0, got {max_steps}")
    dist = distance_stack(grid_map, _cells(grid_map, goal))
    rows = [cur.copy()]
    if (dist[np.arange(len(cur)), cur] == np.iinfo(distance_dtype(grid_map)).max).any():
        return _cells(grid_map, np.stack(rows)), False
    free = ~grid_map.blocked.ravel()
    base = base_priorities(len(cur))
    priority = base.copy()
    done = 0
    while done < limit:
        out = np.empty((min(CHUNK, limit - done), len(cur)), dtype=np.int64)
        made = pibt_grid_kernels.pibt_grid4_run(
            cur, goal, dist, free, grid_map.width, priority, base, seed, done, out
        )
        rows.extend(out[:made])
        done += made
        if made < len(out) or (time_limit is not None and time.perf_counter() - started > time_limit):
            break
    flat = np.stack(rows)
    return _cells(grid_map, flat), bool((flat[-1] == goal).all())


class GridPIBT:
    """Iterative PIBT one step at a time for a fixed team and goals (the teachers' planner): each
    :meth:`step` plans the next cells from wherever the robots are, carrying PIBT's priorities.

    :param grid_map: the map
    :param goals: ``(N, 2)`` distinct free ``(col, row)`` goal cells
    :param seed: tie-breaking seed (any int; each step salts it with the step count)
    :raises ValueError: a goal off the map, blocked or repeated
    """

    def __init__(self, grid_map: GridMap, goals: np.ndarray, seed: int = 0) -> None:
        self.grid_map = grid_map
        self.goal = _flat(grid_map, goals, "goal")
        self.goals = _cells(grid_map, self.goal)
        self.dist = distance_stack(grid_map, self.goals)
        self.free = ~grid_map.blocked.ravel()
        self.base = base_priorities(len(self.goal))
        #: ``(N,)`` the robots' current priorities (PIBT's: grow off the goal, reset on it)
        self.priority = self.base.copy()
        self.seed = int(seed) % _SALT_MOD
        #: steps planned so far
        self.steps = 0

    def step(self, cells: np.ndarray, hold: np.ndarray | None = None) -> np.ndarray:
        """The robots' next cells ``(N, 2)`` ``(col, row)``, priorities updated.

        :param cells: ``(N, 2)`` distinct free current cells
        :param hold: ``(N,)`` bool robots that must stay on their cell this step (``None``: none)
        :raises ValueError: cells off the map, blocked or repeated, or of another team size
        """
        cur = _flat(self.grid_map, cells, "current")
        if len(cur) != len(self.goal):
            raise ValueError(f"GridPIBT plans {len(self.goal)} robots, given {len(cur)} cells")
        hold = np.zeros(len(cur), dtype=bool) if hold is None else np.asarray(hold, dtype=bool)
        nxt = np.empty(len(cur), dtype=np.int64)
        salt = (self.seed * 1_000_003 + self.steps) % _SALT_MOD
        width = self.grid_map.width
        pibt_grid_kernels.pibt_grid4_next(
            cur, self.goal, self.dist, self.free, width, self.priority, self.base, hold, salt, nxt
        )
        self.steps += 1
        return _cells(self.grid_map, nxt)
