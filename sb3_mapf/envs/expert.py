"""The A* expert as exact distance fields.

For a target cell, Dijkstra on the 8-connected grid (straight move cost 1, diagonal
sqrt 2, a diagonal only when both orthogonal neighbours are free: no corner cutting)
gives the exact shortest-path length from every cell. That is what A* would return from
any start, computed once per target instead of once per agent per step; the expert move
is then a table lookup. Fields are cached by ``(map content, target cell)`` so episodes
on the same map reuse them.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from sb3_mapf.envs import _kernels
from sb3_mapf.envs.actions import ACTION_OFFSETS, ACTION_STEP_COST, N_ACTIONS
from sb3_mapf.envs.maps import GridMap

#: Number of expert path cells stored per start cell (what the lattice can show).
PATH_HORIZON = 16
_TIE_TOL = 1e-9


def allowed_moves(grid_map: GridMap) -> np.ndarray:
    """``(9, H, W)`` bool: may action ``a`` be taken from cell ``[row, col]`` on the grid?

    Action 0 (stay) is allowed on every free cell; a move needs a free destination and,
    for a diagonal, both orthogonal neighbours free.
    """
    cached = grid_map._cache.get("allowed_moves")
    if cached is not None:
        return cached
    h, w = grid_map.height, grid_map.width
    pad = grid_map.padded(1)
    free = ~grid_map.blocked
    out = np.zeros((N_ACTIONS, h, w), dtype=bool)
    out[0] = free
    for a in range(1, N_ACTIONS):
        dx, dy = ACTION_OFFSETS[a]
        ok = free & ~pad[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
        if dx != 0 and dy != 0:
            ok &= ~pad[1 : 1 + h, 1 + dx : 1 + dx + w] & ~pad[1 + dy : 1 + dy + h, 1 : 1 + w]
        out[a] = ok
    out.setflags(write=False)
    grid_map._cache["allowed_moves"] = out
    return out


def distance_field(grid_map: GridMap, target: tuple[int, int]) -> np.ndarray:
    """Exact shortest-path length (cells) from every cell to ``target = (col, row)``.

    Blocked and unreachable cells get ``inf``. Moves are symmetric, so the distance *to*
    the target equals the distance *from* it.
    """
    col, row = int(target[0]), int(target[1])
    if not grid_map.is_free(col, row):
        raise ValueError(
            f"target cell {(col, row)} is blocked or outside the {grid_map.width}x{grid_map.height} map"
        )
    allowed = allowed_moves(grid_map)
    dist = np.full((grid_map.height, grid_map.width), np.inf)
    _kernels.dijkstra(allowed, ACTION_OFFSETS, ACTION_STEP_COST, row, col, dist)
    return dist


@dataclass(frozen=True)
class TargetField:
    """Everything the env needs about one target, computed once.

    :param target: ``(col, row)``
    :param distance: ``(H, W)`` exact path length to the target (``inf`` if unreachable)
    :param action: ``(H, W)`` int8 expert action from each cell (0 on the target and where unreachable)
    :param neighbour_distance: ``(H, W, 9)`` distance of the cell reached by each action, ``inf``
        where the move is not allowed (index 0 is the cell itself)
    :param path: ``(H * W, PATH_HORIZON)`` int32 flat indices ``row * W + col`` of the next cells
        of the expert path (the target repeats once reached)
    """

    target: tuple[int, int]
    distance: np.ndarray
    action: np.ndarray
    neighbour_distance: np.ndarray
    path: np.ndarray


def build_target_field(grid_map: GridMap, target: tuple[int, int]) -> TargetField:
    """Distance field, expert actions and path table for one target (uncached)."""
    dist = distance_field(grid_map, target)
    allowed = allowed_moves(grid_map)
    h, w = grid_map.height, grid_map.width
    padded = np.full((h + 2, w + 2), np.inf)
    padded[1:-1, 1:-1] = dist
    nbr = np.empty((h, w, N_ACTIONS))
    for a in range(N_ACTIONS):
        dx, dy = ACTION_OFFSETS[a]
        nbr[:, :, a] = np.where(allowed[a], padded[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w], np.inf)
    # Expert move = argmin(step cost + distance of the neighbour); ties go to the lowest action index.
    total = nbr[:, :, 1:] + ACTION_STEP_COST[1:]
    best = total.min(axis=2)
    action = (np.argmax(total <= best[:, :, None] + _TIE_TOL, axis=2) + 1).astype(np.int8)
    col, row = int(target[0]), int(target[1])
    action[~np.isfinite(dist)] = 0
    action[row, col] = 0
    rows, cols = np.indices((h, w))
    successor = ((rows + ACTION_OFFSETS[action][..., 1]) * w + cols + ACTION_OFFSETS[action][..., 0]).ravel()
    path = np.empty((h * w, PATH_HORIZON), dtype=np.int32)
    path[:, 0] = successor
    for k in range(1, PATH_HORIZON):
        path[:, k] = successor[path[:, k - 1]]
    for arr in (dist, action, nbr, path):
        arr.setflags(write=False)
    return TargetField((col, row), dist, action, nbr, path)


class FieldCache:
    """LRU cache of :class:`TargetField` keyed by ``(map content hash, target cell)``.

    :param maxsize: number of fields kept (one 24x24 field takes about 80 kB)
    """

    def __init__(self, maxsize: int = 1024) -> None:
        self.maxsize = maxsize
        self._store: OrderedDict[tuple[str, int, int], TargetField] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def get(self, grid_map: GridMap, target: tuple[int, int]) -> TargetField:
        key = (grid_map.key, int(target[0]), int(target[1]))
        field = self._store.get(key)
        if field is not None:
            self.hits += 1
            self._store.move_to_end(key)
            return field
        self.misses += 1
        field = build_target_field(grid_map, target)
        self._store[key] = field
        if len(self._store) > self.maxsize:
            self._store.popitem(last=False)
        return field

    def clear(self) -> None:
        self._store.clear()


#: Process-wide cache shared by every env copy in the process.
FIELD_CACHE = FieldCache()


def target_field(grid_map: GridMap, target: tuple[int, int]) -> TargetField:
    """Cached :func:`build_target_field`."""
    return FIELD_CACHE.get(grid_map, target)
