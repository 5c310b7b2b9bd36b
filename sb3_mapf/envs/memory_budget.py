"""Will a map fit in memory? Checked from its size before anything is allocated for it.

The estimate adds the per-map tables (:data:`TABLE_BYTES_PER_CELL` per cell), one search
workspace, the fields of a team (each world keeps a copy of its agents' fields) and the field
cache's bound; the limit is the memory available to this process now (``MemAvailable`` of
``/proc/meminfo``, lowered by a cgroup v2 limit when one applies; ``os.sysconf`` elsewhere).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

#: Bytes per cell of the per-map tables (``MapTables`` and what it caches on the map): padded
#: grids 2 (a little more on small maps), allowed moves 9, move mask 2, cell index 4, ray runs 8,
#: components 4, rounded up.
TABLE_BYTES_PER_CELL = 32
#: Bytes per cell of one distance-field search while it runs (distance, two move counts, done flag).
SEARCH_BYTES_PER_CELL = 25


class MapTooLargeError(MemoryError):
    """The map's tables and fields would not fit in the memory available to the process."""


def available_bytes() -> int:
    """Memory this process can still allocate, in bytes (best effort, never negative)."""
    avail = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
                break
    except OSError:
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return 2**62  # no way to tell: do not refuse
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
            avail = min(avail, int(limit) - used)
    except (OSError, ValueError):
        pass
    return max(int(avail), 0)


def check_fits(need_bytes: int, what: str, hint: str) -> None:
    """Refuse to allocate ``need_bytes`` for ``what`` when they exceed :func:`available_bytes`.

    :param hint: what the user can change, for the message
    :raises ValueError: naming ``what``, the bytes needed and available, and ``hint``
    """
    free = available_bytes()
    if need_bytes > free:
        raise ValueError(f"{what} needs {need_bytes} bytes when full, more than the {free} available: {hint}")


def field_bytes_per_cell(free_cells: int) -> int:
    """Bytes per free cell of one field: two ``uint16`` counts, or ``uint32`` on maps of more than
    65 535 free cells (an upper bound: such a map may still get ``uint16``)."""
    return 4 if free_cells <= np.iinfo(np.uint16).max else 8


def map_bytes_estimate(height: int, width: int, free_cells: int, n_fields: int, cache_bytes: int) -> int:
    """Bytes a map of ``height x width`` cells needs for its tables, a search and ``n_fields`` fields
    (plus the cache bound, at most what those fields take again)."""
    cells = int(height) * int(width)
    fields = int(n_fields) * int(free_cells) * field_bytes_per_cell(free_cells)
    return cells * (TABLE_BYTES_PER_CELL + SEARCH_BYTES_PER_CELL) + fields + min(int(cache_bytes), fields)


def check_map_fits(
    name: str, height: int, width: int, free_cells: int, n_fields: int, cache_bytes: int
) -> None:
    """Raise :class:`MapTooLargeError` naming the map, its size, the estimate and the limit when the
    estimate exceeds :func:`available_bytes`."""
    need = map_bytes_estimate(height, width, free_cells, n_fields, cache_bytes)
    limit = available_bytes()
    if need > limit:
        raise MapTooLargeError(
            f"map {name!r} ({width}x{height} cells, {free_cells} free) with {n_fields} distance fields "
            f"needs about {need / 2**20:.0f} MiB "
            f"(tables {TABLE_BYTES_PER_CELL + SEARCH_BYTES_PER_CELL} B/cell, "
            f"fields {field_bytes_per_cell(free_cells)} B/free cell each), but only {limit / 2**20:.0f} MiB "
            "are available; use a smaller map or fewer agents"
        )
