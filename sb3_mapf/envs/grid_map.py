"""The occupancy grid and the MovingAI ``.map`` format: :class:`GridMap`, parsing, reading and writing.

A :class:`GridMap` stores ``blocked[row, col]`` with **row 0 at the bottom** (y up), so
cell ``(col, row)`` spans ``[col, col + 1) x [row, row + 1)`` in world coordinates. A
MovingAI file lists its rows from the top, so the *last* line of the file is row 0. Names of maps
(built-in, shipped, generated) are resolved by :mod:`sb3_mapf.envs.maps`.
"""

from __future__ import annotations

import hashlib
import os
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
