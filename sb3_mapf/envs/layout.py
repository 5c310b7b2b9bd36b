"""Where each value of a ``mapf_v0`` observation lives: the one home of the observation layout.

An observation is the 36-value personal vector followed by three 9x9 lattice maps (the paper's 279
values), then the optional channels asked for with ``mapf_v0(obs_extras=...)`` (:data:`EXTRA_PARTS`,
none by default; :func:`obs_layout` gives the layout with them). Every part
is declared once below, in order, with its size, bounds and meaning; from that come the named
slices of :data:`OBS_LAYOUT` (``OBS_LAYOUT.expert`` is the guide's one-hot, ...), the bounds of
the env's observation space (:func:`observation_bounds`), the integer offsets the numba kernels
write to (``EXPERT``, ``NEIGHBOURS``, ... below; module-level ints are compile-time constants
there) and the table in :mod:`sb3_mapf.envs.observation` (:func:`personal_table`, checked by a
test). Change a part here and everything follows.

This module is a leaf: it imports nothing from the package but :mod:`~sb3_mapf.envs.actions`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sb3_mapf.envs.actions import ACTION_OFFSETS, N_ACTIONS

#: Half-width of the observation window (9 x 9 cells), cells.
WINDOW_RADIUS = 4
WINDOW_SIZE = 2 * WINDOW_RADIUS + 1
WINDOW_CELLS = WINDOW_SIZE * WINDOW_SIZE
#: Index in a 9x9 window map (row-major, the agent's cell at the centre) of the cell each action reaches.
REACHED_CELL: np.ndarray = (ACTION_OFFSETS[:, 1] + WINDOW_RADIUS) * WINDOW_SIZE + (
    ACTION_OFFSETS[:, 0] + WINDOW_RADIUS
)
#: "Visible" = centre within this many cells on both axes (the lattice window's outer edge).
NEIGHBOUR_RANGE = WINDOW_RADIUS + 0.5
#: Ray length cap (cells) of the personal observation.
RAY_CAP = 4.0
#: How an absent neighbour reads; a visible one cannot (its ``|dx| / NEIGHBOUR_RANGE < 1``).
ABSENT_NEIGHBOUR = (1.0, 1.0, 0.0, 0.0)
#: Nearest visible neighbours described in the personal vector.
N_NEIGHBOURS = 2
#: Values per neighbour: ``(dx, dy) / NEIGHBOUR_RANGE``, ``(dvx, dvy) / max_speed``.
NEIGHBOUR_STRIDE = 4


class Part(NamedTuple):
    """One named part of the personal vector.

    :param name: field name in :class:`ObsLayout`
    :param size: number of values
    :param low: lower bound, one number or one per value
    :param high: upper bound, one number or one per value
    :param content: what the values are (the observation table's text)
    """

    name: str
    size: int
    low: float | tuple[float, ...]
    high: float | tuple[float, ...]
    content: str


_NEIGHBOUR_LOW = (-1.0, -1.0, -2.0, -2.0)
_NEIGHBOUR_HIGH = (1.0, 1.0, 2.0, 2.0)

#: The personal vector, in order.
PERSONAL_PARTS: tuple[Part, ...] = (
    Part("position", 2, 0.0, 1.0, "position (x, y) / (map width, map height)"),
    Part("velocity", 2, -1.0, 1.0, "velocity = last step's actual displacement / max_speed"),
    Part("target_vector", 2, -1.0, 1.0, "vector to own target centre / map diagonal"),
    Part("target_distance", 1, 0.0, 1.0, "distance to own target centre / map diagonal"),
    Part(
        "expert",
        N_ACTIONS,
        0.0,
        1.0,
        f"the env's ``guide`` action (blind A* or yield), one-hot over the {N_ACTIONS} actions",
    ),
    # Winding maps make the path longer than the diagonal.
    Part(
        "path_to_go",
        1,
        0.0,
        math.inf,
        "expert path length to go (cells, from the agent's cell) / map diagonal",
    ),
    Part(
        "commanded_direction",
        2,
        -1.0,
        1.0,
        "last *commanded* direction (unit vector; differs from velocity when blocked)",
    ),
    Part("on_target", 1, 0.0, 1.0, "on-target flag (1.0 / 0.0)"),
    Part(
        "rays",
        8,
        0.0,
        1.0,
        f"free run along the moves E, NE, N, NW, W, SW, S, SE, capped at {RAY_CAP:g} cells, / {RAY_CAP:g}",
    ),
    Part(
        "neighbour_1",
        NEIGHBOUR_STRIDE,
        _NEIGHBOUR_LOW,
        _NEIGHBOUR_HIGH,
        f"nearest visible other agent: (dx, dy) / {NEIGHBOUR_RANGE:g}, (dvx, dvy) / max_speed",
    ),
    Part(
        "neighbour_2",
        NEIGHBOUR_STRIDE,
        _NEIGHBOUR_LOW,
        _NEIGHBOUR_HIGH,
        "second nearest visible other agent, same layout",
    ),
)

#: The lattice channels, in order (each ``WINDOW_SIZE x WINDOW_SIZE``, values in [0, 1]).
LATTICE_PARTS: tuple[Part, ...] = (
    Part("lattice_obstacles", WINDOW_CELLS, 0.0, 1.0, "obstacles (outside the map = 1)"),
    Part("lattice_agents", WINDOW_CELLS, 0.0, 1.0, "cells holding another agent's centre"),
    Part(
        "lattice_target",
        WINDOW_CELLS,
        0.0,
        1.0,
        "own target (1.0; projected onto the window border when outside) and the next cells of the "
        "expert path inside the window (0.5)",
    ),
)


#: Scale (cells) of the ``cost_to_go`` channel: a path-length difference of this much reads 1.
COST_TO_GO_SCALE = float(2 * WINDOW_RADIUS)

#: Optional 9x9 channels, appended after the lattice in this order when asked for (never by default).
#: Not part of ``lattice``: ``cost_to_go`` takes any value in [-1, 1], not multiples of 0.5.
EXTRA_PARTS: tuple[Part, ...] = (
    Part(
        "cost_to_go",
        WINDOW_CELLS,
        -1.0,
        1.0,
        "own distance field at each window cell minus at the agent's cell, / "
        f"{COST_TO_GO_SCALE:g} cells, clipped to [-1, 1]; blocked, unreachable or outside the map: 1",
    ),
    Part(
        "neighbour_motion",
        WINDOW_CELLS,
        0.0,
        1.0,
        "cells that held the centre of another agent in view one step before (its position minus "
        "its last displacement)",
    ),
)
#: Names allowed in ``obs_extras``.
OBS_EXTRAS: tuple[str, ...] = tuple(p.name for p in EXTRA_PARTS)


def _offsets(parts: tuple[Part, ...], start: int) -> dict[str, slice]:
    out = {}
    for part in parts:
        out[part.name] = slice(start, start + part.size)
        start += part.size
    return out


_PERSONAL = _offsets(PERSONAL_PARTS, 0)
PERSONAL_SIZE = sum(p.size for p in PERSONAL_PARTS)
LATTICE_CHANNELS = len(LATTICE_PARTS)
_LATTICE = _offsets(LATTICE_PARTS, PERSONAL_SIZE)
OBS_SIZE = PERSONAL_SIZE + LATTICE_CHANNELS * WINDOW_CELLS

# Integer offsets for the numba kernels (first index of each part).
POSITION = _PERSONAL["position"].start
VELOCITY = _PERSONAL["velocity"].start
TARGET_VECTOR = _PERSONAL["target_vector"].start
TARGET_DISTANCE = _PERSONAL["target_distance"].start
EXPERT = _PERSONAL["expert"].start
PATH_TO_GO = _PERSONAL["path_to_go"].start
COMMANDED_DIRECTION = _PERSONAL["commanded_direction"].start
ON_TARGET = _PERSONAL["on_target"].start
RAYS = _PERSONAL["rays"].start
NEIGHBOURS = _PERSONAL["neighbour_1"].start
LATTICE_OBSTACLES = _LATTICE["lattice_obstacles"].start
LATTICE_AGENTS = _LATTICE["lattice_agents"].start
LATTICE_TARGET = _LATTICE["lattice_target"].start


class ObsLayout(NamedTuple):
    """Named slices of an observation (``obs[OBS_LAYOUT.expert]`` is the guide's one-hot).

    :param personal: the personal vector
    :param position: see :data:`PERSONAL_PARTS` for each part's content and bounds
    :param velocity:
    :param target_vector:
    :param target_distance:
    :param expert: the guide's action, one-hot over the actions
    :param path_to_go:
    :param commanded_direction:
    :param on_target:
    :param rays:
    :param neighbour_1:
    :param neighbour_2:
    :param neighbours: both neighbour slots
    :param lattice: the three lattice maps
    :param lattice_obstacles: see :data:`LATTICE_PARTS`
    :param lattice_agents:
    :param lattice_target:
    :param lattice_shape: ``(channels, rows, cols)`` for ``obs[lattice].reshape(lattice_shape)``
    :param extras: all optional channels (:data:`EXTRA_PARTS`), ``None`` when there are none
    :param cost_to_go: the ``cost_to_go`` channel (9 x 9, same cell order as the lattice), or ``None``
    :param neighbour_motion: the ``neighbour_motion`` channel, or ``None``
    :param size: values per observation
    """

    personal: slice
    position: slice
    velocity: slice
    target_vector: slice
    target_distance: slice
    expert: slice
    path_to_go: slice
    commanded_direction: slice
    on_target: slice
    rays: slice
    neighbour_1: slice
    neighbour_2: slice
    neighbours: slice
    lattice: slice
    lattice_obstacles: slice
    lattice_agents: slice
    lattice_target: slice
    lattice_shape: tuple[int, int, int]
    extras: slice | None = None
    cost_to_go: slice | None = None
    neighbour_motion: slice | None = None
    size: int = OBS_SIZE


OBS_LAYOUT = ObsLayout(
    personal=slice(0, PERSONAL_SIZE),
    **_PERSONAL,
    neighbours=slice(NEIGHBOURS, NEIGHBOURS + N_NEIGHBOURS * NEIGHBOUR_STRIDE),
    lattice=slice(PERSONAL_SIZE, OBS_SIZE),
    **_LATTICE,
    lattice_shape=(LATTICE_CHANNELS, WINDOW_SIZE, WINDOW_SIZE),
)


def check_extras(extras: object) -> tuple[str, ...]:
    """The optional channels named in ``extras``, in :data:`EXTRA_PARTS` order.

    :param extras: a sequence of names from :data:`OBS_EXTRAS` (``()`` or ``None``: none)
    :raises ValueError: naming the bad value and the allowed names
    """
    if extras is None:
        return ()
    if isinstance(extras, str) or not all(isinstance(e, str) for e in _iter(extras)):
        raise ValueError(f"obs_extras must be a list of names from {list(OBS_EXTRAS)}, got {extras!r}")
    names = list(extras)
    unknown = [e for e in names if e not in OBS_EXTRAS]
    if unknown or len(set(names)) != len(names):
        what = f"unknown {unknown}" if unknown else "a name twice"
        raise ValueError(f"obs_extras {names!r} has {what}; allowed: {list(OBS_EXTRAS)}")
    return tuple(e for e in OBS_EXTRAS if e in names)


def _iter(value: object) -> list:
    try:
        return list(value)  # type: ignore[call-overload]
    except TypeError:
        return [None]  # not a sequence: fails the name check


def obs_layout(extras: object = ()) -> ObsLayout:
    """The layout with the optional channels ``extras`` after the lattice (:data:`OBS_LAYOUT` for none).

    :param extras: names from :data:`OBS_EXTRAS` (see :func:`check_extras`)
    """
    names = check_extras(extras)
    if not names:
        return OBS_LAYOUT
    parts = [p for p in EXTRA_PARTS if p.name in names]
    slices = _offsets(tuple(parts), OBS_SIZE)
    size = OBS_SIZE + sum(p.size for p in parts)
    return OBS_LAYOUT._replace(extras=slice(OBS_SIZE, size), size=size, **slices)


def observation_bounds(extras: object = ()) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float32 bounds of an observation with the optional channels ``extras``, by part."""
    layout = obs_layout(extras)
    low = np.empty(layout.size, dtype=np.float32)
    high = np.empty(layout.size, dtype=np.float32)
    for part in PERSONAL_PARTS + LATTICE_PARTS + EXTRA_PARTS:
        where = getattr(layout, part.name)
        if where is not None:
            low[where] = part.low
            high[where] = part.high
    return low, high


def extras_table() -> str:
    """The optional channels as a reStructuredText table (name, content)."""
    rows = [(p.name, p.content) for p in EXTRA_PARTS]
    widths = [max(len(row[k]) for row in (*rows, ("extra", "content"))) for k in range(2)]
    rule = " ".join("=" * w for w in widths)

    def line(cells: tuple[str, str]) -> str:
        return " ".join(f"{c:<{w}}" for c, w in zip(cells, widths, strict=True)).rstrip()

    return "\n".join([rule, line(("extra", "content")), rule, *map(line, rows), rule])


def personal_table() -> str:
    """The personal vector as a reStructuredText table (the one in :mod:`sb3_mapf.envs.observation`)."""
    rows = []
    for part in PERSONAL_PARTS:
        where = getattr(OBS_LAYOUT, part.name)
        index = str(where.start) if part.size == 1 else f"{where.start}-{where.stop - 1}"
        rows.append((index, part.name, part.content))
    widths = [max(len(row[k]) for row in (*rows, ("index", "part", "content"))) for k in range(3)]
    rule = " ".join("=" * w for w in widths)

    def line(cells: tuple[str, str, str]) -> str:
        return " ".join(f"{c:<{w}}" for c, w in zip(cells, widths, strict=True)).rstrip()

    return "\n".join([rule, line(("index", "part", "content")), rule, *map(line, rows), rule])
