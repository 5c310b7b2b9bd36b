"""The 8 symmetries of the grid (rotations by 90 degrees and reflections) acting on a ``mapf_v0``
observation and on the 9 actions: the data augmentation of imitation.

A symmetry is an integer 2x2 matrix ``M`` (the dihedral group of the square) acting on grid offsets
``(dx, dy)`` (x right, y up, as :data:`~sb3_mapf.envs.actions.ACTION_OFFSETS`). Applied to a world
(a square map turned or mirrored about its centre, every robot and target with it), each part of
the observation changes as follows (:data:`~sb3_mapf.envs.layout.PERSONAL_PARTS` for the parts):

* 2-vectors (``velocity``, ``target_vector``, ``commanded_direction``, each neighbour's ``(dx, dy)``
  and ``(dvx, dvy)``): ``v -> M v``;
* ``position`` (``(x / W, y / H)``, the map's centre at ``(0.5, 0.5)``): ``p -> 0.5 + M (p - 0.5)``,
  exact for a square map;
* per-action values (the ``expert`` one-hot, the 8 ``rays`` of the moves 1..8): the action ``a``'s
  value moves to the action whose offset is ``M offset(a)``;
* the 9x9 window channels (lattice and extras; cell ``(dy + 4) * 9 + (dx + 4)``): the value at
  offset ``d`` moves to ``M d``;
* distances and flags (``target_distance``, ``path_to_go``, ``on_target``) stay, and so does an
  absent neighbour's marker :data:`~sb3_mapf.envs.layout.ABSENT_NEIGHBOUR` (no direction of its own).

Each of these is a *signed permutation* plus a constant, so one symmetry of a batch is
``obs[:, source] * sign + offset`` (:class:`ObsSymmetry`), the absent neighbours put back. The
world's own tie-breaks (the expert's choice between equally short moves, the staircase's x-first
order) are not symmetric; the augmentation teaches the actor the symmetry the map has, not those.
"""

from __future__ import annotations

import numpy as np

from sb3_mapf.envs.actions import ACTION_OFFSETS, N_ACTIONS
from sb3_mapf.envs.layout import ABSENT_NEIGHBOUR, NEIGHBOUR_STRIDE, WINDOW_RADIUS, WINDOW_SIZE, ObsLayout

__all__ = ["SYMMETRIES", "ObsSymmetry", "action_permutation", "window_permutation"]

#: The 8 symmetries as integer matrices acting on column vectors ``(dx, dy)``: the identity, the
#: rotations by 90, 180 and 270 degrees counter-clockwise, and the mirrors in x, y and both diagonals.
SYMMETRIES: tuple[np.ndarray, ...] = tuple(
    np.array(m, dtype=np.int64)
    for m in (
        [[1, 0], [0, 1]],
        [[0, -1], [1, 0]],
        [[-1, 0], [0, -1]],
        [[0, 1], [-1, 0]],
        [[-1, 0], [0, 1]],
        [[1, 0], [0, -1]],
        [[0, 1], [1, 0]],
        [[0, -1], [-1, 0]],
    )
)


def _check(matrix: np.ndarray) -> np.ndarray:
    m = np.asarray(matrix, dtype=np.int64)
    if m.shape != (2, 2) or not any(np.array_equal(m, s) for s in SYMMETRIES):
        raise ValueError(f"a grid symmetry must be one of the 8 matrices of SYMMETRIES, got {matrix!r}")
    return m


def action_permutation(matrix: np.ndarray) -> np.ndarray:
    """``perm`` with ``perm[a]`` the action whose offset is ``matrix @ ACTION_OFFSETS[a]``.

    :param matrix: one of :data:`SYMMETRIES`
    :raises ValueError: for any other matrix
    """
    m = _check(matrix)
    moved = ACTION_OFFSETS @ m.T
    perm = np.array([int(np.nonzero((ACTION_OFFSETS == row).all(axis=1))[0][0]) for row in moved])
    return perm


def window_permutation(matrix: np.ndarray) -> np.ndarray:
    """``source`` with ``new[k] = old[source[k]]`` for one 9x9 window channel under ``matrix``.

    :param matrix: one of :data:`SYMMETRIES`
    :raises ValueError: for any other matrix
    """
    m = _check(matrix)
    inverse = np.round(np.linalg.inv(m)).astype(np.int64)
    source = np.empty(WINDOW_SIZE * WINDOW_SIZE, dtype=np.int64)
    for k in range(len(source)):
        d = np.array([k % WINDOW_SIZE - WINDOW_RADIUS, k // WINDOW_SIZE - WINDOW_RADIUS])
        dx, dy = inverse @ d
        source[k] = (dy + WINDOW_RADIUS) * WINDOW_SIZE + dx + WINDOW_RADIUS
    return source


class ObsSymmetry:
    """One symmetry of a layout's observations: ``transform(obs) = obs[..., source] * sign + offset``.

    :param matrix: one of :data:`SYMMETRIES`
    :param layout: the observation's :class:`~sb3_mapf.envs.layout.ObsLayout` (with its extras)
    :raises ValueError: for a matrix that is not a grid symmetry
    """

    def __init__(self, matrix: np.ndarray, layout: ObsLayout) -> None:
        m = _check(matrix)
        self.matrix = m
        #: ``actions[a]``: where the action ``a`` goes (:func:`action_permutation`)
        self.actions = action_permutation(m)
        size = layout.size
        self.source = np.arange(size)
        self.sign = np.ones(size, dtype=np.float32)
        self.offset = np.zeros(size, dtype=np.float32)
        vectors = [layout.velocity, layout.target_vector, layout.commanded_direction]
        self.neighbours = [layout.neighbour_1.start, layout.neighbour_2.start]
        for neighbour in (layout.neighbour_1, layout.neighbour_2):
            vectors += [
                slice(neighbour.start, neighbour.start + 2),
                slice(neighbour.start + 2, neighbour.stop),
            ]
        for where in [*vectors, layout.position]:
            self._vector(where.start)
        # (x, y) -> 0.5 + M ((x, y) - 0.5): the sign-flipped coordinates are 1 - p
        p = layout.position.start
        self.offset[p : p + 2] = np.where(self.sign[p : p + 2] < 0, 1.0, 0.0)
        # the value of action a moves to action actions[a]: new[actions[a]] = old[a]
        src = np.empty(N_ACTIONS, dtype=np.int64)
        src[self.actions] = np.arange(N_ACTIONS)
        self.source[layout.expert] = layout.expert.start + src
        self.source[layout.rays] = layout.rays.start + src[1:] - 1  # rays are the moves 1..8
        window = window_permutation(m)
        channels = [layout.lattice_obstacles, layout.lattice_agents, layout.lattice_target]
        channels += [c for c in (layout.cost_to_go, layout.neighbour_motion) if c is not None]
        for channel in channels:
            self.source[channel] = channel.start + window

    def _vector(self, start: int) -> None:
        """``new[start:start + 2] = M @ old[start:start + 2]`` (each row of ``M`` has one +-1)."""
        for row in range(2):
            col = int(np.nonzero(self.matrix[row])[0][0])
            self.source[start + row] = start + col
            self.sign[start + row] = float(self.matrix[row, col])

    def transform(self, obs: np.ndarray) -> np.ndarray:
        """The observations ``(..., size)`` of the turned or mirrored world.

        :param obs: observations of the layout
        """
        out = obs[..., self.source] * self.sign + self.offset
        absent = np.asarray(ABSENT_NEIGHBOUR, dtype=out.dtype)
        for start in self.neighbours:
            part = slice(start, start + NEIGHBOUR_STRIDE)
            out[..., part] = np.where(
                (obs[..., part] == absent).all(-1, keepdims=True), absent, out[..., part]
            )
        return out
