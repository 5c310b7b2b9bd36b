"""An independent validity check of grid plans (not the solver's own).

A plan is an int array ``(T + 1, N, 2)`` of ``(col, row)`` cells: ``plan[t, i]`` is where agent
``i`` is at grid step ``t`` (the env's frame, row 0 at the bottom). It is valid when every cell is
free and on the map, every transition is a wait or a move to one of the four neighbours, no two
agents share a cell at any time (vertex conflict) and no two agents trade cells between ``t`` and
``t + 1`` (swap, or edge, conflict). These are exactly the conditions the tracking proof of
:mod:`sb3_mapf.planners.tracking` needs.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plan_conflicts"]


def plan_conflicts(plan: np.ndarray, blocked: np.ndarray, limit: int = 10) -> list[str]:
    """Describe what makes ``plan`` invalid on the grid ``blocked`` (empty list: valid).

    :param plan: ``(T + 1, N, 2)`` int ``(col, row)`` cells
    :param blocked: ``(H, W)`` bool, ``blocked[row, col]``
    :param limit: report at most this many problems
    :return: one line per problem (obstacle/off-map cell, jump, vertex or swap conflict)
    """
    plan = np.asarray(plan)

    def at(t: int, i: int) -> tuple[int, int]:
        return tuple(int(v) for v in plan[t, i])

    if plan.ndim != 3 or plan.shape[2] != 2:
        raise ValueError(f"plan must have shape (T + 1, N, 2), got {plan.shape}")
    h, w = blocked.shape
    problems: list[str] = []
    col, row = plan[..., 0], plan[..., 1]
    off = (col < 0) | (col >= w) | (row < 0) | (row >= h)
    for t, i in zip(*np.nonzero(off), strict=True):
        problems.append(f"t={t}: agent {i} at {at(t, i)} is off the {w}x{h} map")
    on_map = ~off
    in_wall = np.zeros_like(off)
    in_wall[on_map] = blocked[row[on_map], col[on_map]]
    for t, i in zip(*np.nonzero(in_wall), strict=True):
        problems.append(f"t={t}: agent {i} at {at(t, i)} is on a blocked cell")
    step = np.abs(np.diff(plan, axis=0)).sum(axis=2)
    for t, i in zip(*np.nonzero(step > 1), strict=True):
        problems.append(f"t={t}->{t + 1}: agent {i} jumps {at(t, i)} -> {at(t + 1, i)}")
    flat = row.astype(np.int64) * (w + 2) + col  # distinct per cell, also for off-map cells
    for t in range(len(plan)):
        uniq, counts = np.unique(flat[t], return_counts=True)
        for cell in uniq[counts > 1]:
            who = np.nonzero(flat[t] == cell)[0].tolist()
            problems.append(f"t={t}: vertex conflict of agents {who} at {at(t, who[0])}")
    for t in range(len(plan) - 1):
        where = {int(c): i for i, c in enumerate(flat[t])}
        for i in range(plan.shape[1]):
            j = where.get(int(flat[t + 1, i]))
            if j is not None and j > i and flat[t + 1, j] == flat[t, i]:
                problems.append(f"t={t}->{t + 1}: agents {i} and {j} swap {at(t, i)} <-> {at(t, j)}")
    return problems[:limit]
