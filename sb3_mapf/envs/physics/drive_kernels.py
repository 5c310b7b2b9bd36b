"""Compiled loops of the acceleration-limited drives (numba): one step of a drive, and every agent's
future positions under each action (what the yield guide plans with). The semantics are in
:mod:`sb3_mapf.envs.dynamics`; the default (unlimited, undelayed) world never calls these.
"""

from __future__ import annotations

from numba import njit

from sb3_mapf.envs.constants import KERNEL_STAMP, drop_stale_cache
from sb3_mapf.envs.physics.kernels import resolve_walls_one


@njit(cache=True, inline="always")
def drive_axis(v, c, accel):
    """One step of one axis: velocity ``v`` moves toward the command ``c`` at most ``accel`` per
    step (cells/step^2), then holds it. Returns ``(displacement, end velocity)``, both per step."""
    dv = c - v
    if abs(dv) <= accel:
        t = abs(dv) / accel  # the part of the step spent accelerating (0 when accel is inf)
        return 0.5 * t * (v + c) + (1.0 - t) * c, c
    a = accel if dv > 0.0 else -accel
    return v + 0.5 * a, v + a


@njit(cache=True)
def drive_step(vel, commands, accel, disp, vel_out):
    """Displacements ``disp`` and end velocities ``vel_out`` ``(N, 2)`` of drives at velocity ``vel``
    commanded ``commands`` ``(N, 2)`` for one step, free of walls and other agents."""
    for i in range(vel.shape[0]):
        for k in range(2):
            d, v = drive_axis(vel[i, k], commands[i, k], accel)
            disp[i, k] = d
            vel_out[i, k] = v


@njit(cache=True)
def futures(pos, vel, queue, delays, moves, accel, padded, pad, r, horizon, out, wall):
    """Every agent's positions at the ends of the next ``horizon`` steps for each of its 9 actions.

    Agent ``j`` first executes its ``delays[j]`` queued actions ``queue[j, :delays[j]]``, then the
    action ``b``, then stays until it stands still; ``out[j, b, k]`` is where step ``k`` ends and
    ``wall[j, b]`` whether a wall or the border shortens any of those steps.
    """
    n = pos.shape[0]
    for j in range(n):
        for b in range(moves.shape[0]):
            x = pos[j, 0]
            y = pos[j, 1]
            vx = vel[j, 0]
            vy = vel[j, 1]
            hit_any = False
            for k in range(horizon):
                if k < delays[j]:
                    a = queue[j, k]
                elif k == delays[j]:
                    a = b
                else:
                    a = 0
                dx, vx = drive_axis(vx, moves[a, 0], accel)
                dy, vy = drive_axis(vy, moves[a, 1], accel)
                x, y, hit = resolve_walls_one(x, y, dx, dy, padded, pad, r)
                hit_any = hit_any or hit
                out[j, b, k, 0] = x
                out[j, b, k, 1] = y
            wall[j, b] = hit_any


@njit(cache=True)
def compiled_stamp():
    """The :data:`~sb3_mapf.envs.constants.KERNEL_STAMP` this module's kernels were compiled with."""
    return KERNEL_STAMP


drop_stale_cache(globals(), compiled_stamp)
