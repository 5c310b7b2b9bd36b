"""Compiled loops of the particle physics (numba): MPE's forces and integration, the overlaps after it.

The semantics and the constants are in :mod:`sb3_mapf.envs.physics.mpe`; the constants come in as
arguments (nothing of that module is baked in), the cell buckets and the wall rule are those of
:mod:`~sb3_mapf.envs.physics.kernels`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sb3_mapf.envs.actions import ACTION_DIRECTIONS
from sb3_mapf.envs.constants import CONTACT_CELLS, EPS, KERNEL_STAMP, drop_stale_cache
from sb3_mapf.envs.physics.kernels import fill_buckets, gather, resolve_walls_one

#: The actions' unit directions, contiguous for the kernels.
DIRECTIONS = np.ascontiguousarray(ACTION_DIRECTIONS)


@njit(cache=True, inline="always")
def penetration(gap, k):
    """MPE's softmax penetration ``np.logaddexp(0, -gap / k) * k`` of a contact with gap
    ``dist - dist_min`` (cells; negative when overlapping) and margin ``k``."""
    x = -gap / k
    if x > 0.0:
        return (x + math.log1p(math.exp(-x))) * k  # numpy's logaddexp for the larger argument x
    return math.log1p(math.exp(x)) * k


@njit(cache=True)
def contact_forces(x, i, fx, fy, stiffness, k, cutoff, r, wall_reach, padded, pad, near, m):
    """Add to ``(fx, fy)`` the contact forces on disc ``i`` at ``x[i]``: from the ``m`` other discs
    ``near[:m]`` (in index order, as MPE sums them), then from the blocked cells within ``wall_reach``."""
    xi = x[i, 0]
    yi = x[i, 1]
    for q in range(m):
        j = near[q]
        dx = xi - x[j, 0]
        dy = yi - x[j, 1]
        dist = math.sqrt(dx * dx + dy * dy)
        gap = dist - 2.0 * r
        if gap > cutoff or dist == 0.0:  # exactly MPE's 0.0 / no direction (MPE's would be NaN)
            continue
        pen = penetration(gap, k)
        fx += stiffness * dx / dist * pen
        fy += stiffness * dy / dist * pen
    c = int(math.floor(xi))
    rw = int(math.floor(yi))
    for rr in range(rw - wall_reach, rw + wall_reach + 1):
        for cc in range(c - wall_reach, c + wall_reach + 1):
            if not padded[rr + pad, cc + pad]:
                continue
            # the nearest point of the cell's square [cc, cc + 1] x [rr, rr + 1]
            dx = xi - min(max(xi, float(cc)), cc + 1.0)
            dy = yi - min(max(yi, float(rr)), rr + 1.0)
            dist = math.sqrt(dx * dx + dy * dy)
            gap = dist - r
            if gap > cutoff or dist == 0.0:
                continue
            pen = penetration(gap, k)
            fx += stiffness * dx / dist * pen
            fy += stiffness * dy / dist * pen
    return fx, fy


@njit(cache=True)
def overlaps(x, r, padded, pad, wall_hit, agent_hit, head, nxt, cell_of, pairwise, near):
    """The collision flags of the positions ``x``: ``agent_hit`` (the disc overlaps another disc),
    ``wall_hit`` (it overlaps a blocked cell or the border); touching is not overlapping."""
    n = x.shape[0]
    width = padded.shape[1] - 2 * pad
    if not pairwise:
        fill_buckets(x, width, head, nxt, cell_of)
    limit = 4.0 * r * r - EPS
    wall_limit = r * r - EPS
    for i in range(n):
        xi = x[i, 0]
        yi = x[i, 1]
        hit = False
        m = gather(i, xi, yi, CONTACT_CELLS, x, head, nxt, width, pairwise, near)
        for q in range(m):
            dx = xi - x[near[q], 0]
            dy = yi - x[near[q], 1]
            if dx * dx + dy * dy < limit:
                hit = True
                break
        agent_hit[i] = hit
        hit = False
        c = int(math.floor(xi))
        rw = int(math.floor(yi))
        for rr in range(rw - 1, rw + 2):
            for cc in range(c - 1, c + 2):
                if padded[rr + pad, cc + pad]:
                    dx = xi - min(max(xi, float(cc)), cc + 1.0)
                    dy = yi - min(max(yi, float(rr)), rr + 1.0)
                    if dx * dx + dy * dy < wall_limit:
                        hit = True
        wall_hit[i] = hit


@njit(cache=True)
def mpe_step(
    pos,
    p_vel,
    actions,
    directions,
    sensitivity,
    mass,
    damping,
    stiffness,
    k,
    dt,
    substeps,
    vmax,
    cutoff,
    agent_reach,
    wall_reach,
    guard,
    padded,
    pad,
    r,
    target_cells,
    tol,
    new,
    vel_out,
    disp,
    wall_hit,
    agent_hit,
    on_target,
    head,
    nxt,
    cell_of,
    pairwise,
):
    """One decision: ``substeps`` of MPE's ``world.step`` from ``pos``, ``p_vel`` (cells, cells/tu).

    Writes the end positions ``new``, velocities ``vel_out``, the displacement ``disp``, the overlap
    flags and the on-target flags. The forces of a substep are those of its start positions (MPE
    computes them before it integrates); the other discs come from the cell buckets within
    ``agent_reach`` cells, sorted into index order (or all of them with ``pairwise``: the same sums).
    """
    n = pos.shape[0]
    width = padded.shape[1] - 2 * pad
    x = pos.copy()
    v = p_vel.copy()
    force = np.empty((n, 2))
    near = np.empty(n, dtype=np.int64)
    for _ in range(substeps):
        if not pairwise:
            fill_buckets(x, width, head, nxt, cell_of)
        for i in range(n):
            a = actions[i]
            m = gather(i, x[i, 0], x[i, 1], agent_reach, x, head, nxt, width, pairwise, near)
            if not pairwise:
                near[:m].sort()
            fx, fy = contact_forces(
                x, i, directions[a, 0] * sensitivity, directions[a, 1] * sensitivity,
                stiffness, k, cutoff, r, wall_reach, padded, pad, near, m,
            )  # fmt: skip
            force[i, 0] = fx
            force[i, 1] = fy
        for i in range(n):
            # MPE's integrate_state: the position moves with the velocity the step starts with.
            dx = v[i, 0] * dt
            dy = v[i, 1] * dt
            x1, y1, _ = resolve_walls_one(x[i, 0], x[i, 1], dx, dy, padded, pad, guard)
            if x1 != x[i, 0] + dx:  # the centre guard stopped this axis
                v[i, 0] = 0.0
            if y1 != x[i, 1] + dy:
                v[i, 1] = 0.0
            x[i, 0] = x1
            x[i, 1] = y1
            vx = v[i, 0] * (1.0 - damping)
            vy = v[i, 1] * (1.0 - damping)
            vx += (force[i, 0] / mass) * dt
            vy += (force[i, 1] / mass) * dt
            speed = math.sqrt(vx * vx + vy * vy)
            if speed > vmax:
                vx = vx / speed * vmax
                vy = vy / speed * vmax
            v[i, 0] = vx
            v[i, 1] = vy
    overlaps(x, r, padded, pad, wall_hit, agent_hit, head, nxt, cell_of, pairwise, near)
    tol2 = tol * tol
    for i in range(n):
        new[i, 0] = x[i, 0]
        new[i, 1] = x[i, 1]
        vel_out[i, 0] = v[i, 0]
        vel_out[i, 1] = v[i, 1]
        disp[i, 0] = x[i, 0] - pos[i, 0]
        disp[i, 1] = x[i, 1] - pos[i, 1]
        tx = target_cells[i, 0] + 0.5 - x[i, 0]
        ty = target_cells[i, 1] + 0.5 - x[i, 1]
        on_target[i] = tx * tx + ty * ty <= tol2


@njit(cache=True)
def compiled_stamp():
    """The :data:`~sb3_mapf.envs.constants.KERNEL_STAMP` this module's kernels were compiled with."""
    return KERNEL_STAMP


drop_stale_cache(globals(), compiled_stamp)
