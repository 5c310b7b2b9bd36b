"""Compiled loops of the ``astar`` guide (numba): the expert's action per agent, and the continuous
potential both guides rank moves by. The semantics are in :mod:`sb3_mapf.envs.guides.astar`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sb3_mapf.envs.constants import KERNEL_STAMP, drop_stale_cache
from sb3_mapf.envs.field_kernels import neighbour_distance, stored_move
from sb3_mapf.envs.physics.kernels import resolve_walls_one


@njit(cache=True)
def potential_one(i, x, y, fields, cell_index, move_mask, offsets):
    """``min_n |p - centre(n)| + distance(n)`` over the cell of ``p`` and its allowed neighbours."""
    c = int(math.floor(x))
    rw = int(math.floor(y))
    phi = np.inf
    field = fields[i]
    for k in range(9):
        nd = neighbour_distance(field, cell_index, move_mask, rw, c, k)
        if nd < np.inf:
            v = math.hypot(x - (c + 0.5 + offsets[k, 0]), y - (rw + 0.5 + offsets[k, 1])) + nd
            if v < phi:
                phi = v
    return phi


@njit(cache=True)
def expert_actions(
    pos, target_cells, on_target, fields, cell_index, move_mask, offsets, moves, padded, pad, r, out
):
    """Expert action per agent (see :func:`sb3_mapf.envs.guides.astar.expert_actions` for the rule)."""
    n = pos.shape[0]
    for i in range(n):
        if on_target[i]:
            out[i] = 0
            continue
        x, y = pos[i, 0], pos[i, 1]
        c = int(math.floor(x))
        rw = int(math.floor(y))
        a = stored_move(fields[i], cell_index, rw, c)
        _, _, hit = resolve_walls_one(x, y, moves[a, 0], moves[a, 1], padded, pad, r)
        if hit or (c == target_cells[i, 0] and rw == target_cells[i, 1]):
            # Prefer moves no wall shortens; a wall-sliding move only if nothing else makes progress.
            best = np.inf
            best_a = 0
            best_hit = np.inf
            best_hit_a = 0
            phi_here = np.inf
            for b in range(9):
                x1, y1, hit_b = resolve_walls_one(x, y, moves[b, 0], moves[b, 1], padded, pad, r)
                phi = potential_one(i, x1, y1, fields, cell_index, move_mask, offsets)
                if b == 0:
                    phi_here = phi
                if hit_b:
                    if phi < best_hit - 1e-12:
                        best_hit = phi
                        best_hit_a = b
                elif phi < best - 1e-12:
                    best = phi
                    best_a = b
            if best < phi_here - 1e-12 or best_hit >= phi_here - 1e-12:
                a = best_a
            else:
                a = best_hit_a
        out[i] = a


@njit(cache=True)
def compiled_stamp():
    """The :data:`~sb3_mapf.envs.constants.KERNEL_STAMP` this module's kernels were compiled with."""
    return KERNEL_STAMP


drop_stale_cache(globals(), compiled_stamp)
