"""Seeded map generators (random, room, maze, warehouse) and the generated names that call them.

``<family>-<width>-<height>-<param>-s<seed>`` (:data:`MAP_FAMILIES`), e.g. ``room-32-32-4-s7``: the
same name always gives the same map. The size a name declares is checked before anything is built.
"""

from __future__ import annotations

import re
from collections.abc import Callable

import numpy as np

from sb3_mapf.envs.grid_map import GridMap, check_map_size


def random_map(
    width: int,
    height: int,
    obstacle_density: float = 0.2,
    seed: int | np.random.Generator | None = None,
    name: str = "random",
) -> GridMap:
    """A random map whose free cells form one connected region.

    Obstacles are drawn independently with probability ``obstacle_density``; free cells
    outside the largest 4-connected region are then blocked, so every free cell is
    reachable from every other.

    :param width: number of columns (>= 1)
    :param height: number of rows (>= 1)
    :param obstacle_density: probability that a cell is blocked, in [0, 1)
    :param seed: seed or generator
    """
    if not isinstance(width, (int, np.integer)) or not isinstance(height, (int, np.integer)):
        raise TypeError(f"width and height must be integers, got {width!r} and {height!r}")
    if width < 1 or height < 1:
        raise ValueError(f"width and height must be >= 1, got {width} x {height}")
    if not 0.0 <= obstacle_density < 1.0:
        raise ValueError(f"obstacle_density must be in [0, 1), got {obstacle_density}")
    rng = np.random.default_rng(seed)
    blocked = rng.random((height, width)) < obstacle_density
    if blocked.all():
        blocked[rng.integers(height), rng.integers(width)] = False
    labels = GridMap(blocked).components()
    counts = np.bincount(labels[labels >= 0])
    keep = int(np.argmax(counts))
    return GridMap(labels != keep, name=name)


def _check_size(width: object, height: object) -> None:
    for label, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{label} must be an integer >= 1, got {value!r}")


def _check_param(label: str, value: object, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ValueError(f"{label} must be an integer >= {lo}, got {value!r}")
    return int(value)


def room_map(
    width: int,
    height: int,
    room_size: int = 8,
    seed: int | np.random.Generator | None = None,
    extra_doors: float = 0.5,
    name: str = "room",
) -> GridMap:
    """A grid of rectangular rooms joined by doors of width 1 (like the benchmark's ``room-*`` maps).

    Walls one cell thick run along every column and row ``k * room_size - 1`` (none on the map's
    last column or row: the map edge is the wall there), so rooms are ``room_size - 1`` cells wide
    (the last ones may be wider). Two rooms that share a wall get a one-cell door at a random place
    along it: always along a random spanning tree of the rooms (so every room is reachable), and
    with probability ``extra_doors`` for every other shared wall (so there are loops).

    :param width: number of columns (>= 1)
    :param height: number of rows (>= 1)
    :param room_size: wall spacing in cells (>= 2): rooms of ``room_size - 1`` free cells across
    :param seed: seed or generator
    :param extra_doors: probability of a door in a wall not on the spanning tree, in [0, 1]
    """
    _check_size(width, height)
    room_size = _check_param("room_size", room_size, 2)
    if not 0.0 <= extra_doors <= 1.0:
        raise ValueError(f"extra_doors must be in [0, 1], got {extra_doors!r}")
    rng = np.random.default_rng(seed)
    walls_x = np.arange(room_size - 1, width - 1, room_size)
    walls_y = np.arange(room_size - 1, height - 1, room_size)
    blocked = np.zeros((height, width), dtype=bool)
    blocked[:, walls_x] = True
    blocked[walls_y, :] = True
    # Room i along an axis spans [lo[i], hi[i]]; room (i, j) has index j * nx + i.
    lo_x, hi_x = np.r_[0, walls_x + 1], np.r_[walls_x - 1, width - 1]
    lo_y, hi_y = np.r_[0, walls_y + 1], np.r_[walls_y - 1, height - 1]
    nx, ny = len(lo_x), len(lo_y)
    # Each shared wall: (room a, room b, door cells to choose from as (rows, cols)).
    walls: list[tuple[int, int, np.ndarray, np.ndarray]] = []
    for j in range(ny):
        rows = np.arange(lo_y[j], hi_y[j] + 1)
        for i in range(nx - 1):
            walls.append((j * nx + i, j * nx + i + 1, rows, np.full(len(rows), walls_x[i])))
    for j in range(ny - 1):
        for i in range(nx):
            cols = np.arange(lo_x[i], hi_x[i] + 1)
            walls.append((j * nx + i, (j + 1) * nx + i, np.full(len(cols), walls_y[j]), cols))
    parent = list(range(nx * ny))

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for w in rng.permutation(len(walls)):  # random Kruskal: a uniform-ish random spanning tree
        a, b, rows, cols = walls[w]
        ra, rb = root(a), root(b)
        if ra != rb or rng.random() < extra_doors:
            parent[ra] = rb
            k = int(rng.integers(len(rows)))
            blocked[rows[k], cols[k]] = False
    return GridMap(blocked, name=name)


def maze_map(
    width: int,
    height: int,
    corridor_width: int = 1,
    seed: int | np.random.Generator | None = None,
    loops: float = 0.0,
    name: str = "maze",
) -> GridMap:
    """A maze of corridors ``corridor_width`` cells wide between walls one cell thick (like ``maze-*``).

    The maze cells form a lattice of pitch ``corridor_width + 1``; a randomized depth-first search
    (the recursive backtracker) carves a perfect maze: a spanning tree, so every corridor is
    reachable and, with ``loops=0``, there is exactly one way between two places. Columns and rows
    left over at the top and right edges, fewer than a corridor, stay blocked.

    :param width: number of columns (>= ``corridor_width``)
    :param height: number of rows (>= ``corridor_width``)
    :param corridor_width: corridor width in cells (>= 1; the benchmark's mazes use 1 to 4)
    :param seed: seed or generator
    :param loops: probability of removing each wall segment the tree kept, in [0, 1] (0: a perfect maze)
    """
    _check_size(width, height)
    corridor_width = _check_param("corridor_width", corridor_width, 1)
    if width < corridor_width or height < corridor_width:
        raise ValueError(
            f"a maze with corridor_width={corridor_width} needs width and height >= {corridor_width}, "
            f"got {width} x {height}"
        )
    if not 0.0 <= loops <= 1.0:
        raise ValueError(f"loops must be in [0, 1], got {loops!r}")
    rng = np.random.default_rng(seed)
    pitch = corridor_width + 1
    nx, ny = (width + 1) // pitch, (height + 1) // pitch
    blocked = np.ones((height, width), dtype=bool)
    for j in range(ny):
        for i in range(nx):
            blocked[j * pitch : j * pitch + corridor_width, i * pitch : i * pitch + corridor_width] = False

    def open_wall(i: int, j: int, di: int, dj: int) -> None:
        if di:  # the wall column between (i, j) and (i + 1, j)
            c = i * pitch + corridor_width
            blocked[j * pitch : j * pitch + corridor_width, c] = False
        else:
            r = j * pitch + corridor_width
            blocked[r, i * pitch : i * pitch + corridor_width] = False

    visited = np.zeros((ny, nx), dtype=bool)
    start = (int(rng.integers(nx)), int(rng.integers(ny)))
    visited[start[1], start[0]] = True
    stack = [start]
    while stack:
        i, j = stack[-1]
        options = [
            (di, dj)
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if 0 <= i + di < nx and 0 <= j + dj < ny and not visited[j + dj, i + di]
        ]
        if not options:
            stack.pop()
            continue
        di, dj = options[int(rng.integers(len(options)))]
        # open_wall takes the lower cell of the pair
        open_wall(min(i, i + di), min(j, j + dj), abs(di), abs(dj))
        visited[j + dj, i + di] = True
        stack.append((i + di, j + dj))
    if loops > 0.0:
        for j in range(ny):
            for i in range(nx):
                if i + 1 < nx and rng.random() < loops:
                    open_wall(i, j, 1, 0)
                if j + 1 < ny and rng.random() < loops:
                    open_wall(i, j, 0, 1)
    return GridMap(blocked, name=name)


def warehouse_map(
    width: int,
    height: int,
    shelf_length: int = 8,
    seed: int | np.random.Generator | None = None,
    gaps: float = 0.1,
    name: str = "warehouse",
) -> GridMap:
    """Warehouse shelves: blocks 2 cells deep and ``shelf_length`` long in a regular grid.

    Shelf rows are separated by aisles 1 cell wide, shelf blocks along a row by cross aisles
    2 cells wide; a free margin at least 2 cells wide runs along the left and right edges (where
    the pick stations of a real warehouse are) and at least 1 along the bottom and top. Each shelf block is
    left out with probability ``gaps`` (the seeded part). Every shelf is surrounded by free cells,
    so the free cells form one region.

    :param width: number of columns (>= 1; a map too small for a shelf is empty)
    :param height: number of rows (>= 1)
    :param shelf_length: cells per shelf block along x (>= 1)
    :param seed: seed or generator
    :param gaps: probability that a shelf block is missing, in [0, 1]
    """
    _check_size(width, height)
    shelf_length = _check_param("shelf_length", shelf_length, 1)
    if not 0.0 <= gaps <= 1.0:
        raise ValueError(f"gaps must be in [0, 1], got {gaps!r}")
    rng = np.random.default_rng(seed)
    blocked = np.zeros((height, width), dtype=bool)
    for row in range(1, height - 2, 3):  # rows row, row + 1 shelf; row + 2 aisle; top row stays free
        for col in range(2, width - 1 - shelf_length, shelf_length + 2):  # 2 free columns at the right
            if rng.random() >= gaps:
                blocked[row : row + 2, col : col + shelf_length] = True
    return GridMap(blocked, name=name)


#: Generated map families usable in names ``<family>-<width>-<height>-<param>-s<seed>``:
#: family -> (generator, name of the generator argument that ``<param>`` sets, how it is read).
MAP_FAMILIES: dict[str, tuple[Callable[..., GridMap], str, Callable[[int], object]]] = {
    "random": (random_map, "obstacle_density", lambda percent: percent / 100.0),
    "room": (room_map, "room_size", int),
    "maze": (maze_map, "corridor_width", int),
    "warehouse": (warehouse_map, "shelf_length", int),
}
_GENERATED_NAME = re.compile(r"^(?P<family>[a-z]+)-(?P<w>\d+)-(?P<h>\d+)-(?P<param>\d+)-s(?P<seed>\d+)$")


def generated_map(name: str) -> GridMap:
    """The generated map called ``name = "<family>-<width>-<height>-<param>-s<seed>"``.

    ``<param>`` is the family's own number: ``random`` the obstacle percentage (``random-32-32-10-s3``
    is 10 % obstacles, like the benchmark's ``random-32-32-10`` but a different map), ``room`` the
    wall spacing (``room-32-32-4-s0``: rooms 3 cells across, like ``room-32-32-4``), ``maze`` the
    corridor width, ``warehouse`` the shelf length. The map's ``name`` is ``name``, and the same
    name always gives the same map (the generators are seeded with ``<seed>``).

    :raises ValueError: naming the part of ``name`` that is wrong
    """
    match = _GENERATED_NAME.match(name) if isinstance(name, str) else None
    if match is None:
        raise ValueError(
            f"generated map name {name!r} must look like '<family>-<width>-<height>-<param>-s<seed>', "
            f"e.g. 'room-32-32-4-s0' (families: {', '.join(MAP_FAMILIES)})"
        )
    family = match["family"]
    if family not in MAP_FAMILIES:
        raise ValueError(
            f"generated map {name!r}: unknown family {family!r}; families: {', '.join(MAP_FAMILIES)}"
        )
    generator, param_name, convert = MAP_FAMILIES[family]
    check_map_size(int(match["w"]), int(match["h"]), f"generated map {name!r}")
    kwargs = {param_name: convert(int(match["param"])), "seed": int(match["seed"]), "name": name}
    try:
        return generator(int(match["w"]), int(match["h"]), **kwargs)
    except ValueError as exc:
        raise ValueError(f"generated map {name!r}: {exc}") from None
