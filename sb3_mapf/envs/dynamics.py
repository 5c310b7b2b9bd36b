"""Robot dynamics of the training world: acceleration limit, actuation delay, position noise.

All three are off by default, and then the world is the kinematic one of :mod:`sb3_mapf.envs.world`
bit for bit. Units are the world's: cells and env steps.

* ``max_accel`` (cells/step^2): each axis of an agent's velocity moves toward its command
  ``ACTION_DIRECTIONS[a] * max_speed`` by at most ``max_accel`` per step, continuously within the
  step (a robot's velocity loop with a force limit per axis, as the MuJoCo drives of
  :mod:`sb3_mapf.validation`); the step's displacement is the integral. From rest, full speed ``s``
  takes ``s / max_accel`` steps and the same to stop, over ``s^2 / (2 max_accel)`` cells. A move
  that a wall shortens stops that axis (velocity 0), an undone overlap stops both.
* ``action_delay`` (steps): the agent executes the action chosen ``d`` steps ago (the first ``d``
  steps of an episode execute ``stop``); an int, or ``(lo, hi)`` to draw each agent's ``d`` per
  episode, uniformly from ``lo ... hi``, from the env's seeded random stream.
* ``obs_noise`` (cells): Gaussian noise of this std per axis on the positions that observations and
  the guide see; the true positions drive the physics, rewards and every metric.

Unit conversion, the one place for it (``sb3-mapf validate --max-accel`` is in m/s^2):
``a [m/s^2] = max_accel [cells/step^2] * cell_size / dt^2``; at the defaults (0.1 m cells,
0.01 s steps) 1 cell/step^2 = 1 000 m/s^2, the MuJoCo robots' default (full speed, 0.5 cells/step,
in half a step).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

__all__ = ["accel_cells", "accel_si", "check_action_delay", "check_max_accel", "check_obs_noise"]


def accel_si(max_accel: float, cell_size: float, dt: float) -> float:
    """``max_accel`` cells/step^2 in m/s^2."""
    return max_accel * cell_size / (dt * dt)


def accel_cells(accel: float, cell_size: float, dt: float) -> float:
    """``accel`` m/s^2 in cells/step^2."""
    return accel * dt * dt / cell_size


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_max_accel(value: Any) -> float | None:
    """``None`` (and ``inf``: the same) for no limit, else a positive number of cells/step^2."""
    if value is None:
        return None
    if not _is_number(value) or not float(value) > 0:  # NaN fails too
        raise ValueError(
            f"max_accel must be None or a number > 0 of cells/step^2 (inf: no limit), got {value!r}"
        )
    return None if math.isinf(float(value)) else float(value)


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def check_action_delay(value: Any) -> tuple[int, int]:
    """The delay as ``(lo, hi)`` steps, ``0 <= lo <= hi``, from an int or a pair of ints."""
    if _is_int(value):
        lo = hi = int(value)
    elif (
        isinstance(value, Sequence)
        and not isinstance(value, str)
        and len(value) == 2
        and all(map(_is_int, value))
    ):
        lo, hi = int(value[0]), int(value[1])
    else:
        raise ValueError(f"action_delay must be an integer >= 0 or a pair (lo, hi) of them, got {value!r}")
    if lo < 0 or hi < lo:
        raise ValueError(f"action_delay must satisfy 0 <= lo <= hi (steps), got {value!r}")
    return lo, hi


def check_obs_noise(value: Any) -> float:
    """A finite std >= 0 of the observed positions, cells."""
    if not _is_number(value) or not 0 <= float(value) < math.inf:
        raise ValueError(f"obs_noise must be a finite number >= 0 (std, cells), got {value!r}")
    return float(value)
