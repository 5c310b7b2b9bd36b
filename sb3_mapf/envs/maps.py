"""Occupancy-grid maps: the MovingAI ``.map`` format, the shipped maps and seeded generators.

A :class:`GridMap` stores ``blocked[row, col]`` with **row 0 at the bottom** (y up), so
cell ``(col, row)`` spans ``[col, col + 1) x [row, row + 1)`` in world coordinates. A
MovingAI file lists its rows from the top, so the *last* line of the file is row 0.

Names :func:`get_map` understands (see docs/MAPS.md):

- the built-in maps ``env1`` ... ``env5``, ``unknown`` (:data:`BUILTIN_MAPS`);
- the shipped MovingAI benchmark maps, e.g. ``random-32-32-10`` (:data:`MOVINGAI_MAPS`);
- generated maps ``<family>-<width>-<height>-<param>-s<seed>`` (:data:`MAP_FAMILIES`), e.g.
  ``room-32-32-4-s7``: the same name always gives the same map.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from sb3_mapf.untrusted import MAX_MAP_CELLS, quote

#: Characters of the MovingAI format. ``.``/``G``/``S`` are passable; ``@``/``O``/``T``/``W``
#: are blocked (``W`` water is only passable from water, which a 2-D robot cannot use).
FREE_CHARS = frozenset(".GS")
BLOCKED_CHARS = frozenset("@OTW")
# byte -> 0 free, 1 blocked, -1 not a cell character (for the vectorized parse)
_CELL_KIND = np.full(256, -1, dtype=np.int8)
_CELL_KIND[[ord(c) for c in FREE_CHARS]] = 0
_CELL_KIND[[ord(c) for c in BLOCKED_CHARS]] = 1

#: Directory of the shipped maps: package data (``sb3_mapf/envs/maps``, also reachable as
#: ``configs/maps`` in a checkout), so a plain ``pip install`` finds them; override with the
#: environment variable ``SB3_MAPF_MAPS_DIR``.
MAPS_DIR = Path(os.environ.get("SB3_MAPF_MAPS_DIR", Path(__file__).resolve().parent / "maps"))

#: Built-in map names, in curriculum order; ``unknown`` is for generalisation tests only.
BUILTIN_MAPS: tuple[str, ...] = ("env1", "env2", "env3", "env4", "env5", "unknown")

#: Directory of the shipped MovingAI benchmark files (``.map`` and ``.scen``, see docs/MAPS.md);
#: under :data:`MAPS_DIR`, so ``SB3_MAPF_MAPS_DIR`` moves it too.
MOVINGAI_DIR = MAPS_DIR / "movingai"

#: The shipped MovingAI benchmark maps (file stems in :data:`MOVINGAI_DIR`), for evaluation.
MOVINGAI_MAPS: tuple[str, ...] = (
    "empty-32-32",
    "random-32-32-10",
    "random-32-32-20",
    "random-64-64-10",
    "Berlin_1_256",
)


class MapFormatError(ValueError):
    """A map file or string does not follow the MovingAI ``.map`` format."""


#: Bytes of a ``.map`` or ``.scen`` file: a map of :data:`MAX_MAP_CELLS` cells is that many bytes plus
#: its line ends; a scenario of 100 000 agents is about 5 MB.
MAX_TEXT_FILE_BYTES = MAX_MAP_CELLS + 2**22


def check_map_size(width: int, height: int, source: str) -> None:
    """Refuse a map of more than :data:`MAX_MAP_CELLS` cells from its declared size, before anything is
    built for it (the memory check of the world, :mod:`sb3_mapf.envs.memory_budget`, comes later and
    needs the map).

    :raises MapFormatError: naming ``source``, the size and the limit
    """
    if width * height > MAX_MAP_CELLS:
        raise MapFormatError(
            f"{source}: {width} x {height} = {width * height} cells, more than the {MAX_MAP_CELLS} "
            "a map may have"
        )


@njit(cache=True)
def _label_components(blocked: np.ndarray, labels: np.ndarray, queue: np.ndarray) -> int:
    """4-connected BFS labelling of the free cells into ``labels`` (pre-filled with -1); returns the count.

    ``queue`` is scratch space of ``H * W`` flat indices. Compiled: the pure-Python BFS took 102 s
    on a 5000x5000 map.
    """
    h, w = blocked.shape
    current = 0
    for first in range(h * w):
        r0 = first // w
        c0 = first - r0 * w
        if blocked[r0, c0] or labels[r0, c0] >= 0:
            continue
        labels[r0, c0] = current
        queue[0] = first
        head = 0
        tail = 1
        while head < tail:
            flat = queue[head]
            head += 1
            r = flat // w
            c = flat - r * w
            # the four neighbours (4-connected: see GridMap.components)
            if r + 1 < h and not blocked[r + 1, c] and labels[r + 1, c] < 0:
                labels[r + 1, c] = current
                queue[tail] = flat + w
                tail += 1
            if r > 0 and not blocked[r - 1, c] and labels[r - 1, c] < 0:
                labels[r - 1, c] = current
                queue[tail] = flat - w
                tail += 1
            if c + 1 < w and not blocked[r, c + 1] and labels[r, c + 1] < 0:
                labels[r, c + 1] = current
                queue[tail] = flat + 1
                tail += 1
            if c > 0 and not blocked[r, c - 1] and labels[r, c - 1] < 0:
                labels[r, c - 1] = current
                queue[tail] = flat - 1
                tail += 1
        current += 1
    return current


@dataclass(frozen=True, eq=False)
class GridMap:
    """An occupancy grid.

    :param blocked: boolean array ``(height, width)``, ``blocked[row, col]``, row 0 at the bottom
    :param name: a label (file stem for loaded maps)
    """

    blocked: np.ndarray
    name: str = "map"
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        blocked = np.asarray(self.blocked)
        if blocked.ndim != 2 or blocked.shape[0] < 1 or blocked.shape[1] < 1:
            raise ValueError(f"GridMap.blocked must be a non-empty 2-D array, got shape {blocked.shape}")
        blocked = np.ascontiguousarray(blocked, dtype=bool)
        blocked.setflags(write=False)
        object.__setattr__(self, "blocked", blocked)

    @property
    def height(self) -> int:
        return int(self.blocked.shape[0])

    @property
    def width(self) -> int:
        return int(self.blocked.shape[1])

    def derived(self, name: str, build: Callable[[GridMap], Any]) -> Any:
        """A table computed once from the grid (``build(self)``), kept with the map, read-only.

        :param name: the table's cache key
        :param build: computes it; an array result is made read-only, as every map table is
        """
        value = self._cache.get(name)
        if value is None:
            value = build(self)
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            self._cache[name] = value
        return value

    @property
    def key(self) -> str:
        """Content hash: two maps with the same cells share cached distance fields."""
        if "key" not in self._cache:
            digest = hashlib.sha1(self.blocked.tobytes() + bytes(str(self.blocked.shape), "ascii"))
            self._cache["key"] = digest.hexdigest()
        return self._cache["key"]

    @property
    def free_cells(self) -> np.ndarray:
        """``(K, 2)`` int array of free ``(col, row)`` cells."""
        rows, cols = np.nonzero(~self.blocked)
        return np.stack([cols, rows], axis=1)

    def is_free(self, col: int, row: int) -> bool:
        return 0 <= col < self.width and 0 <= row < self.height and not self.blocked[row, col]

    def padded(self, pad: int) -> np.ndarray:
        """The grid with ``pad`` blocked cells around it (outside the map counts as a wall)."""
        cache_key = ("padded", pad)
        if cache_key not in self._cache:
            out = np.ones((self.height + 2 * pad, self.width + 2 * pad), dtype=bool)
            out[pad : pad + self.height, pad : pad + self.width] = self.blocked
            out.setflags(write=False)
            self._cache[cache_key] = out
        return self._cache[cache_key]

    def components(self) -> np.ndarray:
        """Label of the 4-connected free component of each cell (-1 for blocked).

        The env moves 8-connected without corner cutting (a diagonal needs both orthogonal
        neighbours free), and such a move joins two cells that are already 4-connected through
        either orthogonal neighbour, so the env's reachability is exactly 4-connectivity. (An
        8-connected labelling would wrongly join cells that touch only at a corner.) Labels are
        numbered in row-major order of each component's first cell.
        """
        if "components" not in self._cache:
            labels = np.full(self.blocked.shape, -1, dtype=np.int32)
            # int32 flat indices halve the scratch memory of big maps
            n_cells = self.blocked.size
            queue = np.empty(n_cells, dtype=np.int32 if n_cells < 2**31 else np.int64)
            _label_components(self.blocked, labels, queue)
            labels.setflags(write=False)
            self._cache["components"] = labels
        return self._cache["components"]

    def to_movingai(self) -> str:
        """The map as MovingAI ``.map`` text (``.`` free, ``@`` blocked)."""
        grid = np.full((self.height, self.width + 1), ord("\n"), dtype=np.uint8)
        grid[:, :-1] = np.where(self.blocked[::-1], ord("@"), ord("."))  # the file's first line is the top
        header = f"type octile\nheight {self.height}\nwidth {self.width}\nmap\n"
        return header + grid.tobytes().decode("ascii")

    def __repr__(self) -> str:
        return f"GridMap(name={self.name!r}, width={self.width}, height={self.height})"


def parse_map(text: str, source: str = "<string>", name: str | None = None) -> GridMap:
    """Parse MovingAI ``.map`` text.

    :param text: the file content
    :param source: file name used in error messages
    :param name: map name (defaults to the stem of ``source``)
    :raises MapFormatError: naming ``source`` and the 1-based line of the problem
    """
    # Windows editors save UTF-8 with a byte-order mark; it is not part of the "type" header line.
    text = text.removeprefix("\ufeff")
    lines = text.splitlines()
    if not text.strip():
        raise MapFormatError(f"{source}: the map file is empty")
    header: dict[str, str] = {}
    line_no = 0
    while line_no < len(lines):
        raw = lines[line_no].strip()
        line_no += 1
        if not raw:
            continue
        if raw.lower() == "map":
            break
        parts = raw.split()
        if len(parts) != 2 or parts[0].lower() not in ("type", "height", "width"):
            raise MapFormatError(
                f"{source}, line {line_no}: not a MovingAI map header line (expected 'type <t>', "
                "'height <h>', 'width <w>' or 'map')"
            )
        header[parts[0].lower()] = parts[1]
    else:
        raise MapFormatError(f"{source}, line {line_no}: missing the 'map' line that starts the grid")
    dims = {}
    for key in ("height", "width"):
        if key not in header:
            raise MapFormatError(f"{source}: header has no '{key}' line")
        try:
            dims[key] = int(header[key])
        except ValueError:
            raise MapFormatError(
                f"{source}: '{key}' must be a positive integer, got {quote(header[key])}"
            ) from None
        if dims[key] < 1:
            raise MapFormatError(f"{source}: '{key}' must be a positive integer, got {dims[key]}")
    height, width = dims["height"], dims["width"]
    check_map_size(width, height, source)
    grid_lines = lines[line_no : line_no + height]
    if len(grid_lines) < height:
        raise MapFormatError(
            f"{source}, line {line_no + len(grid_lines) + 1}: expected {height} grid rows, "
            f"file has {len(grid_lines)}"
        )
    for extra_no, extra in enumerate(lines[line_no + height :], start=line_no + height + 1):
        if extra.strip():
            raise MapFormatError(
                f"{source}, line {extra_no}: text after the {height} grid rows: {quote(extra)}"
            )
    rows = [row_text.rstrip("\r\n") for row_text in grid_lines]
    for i, row_text in enumerate(rows):
        if len(row_text) != width:
            raise MapFormatError(
                f"{source}, line {line_no + i + 1}: grid row has {len(row_text)} characters, width is {width}"
            )
    # One table lookup for the whole grid (a 5000x5000 file is 25 M characters); non-ASCII text
    # changes the byte count and falls through to the character-by-character error below.
    raw = "".join(rows).encode("utf-8", errors="replace")
    codes = np.frombuffer(raw, dtype=np.uint8)
    kind = _CELL_KIND[codes] if len(codes) == height * width else np.full(1, -1, dtype=np.int8)
    if (kind < 0).any():
        for i, row_text in enumerate(rows):
            for j, ch in enumerate(row_text):
                if ch not in FREE_CHARS and ch not in BLOCKED_CHARS:
                    raise MapFormatError(
                        f"{source}, line {line_no + i + 1}, column {j + 1}: unknown cell character {ch!r} "
                        f"(free: {''.join(sorted(FREE_CHARS))}, blocked: {''.join(sorted(BLOCKED_CHARS))})"
                    )
    blocked = kind.reshape(height, width)[::-1] == 1  # the file's last line is row 0
    if not (~blocked).any():
        raise MapFormatError(f"{source}: the map has no free cell")
    return GridMap(blocked, name=name if name is not None else Path(source).stem)


def load_map(path: str | os.PathLike) -> GridMap:
    """Read a MovingAI ``.map`` file."""
    path = Path(path)
    return parse_map(read_text(path, "map", MapFormatError), source=str(path), name=path.stem)


def read_text(path: Path, kind: str, error: type[ValueError]) -> str:
    """The text of a benchmark file (``.map``, ``.scen``), with errors that name it.

    :param kind: what the file is, for the message (``"map"``, ``"scenario"``)
    :param error: the format error raised for a file that is not UTF-8 text
    :raises FileNotFoundError: the file cannot be read
    """
    try:
        size = path.stat().st_size
        if size > MAX_TEXT_FILE_BYTES:
            raise error(f"{path}: {size} bytes, more than the {MAX_TEXT_FILE_BYTES} a {kind} file may have")
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a text file (byte {exc.start} is not UTF-8)") from None
    except OSError as exc:
        raise FileNotFoundError(f"cannot read {kind} file {str(path)!r}: {exc.strerror}") from exc


def save_map(grid_map: GridMap, path: str | os.PathLike) -> None:
    """Write ``grid_map`` as a MovingAI ``.map`` file."""
    Path(path).write_text(grid_map.to_movingai())


_NAMED_CACHE: dict[str, GridMap] = {}


def get_map(map_name: str | os.PathLike | GridMap) -> GridMap:
    """Resolve a map name, a path to a ``.map`` file, or a :class:`GridMap`.

    Names, tried in this order: a built-in map (:data:`BUILTIN_MAPS`), a shipped MovingAI map
    (:data:`MOVINGAI_MAPS`, with or without ``.map``), a generated map
    ``<family>-<width>-<height>-<param>-s<seed>`` (:func:`generated_map`); anything else is read as
    a file path. Named maps are cached, so every env of a process shares one :class:`GridMap`.

    :raises ValueError: for a name that is none of these and not an existing file
    """
    if isinstance(map_name, GridMap):
        return map_name
    if not isinstance(map_name, (str, os.PathLike)):
        raise TypeError(
            f"map_name must be a built-in name {list(BUILTIN_MAPS)}, a path to a .map file or a GridMap, "
            f"got {type(map_name).__name__}"
        )
    if isinstance(map_name, str):
        if map_name in _NAMED_CACHE:
            return _NAMED_CACHE[map_name]
        named = _named_map(map_name)
        if named is not None:
            _NAMED_CACHE[map_name] = named
            return named
    path = Path(map_name)
    if path.is_file():
        return load_map(path)
    raise ValueError(
        f"unknown map {str(map_name)!r}: not a built-in map (built-ins: {', '.join(BUILTIN_MAPS)}), "
        f"not a shipped MovingAI map ({', '.join(MOVINGAI_MAPS)}), not a generated map name "
        f"'<family>-<width>-<height>-<param>-s<seed>' such as 'room-32-32-4-s0' (families: "
        f"{', '.join(MAP_FAMILIES)}) and not an existing .map file"
    )


def _named_map(name: str) -> GridMap | None:
    """The built-in, shipped or generated map called ``name``, or ``None`` if no such name."""
    if name in BUILTIN_MAPS:
        return load_map(MAPS_DIR / f"{name}.map")
    stem = name.removesuffix(".map")
    if stem in MOVINGAI_MAPS and not Path(name).is_file():
        return load_map(MOVINGAI_DIR / f"{stem}.map")
    if _GENERATED_NAME.match(name):
        return generated_map(name)
    return None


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
