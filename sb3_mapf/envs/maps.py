"""Maps by name: the built-in maps, the shipped MovingAI benchmark maps and generated names.

Names :func:`get_map` understands (see docs/MAPS.md):

- the built-in maps ``env1`` ... ``env5``, ``unknown`` (:data:`BUILTIN_MAPS`);
- the shipped MovingAI benchmark maps, e.g. ``random-32-32-10`` (:data:`MOVINGAI_MAPS`);
- generated maps ``<family>-<width>-<height>-<param>-s<seed>`` (:data:`MAP_FAMILIES`), e.g.
  ``room-32-32-4-s7``: the same name always gives the same map.

The grid and its file format live in :mod:`sb3_mapf.envs.grid_map`, the generators in
:mod:`sb3_mapf.envs.map_generators`; their public names are importable from here too.
"""

from __future__ import annotations

import os
from pathlib import Path

from sb3_mapf.envs.grid_map import (
    BLOCKED_CHARS,
    FREE_CHARS,
    MAX_TEXT_FILE_BYTES,
    GridMap,
    MapFormatError,
    check_map_size,
    load_map,
    parse_map,
    read_text,
    save_map,
)
from sb3_mapf.envs.map_generators import (
    _GENERATED_NAME,
    MAP_FAMILIES,
    generated_map,
    maze_map,
    random_map,
    room_map,
    warehouse_map,
)

__all__ = [
    "BLOCKED_CHARS",
    "BUILTIN_MAPS",
    "FREE_CHARS",
    "MAP_FAMILIES",
    "MAPS_DIR",
    "MAX_TEXT_FILE_BYTES",
    "MOVINGAI_DIR",
    "MOVINGAI_MAPS",
    "GridMap",
    "MapFormatError",
    "check_map_size",
    "generated_map",
    "get_map",
    "load_map",
    "maze_map",
    "parse_map",
    "random_map",
    "read_text",
    "room_map",
    "save_map",
    "warehouse_map",
]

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
