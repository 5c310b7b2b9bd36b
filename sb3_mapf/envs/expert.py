"""The A* expert as exact distance fields.

For a target cell, Dijkstra on the 8-connected grid (straight move cost 1, diagonal
sqrt 2, a diagonal only when both orthogonal neighbours are free: no corner cutting)
gives the exact shortest-path length from every cell. That is what A* would return from
any start, computed once per target instead of once per agent per step.

A field stores per free cell the number of straight and diagonal moves of a shortest path and
the expert move there, in two ``uint16`` (4 bytes; ``uint32`` on maps whose paths may be longer
than the 16-bit layout holds). The neighbour distances are derived from it per agent and step in
the kernels (:mod:`sb3_mapf.envs.field_kernels`), and the expert path follows the stored moves.

Fields are cached by ``(map content, target cell)`` in a least-recently-used cache bounded in
bytes (:class:`FieldCache`), so episodes on the same map reuse them while big maps stay bounded.
"""

from __future__ import annotations

import os
import weakref
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from sb3_mapf.envs import field_kernels
from sb3_mapf.envs.actions import ACTION_OFFSETS, N_ACTIONS
from sb3_mapf.envs.constants import PATH_HORIZON
from sb3_mapf.envs.maps import GridMap

#: Environment variable that sets the default byte bound of the process-wide cache, in MiB.
CACHE_ENV_VAR = "SB3_MAPF_FIELD_CACHE_MB"
#: Default byte bound of the process-wide cache (per process: every vec-env worker has its own).
DEFAULT_CACHE_MB = 64.0
#: Largest straight count of the ``uint16`` layout (stored + 1; 0 marks an unreachable cell).
_U16_MAX_STRAIGHT = np.iinfo(np.uint16).max - 1
#: Largest diagonal count of the ``uint16`` layout (stored * 16 + the action).
_U16_MAX_DIAGONAL = (np.iinfo(np.uint16).max >> 4) - 1


def allowed_moves(grid_map: GridMap) -> np.ndarray:
    """``(9, H, W)`` bool: may action ``a`` be taken from cell ``[row, col]`` on the grid?

    Action 0 (stay) is allowed on every free cell; a move needs a free destination and,
    for a diagonal, both orthogonal neighbours free.
    """
    return grid_map.derived("allowed_moves", _allowed_moves)


def _allowed_moves(grid_map: GridMap) -> np.ndarray:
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
    return out


def move_mask(grid_map: GridMap) -> np.ndarray:
    """``(H, W)`` uint16: bit ``a`` set when action ``a`` is allowed (:func:`allowed_moves`) from the cell."""

    def build(gm: GridMap) -> np.ndarray:
        allowed = allowed_moves(gm)
        mask = np.zeros((gm.height, gm.width), dtype=np.uint16)
        for a in range(N_ACTIONS):
            mask |= allowed[a].astype(np.uint16) << a
        return mask

    return grid_map.derived("move_mask", build)


def cell_index(grid_map: GridMap) -> np.ndarray:
    """``(H, W)`` int32: rank of each free cell in row-major order (the row of a field), -1 if blocked."""

    def build(gm: GridMap) -> np.ndarray:
        free = ~gm.blocked
        index = np.full(free.shape, -1, dtype=np.int32)
        index[free] = np.arange(int(free.sum()), dtype=np.int32)
        return index

    return grid_map.derived("cell_index", build)


def count_dtype(grid_map: GridMap) -> np.dtype:
    """Dtype of a field on ``grid_map``: ``uint16`` when no shortest path can have more than
    65 534 straight or 4 094 diagonal moves, else ``uint32``.

    A path has fewer moves than its component has cells, its length is at most twice the
    eccentricity ``e`` of any cell of the component (triangle inequality), and its diagonal count
    at most its length / sqrt 2: one search per component of more than 4 095 cells bounds them all.
    """
    return grid_map.derived("count_dtype", _count_dtype)


def _count_dtype(grid_map: GridMap) -> np.dtype:
    labels = grid_map.components()
    sizes = np.bincount(labels[labels >= 0])
    dtype = np.dtype(np.uint16)
    scratch = None
    for label in np.nonzero(sizes > _U16_MAX_DIAGONAL + 1)[0]:
        row, col = np.argwhere(labels == label)[0]
        if scratch is None:
            scratch = np.zeros((int(sizes.sum()), 2), dtype=np.uint32)
        else:
            scratch[:] = 0
        ecc = search(grid_map, int(row), int(col), scratch)
        moves = int(sizes[label]) - 1
        longest, most_diagonal = min(moves, 2.0 * ecc), min(moves, np.sqrt(2.0) * ecc)
        if longest > _U16_MAX_STRAIGHT or most_diagonal > _U16_MAX_DIAGONAL:
            dtype = np.dtype(np.uint32)
            break
    return dtype


def search(grid_map: GridMap, row: int, col: int, out: np.ndarray) -> float:
    """Fill ``out`` ``(F, 2)`` (zeroed) with the field of ``(row, col)``: the move counts of the shortest
    paths and the expert moves (:func:`~sb3_mapf.envs.field_kernels.octile_field`); returns the largest
    finite distance."""
    index, mask = cell_index(grid_map), move_mask(grid_map)
    room = out.shape[0] + 16  # a search pushes about one entry per cell; 4 per cell always suffice
    while True:
        queues = (np.empty(room, np.int32), np.empty(room), np.empty(room, np.int32), np.empty(room))
        ecc = field_kernels.octile_field(mask, index, row, col, out, *queues)
        if ecc >= 0.0:
            return ecc
        out[:] = 0
        room = 4 * out.shape[0] + 16


def field_nbytes(grid_map: GridMap) -> int:
    """Bytes of one :class:`TargetField` on ``grid_map``."""
    return int((~grid_map.blocked).sum()) * 2 * count_dtype(grid_map).itemsize


@dataclass(frozen=True, eq=False)
class TargetField:
    """The exact shortest paths to one target.

    :param grid_map: the map
    :param target: ``(col, row)``
    :param moves: ``(F, 2)`` per free cell (row ``cell_index(grid_map)[row, col]``): straight moves
        + 1 and diagonal moves * 16 + expert action of a shortest path to the target, ``(0, 0)``
        where it is unreachable
    """

    grid_map: GridMap
    target: tuple[int, int]
    moves: np.ndarray

    @property
    def nbytes(self) -> int:
        return int(self.moves.nbytes)

    def _tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h, w = self.grid_map.height, self.grid_map.width
        dist = np.empty((h, w))
        action = np.empty((h, w), dtype=np.int8)
        path = np.empty((h * w, PATH_HORIZON), dtype=np.int32)
        field_kernels.field_tables(
            self.moves, cell_index(self.grid_map), move_mask(self.grid_map), dist, action, path
        )
        return dist, action, path

    @property
    def distance(self) -> np.ndarray:
        """``(H, W)`` float64 path length to the target (``inf`` if blocked or unreachable), on demand."""
        dist = np.empty((self.grid_map.height, self.grid_map.width))
        field_kernels.field_distance_table(self.moves, cell_index(self.grid_map), dist)
        return dist

    @property
    def action(self) -> np.ndarray:
        """``(H, W)`` int8 expert action from each cell (0 on the target and where unreachable), on demand."""
        return self._tables()[1]

    @property
    def path(self) -> np.ndarray:
        """``(H * W, PATH_HORIZON)`` int32 flat indices ``row * W + col`` of the next cells of the expert
        path from each cell (the target repeats once reached), computed on demand."""
        return self._tables()[2]


def build_target_field(grid_map: GridMap, target: tuple[int, int]) -> TargetField:
    """The field of one target (uncached)."""
    col, row = int(target[0]), int(target[1])
    if not grid_map.is_free(col, row):
        raise ValueError(
            f"target cell {(col, row)} is blocked or outside the {grid_map.width}x{grid_map.height} map"
        )
    moves = np.zeros((int(np.count_nonzero(cell_index(grid_map) >= 0)), 2), dtype=count_dtype(grid_map))
    search(grid_map, row, col, moves)  # the expert moves too (no second pass)
    moves.setflags(write=False)
    return TargetField(grid_map, (col, row), moves)


def distance_field(grid_map: GridMap, target: tuple[int, int]) -> np.ndarray:
    """Exact shortest-path length (cells) from every cell to ``target = (col, row)``.

    Blocked and unreachable cells get ``inf``. Moves are symmetric, so the distance *to*
    the target equals the distance *from* it.
    """
    return build_target_field(grid_map, target).distance


def _default_max_bytes() -> int:
    raw = os.environ.get(CACHE_ENV_VAR)
    if raw is None:
        return int(DEFAULT_CACHE_MB * 2**20)
    try:
        mb = float(raw)
    except ValueError:
        mb = -1.0
    if not mb >= 0:
        raise ValueError(f"{CACHE_ENV_VAR} must be a number of MiB >= 0, got {raw!r}")
    return int(mb * 2**20)


class FieldCache:
    """Least-recently-used cache of :class:`TargetField` keyed by ``(map content hash, target cell)``,
    bounded in bytes.

    Evicting a field only drops the cache's reference: a world copies the fields of its agents
    when it resets (:meth:`checkout`), and a caller holding a :class:`TargetField` keeps it intact.
    A world reserves room (:meth:`reserve`) for one team: the env computes a team's fields while placing it
    and the world loads them right after, so the cache holds at least that many until then (or a
    team larger than the bound would evict its own fields before they are loaded, and recompute
    them). A field larger than the bound is returned without being cached.

    :param max_bytes: bound on the bytes of the cached fields; ``None``: the environment variable
        ``SB3_MAPF_FIELD_CACHE_MB`` (MiB) or 64 MiB
    """

    def __init__(self, max_bytes: int | None = None) -> None:
        self._store: OrderedDict[tuple[str, int, int], TargetField] = OrderedDict()
        self._nbytes = 0
        self._reserved: dict[int, int] = {}
        self.hits = 0
        self.misses = 0
        self.max_bytes = _default_max_bytes() if max_bytes is None else max_bytes

    @property
    def max_bytes(self) -> int:
        return self._max_bytes

    @max_bytes.setter
    def max_bytes(self, value: int) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f"FieldCache.max_bytes must be an integer >= 0, got {value!r}")
        self._max_bytes = int(value)
        self._evict(0)

    @property
    def bound(self) -> int:
        """The bound in force: ``max_bytes``, or the largest live reservation when that is larger."""
        return max(self._max_bytes, max(self._reserved.values(), default=0))

    @property
    def nbytes(self) -> int:
        """Bytes of the fields the cache holds now."""
        return self._nbytes

    def __len__(self) -> int:
        return len(self._store)

    def keys(self) -> list[tuple[str, int, int]]:
        """Cached keys, least recently used first."""
        return list(self._store)

    def reserve(self, owner: object, nbytes: int) -> None:
        """Keep room for ``nbytes`` of fields while ``owner`` lives (replaces its previous reservation)."""
        key = id(owner)
        if key not in self._reserved:
            weakref.finalize(owner, self._reserved.pop, key, None)
        self._reserved[key] = int(nbytes)

    def _evict(self, incoming: int, bound: int | None = None) -> None:
        limit = self.bound if bound is None else bound
        while self._store and self._nbytes + incoming > limit:
            _, old = self._store.popitem(last=False)
            self._nbytes -= old.nbytes

    def get(self, grid_map: GridMap, target: tuple[int, int]) -> TargetField:
        """The field of ``target`` on ``grid_map``, built on a miss, now the most recently used."""
        key = (grid_map.key, int(target[0]), int(target[1]))
        field = self._store.get(key)
        if field is not None:
            self.hits += 1
            self._store.move_to_end(key)
            return field
        self.misses += 1
        field = build_target_field(grid_map, target)
        if field.nbytes <= self.bound:
            self._evict(field.nbytes)
            self._store[key] = field
            self._nbytes += field.nbytes
        return field

    def checkout(self, grid_map: GridMap, target: tuple[int, int]) -> TargetField:
        """:meth:`get` for a caller that copies the field: while the cache holds more than ``max_bytes``
        (a reservation let it grow) the field leaves the cache instead of becoming the most recent."""
        field = self.get(grid_map, target)
        if self._nbytes > self._max_bytes:
            key = (grid_map.key, int(target[0]), int(target[1]))
            if self._store.pop(key, None) is not None:
                self._nbytes -= field.nbytes
        return field

    def clear(self) -> None:
        self._store.clear()
        self._nbytes = 0


#: Process-wide cache shared by every env copy in the process.
FIELD_CACHE = FieldCache()


def target_field(grid_map: GridMap, target: tuple[int, int]) -> TargetField:
    """Cached :func:`build_target_field`."""
    return FIELD_CACHE.get(grid_map, target)
