"""Constants the env's numba kernels share, and the guard that keeps their on-disk cache honest.

Every kernel module (``physics/kernels.py``, ``field_kernels.py``, ``guides/*_kernels.py``,
``observation/kernels.py``, ``observation/extras.py``, ``rewards/kernels.py``) imports its shared
constants from here and from :mod:`~sb3_mapf.envs.layout`; this module imports only those two leaves,
so the kernel modules never import each other in a cycle.

numba bakes module globals into the compiled code, and its on-disk cache (``cache=True``) is keyed
on the kernel's own file alone: after an edit of this module, of the layout or of a kernel another
kernel calls, the cache would serve code built from the old one. :data:`KERNEL_STAMP` is a digest
of every file the kernels are compiled from; each kernel module returns it from a compiled function
(:func:`drop_stale_cache`) and, when the cached value differs, drops its cache and compiles afresh.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from numba.core.dispatcher import Dispatcher

from sb3_mapf.envs.actions import ACTION_OFFSETS
from sb3_mapf.envs.layout import NEIGHBOUR_RANGE

#: Geometric tolerance (cells): touching is not overlapping.
EPS = 1e-9
SQRT2 = math.sqrt(2.0)
#: Ties of path lengths within this many cells go to the lowest action.
TIE_TOL = 1e-9
#: Expert path cells shown in the lattice (and per start cell in a field's path table).
PATH_HORIZON = 16
#: Overlapping discs (``2 r < 1``) have centres in the same or adjacent cells.
CONTACT_CELLS = 1
#: Other agents' centres within ``NEIGHBOUR_RANGE`` on both axes lie within this many cells.
VISIBLE_CELLS = int(math.floor(NEIGHBOUR_RANGE)) + 1
#: The actions' grid offsets (a global array is a compile-time constant to numba).
OFFSETS = ACTION_OFFSETS

_HERE = Path(__file__).resolve().parent
#: The files the kernels are compiled from (relative to this package).
KERNEL_SOURCES = (
    "actions.py",
    "layout.py",
    "constants.py",
    "physics/kernels.py",
    "physics/drive_kernels.py",
    "physics/mpe_kernels.py",
    "field_kernels.py",
    "guides/astar_kernels.py",
    "guides/yield_kernels.py",
    "guides/local_astar_kernels.py",
    "guides/pibt_kernels.py",
    "guides/pibt_grid_kernels.py",
    "observation/kernels.py",
    "observation/extras.py",
    "rewards/kernels.py",
)


def _stamp() -> int:
    digest = hashlib.blake2b(digest_size=7)  # 56 bits: a positive int64 for numba
    for name in KERNEL_SOURCES:
        path = _HERE / name
        digest.update(name.encode())
        digest.update(path.read_bytes() if path.exists() else b"")
    return int.from_bytes(digest.digest(), "little")


#: Digest of :data:`KERNEL_SOURCES` (what a kernel compiled from the current sources returns).
KERNEL_STAMP = _stamp()


def drop_stale_cache(namespace: dict[str, Any], compiled_stamp: Callable[[], int]) -> None:
    """Recompile the kernels of the module ``namespace`` (its ``globals()``) when ``compiled_stamp()``,
    a kernel of that module that returns :data:`KERNEL_STAMP`, was loaded from a cache built from other
    sources.

    :param namespace: the kernel module's globals
    :param compiled_stamp: its compiled ``return KERNEL_STAMP``
    """
    if compiled_stamp() == KERNEL_STAMP:
        return
    module = namespace["__name__"]
    for kernel in list(namespace.values()):
        if isinstance(kernel, Dispatcher) and kernel.py_func.__module__ == module:
            kernel.recompile()  # drops the on-disk cache and recompiles what this process loaded
