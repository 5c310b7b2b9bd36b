"""Occupancy-grid maps: the MovingAI ``.map`` format, the built-in maps and a random generator.

A :class:`GridMap` stores ``blocked[row, col]`` with **row 0 at the bottom** (y up), so
cell ``(col, row)`` spans ``[col, col + 1) x [row, row + 1)`` in world coordinates. A
MovingAI file lists its rows from the top, so the *last* line of the file is row 0.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sb3_mapf.envs._kernels import label_components

#: Characters of the MovingAI format. ``.``/``G``/``S`` are passable; ``@``/``O``/``T``/``W``
#: are blocked (``W`` water is only passable from water, which a 2-D robot cannot use).
FREE_CHARS = frozenset(".GS")
BLOCKED_CHARS = frozenset("@OTW")

#: Directory of the shipped maps: package data (``sb3_mapf/envs/maps``, also reachable as
#: ``configs/maps`` in a checkout), so a plain ``pip install`` finds them; override with the
#: environment variable ``SB3_MAPF_MAPS_DIR``.
MAPS_DIR = Path(os.environ.get("SB3_MAPF_MAPS_DIR", Path(__file__).resolve().parent / "maps"))

#: Built-in map names, in curriculum order; ``unknown`` is for generalisation tests only.
BUILTIN_MAPS: tuple[str, ...] = ("env1", "env2", "env3", "env4", "env5", "unknown")


class MapFormatError(ValueError):
    """A map file or string does not follow the MovingAI ``.map`` format."""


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

        With no corner cutting, 8-connected moves join exactly the 4-connected cells.
        """
        if "components" not in self._cache:
            labels = np.full(self.blocked.shape, -1, dtype=np.int32)
            label_components(self.blocked, labels)
            labels.setflags(write=False)
            self._cache["components"] = labels
        return self._cache["components"]

    def to_movingai(self) -> str:
        """The map as MovingAI ``.map`` text (``.`` free, ``@`` blocked)."""
        lines = ["".join("@" if b else "." for b in row) for row in self.blocked[::-1]]
        return f"type octile\nheight {self.height}\nwidth {self.width}\nmap\n" + "\n".join(lines) + "\n"

    def __repr__(self) -> str:
        return f"GridMap(name={self.name!r}, width={self.width}, height={self.height})"


def parse_map(text: str, source: str = "<string>", name: str | None = None) -> GridMap:
    """Parse MovingAI ``.map`` text.

    :param text: the file content
    :param source: file name used in error messages
    :param name: map name (defaults to the stem of ``source``)
    :raises MapFormatError: naming ``source`` and the 1-based line of the problem
    """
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
                f"{source}, line {line_no}: expected a header line 'type <t>', 'height <h>', "
                f"'width <w>' or 'map', got {raw!r}"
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
                f"{source}: '{key}' must be a positive integer, got {header[key]!r}"
            ) from None
        if dims[key] < 1:
            raise MapFormatError(f"{source}: '{key}' must be a positive integer, got {dims[key]}")
    height, width = dims["height"], dims["width"]
    grid_lines = lines[line_no : line_no + height]
    if len(grid_lines) < height:
        raise MapFormatError(
            f"{source}, line {line_no + len(grid_lines) + 1}: expected {height} grid rows, "
            f"file has {len(grid_lines)}"
        )
    for extra_no, extra in enumerate(lines[line_no + height :], start=line_no + height + 1):
        if extra.strip():
            raise MapFormatError(f"{source}, line {extra_no}: text after the {height} grid rows: {extra!r}")
    blocked = np.zeros((height, width), dtype=bool)
    for i, row_text in enumerate(grid_lines):
        row_text = row_text.rstrip("\r\n")
        file_line = line_no + i + 1
        if len(row_text) != width:
            raise MapFormatError(
                f"{source}, line {file_line}: grid row has {len(row_text)} characters, width is {width}"
            )
        for j, ch in enumerate(row_text):
            if ch in BLOCKED_CHARS:
                blocked[height - 1 - i, j] = True
            elif ch not in FREE_CHARS:
                raise MapFormatError(
                    f"{source}, line {file_line}, column {j + 1}: unknown cell character {ch!r} "
                    f"(free: {''.join(sorted(FREE_CHARS))}, blocked: {''.join(sorted(BLOCKED_CHARS))})"
                )
    if not (~blocked).any():
        raise MapFormatError(f"{source}: the map has no free cell")
    return GridMap(blocked, name=name if name is not None else Path(source).stem)


def load_map(path: str | os.PathLike) -> GridMap:
    """Read a MovingAI ``.map`` file."""
    path = Path(path)
    try:
        text = path.read_text()
    except UnicodeDecodeError as exc:
        raise MapFormatError(f"{path}: not a text file (byte {exc.start} is not UTF-8)") from None
    except OSError as exc:
        raise FileNotFoundError(f"cannot read map file {str(path)!r}: {exc.strerror}") from exc
    return parse_map(text, source=str(path), name=path.stem)


def save_map(grid_map: GridMap, path: str | os.PathLike) -> None:
    """Write ``grid_map`` as a MovingAI ``.map`` file."""
    Path(path).write_text(grid_map.to_movingai())


_BUILTIN_CACHE: dict[str, GridMap] = {}


def get_map(map_name: str | os.PathLike | GridMap) -> GridMap:
    """Resolve a built-in name, a path to a ``.map`` file, or a :class:`GridMap`.

    :raises ValueError: for a name that is neither built-in nor an existing file
    """
    if isinstance(map_name, GridMap):
        return map_name
    if not isinstance(map_name, (str, os.PathLike)):
        raise TypeError(
            f"map_name must be a built-in name {list(BUILTIN_MAPS)}, a path to a .map file or a GridMap, "
            f"got {type(map_name).__name__}"
        )
    if isinstance(map_name, str) and map_name in BUILTIN_MAPS:
        if map_name not in _BUILTIN_CACHE:
            _BUILTIN_CACHE[map_name] = load_map(MAPS_DIR / f"{map_name}.map")
        return _BUILTIN_CACHE[map_name]
    path = Path(map_name)
    if path.is_file():
        return load_map(path)
    raise ValueError(
        f"unknown map {str(map_name)!r}: not a built-in map (built-ins: {', '.join(BUILTIN_MAPS)}) "
        "and not an existing .map file"
    )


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
