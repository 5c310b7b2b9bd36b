r"""Tracking a grid plan in the continuous world, and getting back onto the grid from any state.

**Synchronous tracking.** A grid step of the plan takes ``m = 1 / max_speed`` env steps (2 at the
default 0.5 cells/step): every robot repeats the straight action of its planned move (E, N, W, S,
or stop) ``m`` times, all robots together, so at every grid step each robot is back at a cell
centre. Straight moves between free cell centres never shorten at a wall: a square of half-side
``r < 1/2`` centred on a row stays inside that row, and its leading edge only enters the free next
cell.

**Claim.** If the plan has no vertex and no swap conflict, and every robot ``i`` sits within
``tol`` of its planned centre (the same offset ``e_i`` all along, since straight moves of length
``max_speed`` add exactly), then no two discs of radius ``r`` overlap at any time, provided
``2 r <= 1/sqrt(2) - 2 tol`` (``r = 0.3``: ``tol <= 0.053``; this module uses ``tol = 0.05``).

*Proof.* Take robots ``i, j`` during one grid step, moving from cells ``a_i, a_j`` to ``b_i, b_j``
with ``u = b - a`` in ``{0, +-e_x, +-e_y}``, at the same constant speed. Their centre difference at
phase ``s in [0, 1]`` is ``d(s) = D0 + s (D1 - D0) + (e_i - e_j)`` with the integer vectors
``D0 = a_i - a_j != 0`` and ``D1 = b_i - b_j != 0`` (no vertex conflict). So ``d`` runs along the
segment ``[D0, D1]`` of the integer lattice, shifted by at most ``2 tol``. Cases of
``D1 - D0 = u_i - u_j``:

* ``0`` (both wait, or the same move; a *follow* in a straight line is this case): ``|d| >= 1 - 2 tol``.
* a unit vector (one moves, the other waits): a segment of length 1 between two non-zero lattice
  points on a line ``x = k`` or ``y = k``; it meets no other lattice point, so not the origin, and
  its distance to the origin is ``>= 1``.
* ``2 u_i`` (opposite moves): a segment of length 2 on a lattice line. It contains the origin only
  if ``D0 = -u_i`` (then ``D1 = u_i``: the two robots trade cells, a swap, excluded) or
  ``D0 = -2 u_i`` (then ``D1 = 0``, a vertex conflict, excluded); otherwise its distance is ``>= 1``.
* a diagonal ``(+-1, +-1)`` (perpendicular moves): the diagonal of a unit lattice square. A
  lattice point off that square is ``>= 1`` from it; a corner of the square that is not an end of the
  diagonal is ``1/sqrt(2)`` from it. That is the *perpendicular follow*: ``j`` leaves its cell
  sideways while ``i`` enters it, with closest approach ``1/sqrt(2) ~ 0.707``.

So ``|d(s)| >= 1/sqrt(2) - 2 tol >= 2 r`` for every ``s``: in particular at the ends of the ``m``
env steps, where the physics checks overlaps. Diagonal grid moves are not used (a diagonal of
length sqrt 2 is not a whole number of env steps). ``tests/test_planners.py`` checks the four
cases and random plans numerically.

**Back onto the grid from any state.** A robot's offset from a cell centre only changes with
diagonal actions, by ``max_speed / sqrt 2`` per axis. :class:`RecentreTable` lists every sum of at
most ``max_moves`` actions; the fewest actions that bring a robot within ``tol`` of a centre is a
table look-up, and each step a robot off its centre takes the action after which that number is
smallest (one-step look-ahead on the exact count; a move a wall would shorten is never taken).
With ``tol = 0.05`` at 0.5 cells/step every offset is at most 11 actions from a centre. The count
ignores walls, so beside a wall the look-ahead can find no better move; such a robot searches
(:func:`recentre_search`, breadth-first over its own wall-free moves) for the fewest actions to any
free unclaimed cell centre, re-homes there and follows that sequence. Which cell
each robot re-centres on is an assignment (:func:`assign_homes`): its own cell, or when two robots
share a cell (possible: discs of radius 0.3 fit two to a cell) the nearest free unclaimed cell.

**Safety filter.** Every action set, tracking or re-centring, goes through :func:`safe_actions`: it
predicts the physics exactly (walls per axis with the env's own kernel; the end positions) and
makes a robot wait when its move would be shortened by a wall or end overlapping another robot,
lowest priority first, until nothing overlaps. Waiting never overlaps (the start positions don't),
so the result exists, and the env then counts no collision of either kind. By the claim above
the filter never acts while a conflict-free plan is tracked from centred robots; the tests count it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sb3_mapf.envs.actions import ACTION_DIRECTIONS, N_ACTIONS
from sb3_mapf.envs.physics import kernels as physics_kernels

__all__ = [
    "CENTRE_TOL",
    "RecentreTable",
    "assign_homes",
    "check_geometry",
    "plan_actions",
    "recentre_actions",
    "recentre_search",
    "safe_actions",
    "steps_per_cell",
]

#: A robot counts as centred within this many cells of a cell centre (see the claim above).
CENTRE_TOL = 0.05
_EPS = 1e-9
_UNREACHABLE = 10**6


def steps_per_cell(max_speed: float) -> int:
    """Env steps per grid step: ``1 / max_speed``, which must be a whole number.

    :raises ValueError: naming the speed when a straight grid move is not a whole number of steps
    """
    m = round(1.0 / max_speed)
    if m < 1 or abs(m * max_speed - 1.0) > 1e-9:
        raise ValueError(
            f"the planners track grid plans cell centre to cell centre, so 1 / max_speed must be a whole "
            f"number of steps; got max_speed={max_speed} (allowed: 0.5, 1/3, 0.25, ...)"
        )
    return m


def check_geometry(radius: float, max_speed: float, goal_tolerance: float) -> None:
    """Raise a clear error when the tracking proof does not hold for these settings."""
    steps_per_cell(max_speed)
    limit = (1.0 / math.sqrt(2.0) - 2.0 * CENTRE_TOL) / 2.0
    if radius > limit + 1e-12:
        raise ValueError(
            f"agent_radius={radius} is too large for collision-free tracking of grid plans: robots that "
            f"follow each other at right angles come within 1/sqrt(2) cells, so the radius must be "
            f"<= {limit:.4f}"
        )
    if goal_tolerance < CENTRE_TOL:
        raise ValueError(f"goal_tolerance={goal_tolerance} must be >= {CENTRE_TOL} for the planners")


class RecentreTable:
    """Every displacement made of at most ``max_moves`` actions, fewest actions first.

    A sum of actions is ``max_speed * (a e_x + b e_y + (u (1, 1) + v (1, -1)) / sqrt 2)`` with
    ``|a| + |b| + |u| + |v|`` actions (order does not change the sum).

    :param max_speed: cells per action
    :param max_moves: longest sum listed
    """

    def __init__(self, max_speed: float, max_moves: int = 12) -> None:
        rows = []
        for a in range(-max_moves, max_moves + 1):
            ra = max_moves - abs(a)
            for b in range(-ra, ra + 1):
                rb = ra - abs(b)
                for u in range(-rb, rb + 1):
                    ru = rb - abs(u)
                    for v in range(-ru, ru + 1):
                        rows.append((a, b, u, v))
        combos = np.array(rows, dtype=np.int64)
        count = np.abs(combos).sum(axis=1)
        s = max_speed / math.sqrt(2.0)
        disp = np.stack(
            [
                max_speed * combos[:, 0] + s * (combos[:, 2] + combos[:, 3]),
                max_speed * combos[:, 1] + s * (combos[:, 2] - combos[:, 3]),
            ],
            axis=1,
        )
        order = np.argsort(count, kind="stable")
        self.count = np.ascontiguousarray(count[order])
        self.disp = np.ascontiguousarray(disp[order])
        self.max_moves = max_moves

    def moves_to(self, offsets: np.ndarray, tol: float = CENTRE_TOL) -> np.ndarray:
        """Fewest actions that bring each ``(dx, dy)`` offset from a centre within ``tol`` of it.

        :param offsets: ``(M, 2)`` position minus centre
        :return: ``(M,)`` int, ``10**6`` where no sum in the table does
        """
        offsets = np.ascontiguousarray(offsets, dtype=np.float64).reshape(-1, 2)
        out = np.empty(len(offsets), dtype=np.int64)
        _moves_to(offsets, self.disp, self.count, tol, out)
        return out


@njit(cache=True)
def _moves_to(offsets, disp, count, tol, out):
    tol2 = tol * tol
    for k in range(offsets.shape[0]):
        out[k] = _UNREACHABLE
        ox = offsets[k, 0]
        oy = offsets[k, 1]
        for j in range(disp.shape[0]):
            dx = ox + disp[j, 0]
            dy = oy + disp[j, 1]
            if dx * dx + dy * dy <= tol2:
                out[k] = count[j]
                break


def assign_homes(pos: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """A distinct free cell per robot to re-centre on: its own cell, or the nearest free unclaimed one.

    Robots closest to the centre of their own cell claim it first; the others take the free
    unclaimed cell (own cell's 8 neighbours, then rings further out) with the nearest centre.

    :param pos: ``(N, 2)`` positions
    :param blocked: ``(H, W)`` grid
    :return: ``(N, 2)`` int ``(col, row)``
    """
    h, w = blocked.shape
    cells = np.floor(pos).astype(np.int64)
    dist = np.hypot(*(pos - cells - 0.5).T)
    claimed = blocked.copy()
    homes = np.empty_like(cells)
    pending = []
    for i in np.argsort(dist, kind="stable"):
        c, r = cells[i]
        if not claimed[r, c]:
            claimed[r, c] = True
            homes[i] = cells[i]
        else:
            pending.append(i)
    for i in pending:
        c, r = cells[i]
        for ring in range(1, max(h, w)):
            cs = np.arange(c - ring, c + ring + 1)
            rs = np.arange(r - ring, r + ring + 1)
            cc, rr = np.meshgrid(cs, rs)
            cc, rr = cc.ravel(), rr.ravel()
            ok = (cc >= 0) & (cc < w) & (rr >= 0) & (rr < h)
            cc, rr = cc[ok], rr[ok]
            free = ~claimed[rr, cc]
            if free.any():
                cc, rr = cc[free], rr[free]
                k = int(np.argmin(np.hypot(cc + 0.5 - pos[i, 0], rr + 0.5 - pos[i, 1])))
                homes[i] = (cc[k], rr[k])
                claimed[rr[k], cc[k]] = True
                break
        else:
            raise RuntimeError("no free cell left to re-centre on")  # more robots than free cells
    return homes


def recentre_actions(world, homes: np.ndarray, table: RecentreTable, tol: float = CENTRE_TOL) -> np.ndarray:
    """One step towards each robot's home centre (0 for robots already within ``tol`` of it).

    A robot takes the action after which the fewest further actions reach its centre (ties: the
    nearer position, then the lower action), among the actions no wall shortens; ``-1`` marks a
    robot for which none gets closer in that count (the caller searches, :func:`recentre_search`).

    :param world: the env's :class:`~sb3_mapf.envs.world.World`
    :param homes: ``(N, 2)`` cells from :func:`assign_homes`
    :param table: the speed's :class:`RecentreTable`
    :return: ``(N,)`` int64 actions
    """
    pos = world.pos
    centres = homes + 0.5
    n = len(pos)
    out = np.zeros(n, dtype=np.int64)
    off = np.hypot(*(pos - centres).T) > tol
    idx = np.nonzero(off)[0]
    if len(idx) == 0:
        return out
    k = len(idx)
    cand_pos = np.repeat(pos[idx], N_ACTIONS, axis=0)
    cand_delta = np.tile(world.moves, (k, 1))
    new, hit = world.resolve_walls(cand_pos, cand_delta)
    offsets = new - np.repeat(centres[idx], N_ACTIONS, axis=0)
    cost = table.moves_to(offsets, tol).reshape(k, N_ACTIONS).astype(np.float64)
    cost[hit.reshape(k, N_ACTIONS)] = np.inf
    near = np.hypot(*offsets.T).reshape(k, N_ACTIONS)
    here = cost[:, 0].copy()
    cost[:, 0] = np.inf
    key = cost + 1e-3 * near  # fewest actions first, then the nearer point (near < 2 cells here)
    best = np.argmin(key, axis=1)
    go = cost[np.arange(k), best] < here
    out[idx[go]] = best[go]
    out[idx[~go]] = -1
    return out


def recentre_search(
    world, i: int, allowed: np.ndarray, tol: float = CENTRE_TOL, max_depth: int = 14
) -> tuple[list[int], tuple[int, int]] | None:
    """Fewest wall-free actions that bring robot ``i`` within ``tol`` of the centre of an allowed cell.

    Breadth-first over positions (the same float additions as the physics, so the sequence lands
    exactly where predicted); other robots are left to :func:`safe_actions`.

    :param world: the env's world
    :param i: the robot
    :param allowed: ``(H, W)`` bool, cells it may re-centre on (free, not another robot's home)
    :param tol: centring tolerance
    :param max_depth: longest sequence searched
    :return: the actions and the cell reached, ``None`` when no sequence of ``max_depth`` does
    """
    h, w = allowed.shape
    moves = world.moves[1:]
    frontier = world.pos[i : i + 1].copy()
    levels: list[tuple[np.ndarray, np.ndarray]] = []  # per depth: parent index and action of each node
    seen = _keys(frontier)
    for _depth in range(max_depth):
        f = len(frontier)
        new, hit = world.resolve_walls(np.repeat(frontier, 8, axis=0), np.tile(moves, (f, 1)))
        parent = np.repeat(np.arange(f), 8)
        action = np.tile(np.arange(1, 9), f)
        keys = _keys(new)
        keep = ~hit & ~np.isin(keys, seen)
        keys, first = np.unique(keys[keep], return_index=True)
        new, parent, action = new[keep][first], parent[keep][first], action[keep][first]
        if len(new) == 0:
            return None
        seen = np.concatenate([seen, keys])
        levels.append((parent, action))
        cells = np.floor(new).astype(np.int64)
        inside = (cells[:, 0] >= 0) & (cells[:, 0] < w) & (cells[:, 1] >= 0) & (cells[:, 1] < h)
        ok = inside & (np.hypot(*(new - cells - 0.5).T) <= tol)
        ok[ok] = allowed[cells[ok, 1], cells[ok, 0]]
        if ok.any():
            k = int(np.nonzero(ok)[0][0])
            cell = (int(cells[k, 0]), int(cells[k, 1]))
            seq = []
            for parents, acts in reversed(levels):
                seq.append(int(acts[k]))
                k = int(parents[k])
            return seq[::-1], cell
        frontier = new
    return None


def _keys(p: np.ndarray) -> np.ndarray:
    """One int64 per position, equal for positions within float noise (1e-6 cells)."""
    q = np.round(p * 1e6).astype(np.int64)
    return q[:, 0] * (1 << 31) + q[:, 1]


@njit(cache=True)
def _safe_actions(pos, actions, order, moves, padded, pad, r, out):
    n = pos.shape[0]
    new = np.empty((n, 2))
    for i in range(n):
        a = actions[i]
        x1, y1, hit = physics_kernels.resolve_walls_one(
            pos[i, 0], pos[i, 1], moves[a, 0], moves[a, 1], padded, pad, r
        )
        if hit:
            a = 0
            x1, y1 = pos[i, 0], pos[i, 1]
        out[i] = a
        new[i, 0] = x1
        new[i, 1] = y1
    limit = 4.0 * r * r + 1e-7  # a hair more than the physics' test, so float noise never counts
    changed = True
    while changed:
        changed = False
        # lowest priority first: it is the one that waits
        for k in range(n - 1, -1, -1):
            i = order[k]
            if out[i] == 0:
                continue
            for j in range(n):
                if j == i:
                    continue
                dx = new[i, 0] - new[j, 0]
                dy = new[i, 1] - new[j, 1]
                if dx * dx + dy * dy < limit:
                    out[i] = 0
                    new[i, 0] = pos[i, 0]
                    new[i, 1] = pos[i, 1]
                    changed = True
                    break


def safe_actions(world, actions: np.ndarray, priority: np.ndarray) -> tuple[np.ndarray, int]:
    """Make robots wait whose move a wall would shorten or that would end overlapping another.

    :param world: the env's world
    :param actions: ``(N,)`` proposed actions
    :param priority: ``(N,)`` larger moves first; the lowest-priority mover of an overlap waits
    :return: the safe actions and how many were changed to a wait
    """
    actions = np.ascontiguousarray(actions, dtype=np.int64)
    out = np.empty_like(actions)
    order = np.argsort(-np.asarray(priority, dtype=np.float64), kind="stable")
    t = world.tables
    _safe_actions(world.pos, actions, order, world.moves, t.padded, t.pad, world.radius, out)
    return out, int((out != actions).sum())


#: Straight action of each grid move ``(dx, dy)``: E, N, W, S, or stop.
_STRAIGHT = {(0, 0): 0, (1, 0): 1, (0, 1): 3, (-1, 0): 5, (0, -1): 7}
assert all(tuple(ACTION_DIRECTIONS[a].round().astype(int)) == d for d, a in _STRAIGHT.items())


def plan_actions(cells: np.ndarray, m: int) -> np.ndarray:
    """Env actions ``(T * m, N)`` tracking the grid plan ``cells`` ``(T + 1, N, 2)``, ``m`` per grid step."""
    d = np.diff(cells, axis=0)
    lut = np.zeros((3, 3), dtype=np.int64)
    for (dx, dy), a in _STRAIGHT.items():
        lut[dx + 1, dy + 1] = a
    acts = lut[d[..., 0] + 1, d[..., 1] + 1]
    return np.repeat(acts, m, axis=0)
