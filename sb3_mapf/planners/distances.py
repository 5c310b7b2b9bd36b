"""4-connected goal distances of the grid planners: one compiled BFS per goal, cached per map.

PIBT and LaCAM ask "how far is this cell from my goal?" for every candidate move of every agent at
every step. ``pymapf`` answers from a pure-Python Dijkstra dict per agent
(``pymapf.algorithms.search.distance_table``): 0.22 s and about 47 000 dict entries per goal on
``Berlin_1_256``, so 1 024 agents cost minutes and gigabytes before the first step. Here each goal's
table is the env's compiled 4-connected breadth-first search
(:func:`~sb3_mapf.envs.field_kernels.grid4_field`, over the env's move mask) into a dense ``(H, W)``
array, read through a ``memoryview`` (a Python int per ``view[row, col]``, as fast as the dict's
``get``). The values are the same move counts, ``inf`` where the goal cannot be reached, so a planner
given :class:`GoalDistances` makes the plan it makes with ``pymapf``'s tables.

Tables are cached by ``(map content, goal cell)`` in a least-recently-used cache bounded in bytes
(:data:`CACHE_BYTES`): episodes on a small map reuse their goals, a big team on a big map keeps its
own tables while it plans.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from sb3_mapf.envs import field_kernels
from sb3_mapf.envs.expert import move_mask
from sb3_mapf.envs.maps import GridMap

__all__ = [
    "CACHE_BYTES",
    "GoalDistances",
    "clear_cache",
    "distance_dtype",
    "distance_stack",
    "goal_distances",
]

#: Byte bound of the process-wide table cache (1 024 goals on ``Berlin_1_256`` take 134 MB).
CACHE_BYTES = 256 * 2**20

_CACHE: OrderedDict[tuple[str, int, int], np.ndarray] = OrderedDict()
_cached_bytes = 0


def distance_dtype(grid_map: GridMap) -> np.dtype:
    """``uint16`` when every 4-connected path length fits below its largest value (a shortest path
    has fewer moves than the map has free cells), else ``uint32``; the largest value marks blocked
    and unreachable cells."""
    free = int((~grid_map.blocked).sum())
    return np.dtype(np.uint16) if free <= np.iinfo(np.uint16).max else np.dtype(np.uint32)


def goal_distances(grid_map: GridMap, row: int, col: int) -> np.ndarray:
    """The 4-connected move count from every cell to ``(row, col)``, ``(H, W)``, read-only; blocked and
    unreachable cells hold ``np.iinfo(distance_dtype(grid_map)).max``.

    :param grid_map: the map
    :param row: the goal's row
    :param col: the goal's column
    :raises ValueError: the goal is off the map or blocked
    """
    global _cached_bytes
    key = (grid_map.key, int(row), int(col))
    table = _CACHE.get(key)
    if table is not None:
        _CACHE.move_to_end(key)
        return table
    h, w = grid_map.height, grid_map.width
    if not (0 <= row < h and 0 <= col < w) or grid_map.blocked[row, col]:
        raise ValueError(
            f"goal (row={row}, col={col}) must be a free cell of the {h}x{w} map {grid_map.name!r}"
        )
    dtype = distance_dtype(grid_map)
    table = np.empty((h, w), dtype=dtype)
    queue = np.empty(h * w, dtype=np.int32)
    field_kernels.grid4_field(move_mask(grid_map), int(row), int(col), np.iinfo(dtype).max, table, queue)
    table.setflags(write=False)
    _CACHE[key] = table
    _cached_bytes += table.nbytes
    while _cached_bytes > CACHE_BYTES and len(_CACHE) > 1:
        _, old = _CACHE.popitem(last=False)
        _cached_bytes -= old.nbytes
    return table


def distance_stack(grid_map: GridMap, goals: np.ndarray) -> np.ndarray:
    """Every robot's table in one array, the compiled PIBT's input: ``(N, H * W)``, row ``i`` the
    flattened :func:`goal_distances` of goal ``i`` (one copy of the cached tables).

    :param grid_map: the map
    :param goals: ``(N, 2)`` int goal cells ``(col, row)``
    :raises ValueError: a goal is off the map or blocked
    """
    goals = np.asarray(goals, dtype=np.int64).reshape(-1, 2)
    out = np.empty((len(goals), grid_map.height * grid_map.width), dtype=distance_dtype(grid_map))
    for i, (col, row) in enumerate(goals):
        out[i] = goal_distances(grid_map, int(row), int(col)).ravel()
    return out


def clear_cache() -> None:
    """Forget every cached table (a benchmark times the tables' building with each solve)."""
    global _cached_bytes
    _CACHE.clear()
    _cached_bytes = 0


class GoalDistances:
    """Each agent's distance to its goal, the ``distance(name, cell)`` callable of ``pymapf``'s PIBT.

    :param grid_map: the map
    :param goals: agent name -> goal ``(row, col)`` (``pymapf``'s cell order)
    """

    def __init__(self, grid_map: GridMap, goals: dict[str, tuple[int, int]]) -> None:
        self.unreachable = int(np.iinfo(distance_dtype(grid_map)).max)
        #: agent name -> its ``(H, W)`` table
        self.tables = {name: goal_distances(grid_map, int(r), int(c)) for name, (r, c) in goals.items()}
        self._views = {name: memoryview(table) for name, table in self.tables.items()}

    def __call__(self, name: str, cell: tuple[int, int]) -> float:
        """Moves from ``cell`` ``(row, col)`` to agent ``name``'s goal (an int), ``inf`` if unreachable."""
        d = self._views[name][cell]
        return float("inf") if d == self.unreachable else d

    def reachable(self, name: str, cell: tuple[int, int]) -> bool:
        """Can agent ``name`` reach its goal from ``cell``?"""
        return self._views[name][cell] != self.unreachable
