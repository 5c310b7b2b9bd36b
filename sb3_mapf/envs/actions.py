"""The nine discrete actions of Table 1 (paper): stop and the eight compass moves.

Moves 1..8 run counter-clockwise from east, so action ``k`` (k >= 1) points at
``(k - 1) * 45`` degrees.
"""

from __future__ import annotations

import numpy as np

N_ACTIONS = 9
ACTION_NAMES: tuple[str, ...] = ("stop", "E", "NE", "N", "NW", "W", "SW", "S", "SE")

#: Integer grid offsets ``(dx, dy)`` of each action (x right, y up).
ACTION_OFFSETS = np.array(
    [(0, 0), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)], dtype=np.int64
)
ACTION_OFFSETS.setflags(write=False)

#: Unit velocity directions: diagonals are normalised, so every move has the same speed.
_norms = np.linalg.norm(ACTION_OFFSETS, axis=1)
ACTION_DIRECTIONS = ACTION_OFFSETS / np.where(_norms > 0, _norms, 1.0)[:, None]
ACTION_DIRECTIONS.setflags(write=False)

#: Cost of one grid move of each action (0, 1 or sqrt 2), used by the expert.
ACTION_STEP_COST = _norms.astype(np.float64)
ACTION_STEP_COST.setflags(write=False)
