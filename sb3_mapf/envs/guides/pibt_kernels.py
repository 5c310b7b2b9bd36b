"""Compiled loops of PIBT (numba): one step of priority inheritance with backtracking on plain arrays
(:func:`pibt_grid_step`, also the grid planners' and teachers' step through
:mod:`sb3_mapf.envs.guides.pibt_grid_kernels`), and the ``pibt`` shield's per-step kernels (the
robots' ranked moves, the moves' execution in the continuous world). The shield's rules and its safety
proof are in :mod:`sb3_mapf.envs.guides.pibt_shield`.

PIBT (Okumura et al., AIJ 2022): robots in decreasing priority each call ``pibt(i)`` unless already
decided; ``pibt(i, parent)`` tries ``i``'s candidate cells in its order, skipping a cell already
claimed for the next step and the parent's current cell (no swap), claims the first other one and, if
an undecided robot ``k`` sits there, asks it to move (``pibt(k, i)``: ``k`` inherits ``i``'s priority);
if ``k`` cannot move, ``i`` tries its next candidate (backtracking). A robot that finds no cell stays.
The recursion is an explicit stack, so a chain of any length costs no call depth.

Cells are flat indices ``row * width + col``; occupancy is two dense cell -> robot arrays (-1: none),
so a step costs O(N x candidates) and touches only the cells it claims.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sb3_mapf.envs.constants import KERNEL_STAMP, OFFSETS, drop_stale_cache
from sb3_mapf.envs.field_kernels import field_distance, neighbour_distance

#: Action of each grid offset, at ``(dx + 1) + 3 * (dy + 1)`` (the inverse of ``OFFSETS``).
OFFSET_ACTION = np.array([6, 7, 8, 5, 0, 1, 4, 3, 2], dtype=np.int64)
#: The x-component action (E or W) and the y-component action (N or S) of each action.
X_PART = np.array([0, 1, 1, 0, 5, 5, 5, 0, 1], dtype=np.int64)
Y_PART = np.array([0, 0, 3, 3, 3, 0, 7, 7, 7], dtype=np.int64)
#: Bound of the tie-breaking noise on cost-to-go, cells: far below the least gap between two path
#: lengths ``a + b sqrt 2`` of maps up to thousands of cells (``~1 / (2 sqrt 2 b)``).
TIE_NOISE = 1e-6
#: Scores within about this much of each other count as tied: the hash, scaled to this width, is added
#: to them, so their order is drawn anew at each step. CS-PIBT's greedy ranking works in crowds because
#: its ties are drawn so: on ``random-32-32-20`` with 128 robots it solves 4 of 10 episodes, and the same
#: ranking with its exact ties broken by any fixed function of the observation (the greedy scores plus a
#: residual of 1e-4) solves none: two robots then push each other back and forth for ever. Below the
#: usual gaps of distinct neighbour distances (``3 - 2 sqrt 2 ~ 0.17``, ``sqrt 2 - 1``, ...).
SCORE_TIES = 0.05
#: Stats slots of :func:`pibt_grid_step`.
STAT_MESSAGES, STAT_CHAIN, STAT_ROUNDS, STAT_LOGGED = 0, 1, 2, 3


@njit(cache=True, inline="always")
def _send(sender, receiver, sent, log, stats):
    """Count one message (and log it while the log has room)."""
    sent[sender] += 1
    stats[STAT_MESSAGES] += 1
    k = stats[STAT_LOGGED]
    if k < log.shape[0]:
        log[k, 0] = sender
        log[k, 1] = receiver
        stats[STAT_LOGGED] = k + 1


@njit(cache=True)
def _announce(i, v, width, n_cells, occ_now, nxt, sent, log, stats):
    """Robot ``i`` tells the undecided robots whose cell touches ``v`` (they may want it) of its claim."""
    col = v % width
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            c = col + dx
            u = v + dx + dy * width
            if c < 0 or c >= width or u < 0 or u >= n_cells:
                continue
            k = occ_now[u]
            if k >= 0 and k != i and nxt[k] < 0:
                _send(i, k, sent, log, stats)


@njit(cache=True)
def _neighbours_done(i, cur, width, n_cells, occ_now, nxt, done):
    """The latest round in which a decided robot within 2 cells of ``i`` finished (0: none)."""
    latest = 0
    col = cur[i] % width
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            c = col + dx
            u = cur[i] + dx + dy * width
            if c < 0 or c >= width or u < 0 or u >= n_cells:
                continue
            k = occ_now[u]
            if k >= 0 and k != i and nxt[k] >= 0 and done[k] > latest:
                latest = done[k]
    return latest


@njit(cache=True)
def pibt_grid_step(cur, cand, priority, free, width, nxt, box, occ_now, occ_next, sent, log, stats):
    """One PIBT step: each deciding robot's next cell, no two in one cell, no swap, no corner cut.

    A move to a diagonal neighbour needs that cell and both side cells free of walls, of robots and of
    claims, and claims all four cells of its square (so nobody follows into its cell either); a robot
    asked to make room therefore never leaves diagonally. A straight move may follow a robot that
    leaves straight in the same step. Robots that do not decide (``nxt[i] >= 0`` on entry, e.g. robots
    in the middle of a move) hold the cells of their ``box`` and are never asked to move.

    Messages (counted in ``sent``): a decider sends its priority to each decider within 2 cells, each
    claim to the undecided robots whose cell touches the claimed cell, a request to the robot it asks
    to move, which answers; every message is between robots within 2 cells (Chebyshev) of each other.

    :param cur: ``(N,)`` int64 current cell of each robot
    :param cand: ``(N, C)`` int64 each robot's candidate cells, best first: its current cell or one of
        its 8 neighbours; ``-1`` ends a list (the current cell need not be listed: a robot that finds
        no cell stays)
    :param priority: ``(N,)`` float64, higher decides first (ties: lower index)
    :param free: ``(H * W,)`` bool, cells without a wall
    :param width: the grid's width ``W``
    :param nxt: ``(N,)`` int64 in: ``-1`` for a robot that decides, its next cell for one that does not;
        out: every robot's next cell
    :param box: ``(N, 4)`` int64 in: the cells a robot that does not decide holds (``-1`` pads); out: for
        a decider its current cell, its next cell and, for a diagonal move, the two side cells
    :param occ_now: ``(H * W,)`` int64 scratch, all ``-1`` (left so)
    :param occ_next: ``(H * W,)`` int64 scratch, all ``-1`` (left so)
    :param sent: ``(N,)`` int64 out: messages each robot sent
    :param log: ``(L, 2)`` int64 out: ``(sender, receiver)`` of the first ``L`` messages (``L = 0``: no log)
    :param stats: ``(4,)`` int64 out: messages, longest inheritance chain (robots asked to move in one
        chain), rounds (see :func:`_neighbours_done`: a decision waits for the decided robots within 2
        cells, a request and its answer are a round each), messages logged
    """
    n = cur.shape[0]
    n_cells = free.shape[0]
    n_cand = cand.shape[1]
    stats[:] = 0
    sent[:] = 0
    deciding = nxt < 0
    for i in range(n):
        if not deciding[i]:
            for q in range(4):
                u = box[i, q]
                if u >= 0:
                    occ_now[u] = i
                    occ_next[u] = i
        else:
            occ_now[cur[i]] = i
    # priorities to the deciders within 2 cells
    for i in range(n):
        if not deciding[i]:
            continue
        col = cur[i] % width
        for dy in range(-2, 3):
            for dx in range(-2, 3):
                c = col + dx
                u = cur[i] + dx + dy * width
                if 0 <= c < width and 0 <= u < n_cells:
                    k = occ_now[u]
                    if k >= 0 and k != i and nxt[k] < 0:
                        _send(i, k, sent, log, stats)
    order = np.argsort(-priority, kind="mergesort")
    st_agent = np.empty(n, dtype=np.int64)
    st_parent = np.empty(n, dtype=np.int64)
    st_next = np.empty(n, dtype=np.int64)
    done = np.zeros(n, dtype=np.int64)
    called = np.empty(n, dtype=np.int64)
    for t in range(n):
        top_agent = order[t]
        if nxt[top_agent] >= 0:
            continue
        start = _neighbours_done(top_agent, cur, width, n_cells, occ_now, nxt, done) + 1
        st_agent[0] = top_agent
        st_parent[0] = -1
        st_next[0] = 0
        sp = 1
        n_called = 0
        depth = 0
        returning = False
        ok = False
        while sp > 0:
            a = st_agent[sp - 1]
            p = st_parent[sp - 1]
            if returning:
                returning = False
                if ok:  # the robot in a's way made room: a keeps its claim
                    sp -= 1
                    called[n_called] = a
                    n_called += 1
                    if p >= 0:
                        _send(a, p, sent, log, stats)  # the answer: room made
                    returning = True
                    continue
            pushed = False
            while st_next[sp - 1] < n_cand:
                v = cand[a, st_next[sp - 1]]
                st_next[sp - 1] += 1
                if v < 0:
                    break
                if not free[v] or occ_next[v] >= 0 or (p >= 0 and v == cur[p]):
                    continue
                d = v - cur[a]
                dx = v % width - cur[a] % width
                diagonal = dx != 0 and d != dx
                if diagonal:
                    s1 = cur[a] + dx
                    s2 = v - dx
                    if (
                        occ_now[v] >= 0
                        or occ_next[cur[a]] >= 0
                        or not free[s1]
                        or not free[s2]
                        or occ_now[s1] >= 0
                        or occ_now[s2] >= 0
                        or occ_next[s1] >= 0
                        or occ_next[s2] >= 0
                    ):
                        continue
                    occ_next[s1] = a
                    occ_next[s2] = a
                    occ_next[cur[a]] = a
                    box[a, 2] = s1
                    box[a, 3] = s2
                    _announce(a, s1, width, n_cells, occ_now, nxt, sent, log, stats)
                    _announce(a, s2, width, n_cells, occ_now, nxt, sent, log, stats)
                else:
                    box[a, 2] = -1
                    box[a, 3] = -1
                occ_next[v] = a
                nxt[a] = v
                _announce(a, v, width, n_cells, occ_now, nxt, sent, log, stats)
                k = occ_now[v]
                if k >= 0 and k != a and nxt[k] < 0:
                    _send(a, k, sent, log, stats)  # the request: make room
                    st_agent[sp] = k
                    st_parent[sp] = a
                    st_next[sp] = 0
                    sp += 1
                    if sp - 1 > depth:
                        depth = sp - 1
                    pushed = True
                    break
                ok = True
                returning = True
                break
            if pushed:
                continue
            if returning:  # a claimed a cell
                sp -= 1
                called[n_called] = a
                n_called += 1
                if p >= 0:
                    _send(a, p, sent, log, stats)  # the answer: room made
                continue
            # a found no cell: it stays (a parent's claim on its cell gives way)
            occ_next[cur[a]] = a
            nxt[a] = cur[a]
            box[a, 2] = -1
            box[a, 3] = -1
            sp -= 1
            called[n_called] = a
            n_called += 1
            if p >= 0:
                _send(a, p, sent, log, stats)  # the answer: no room
            ok = False
            returning = True
        finish = start + 2 * depth
        for q in range(n_called):
            done[called[q]] = finish
        if finish > stats[STAT_ROUNDS]:
            stats[STAT_ROUNDS] = finish
        if depth > stats[STAT_CHAIN]:
            stats[STAT_CHAIN] = depth
    for i in range(n):
        if deciding[i]:  # its box: its cells now and next (and the sides, set above)
            box[i, 0] = cur[i]
            box[i, 1] = nxt[i] if nxt[i] != cur[i] else -1
        for q in range(4):
            u = box[i, q]
            if u >= 0:
                occ_now[u] = -1
                occ_next[u] = -1
        occ_now[cur[i]] = -1
        occ_next[cur[i]] = -1
        occ_next[nxt[i]] = -1


@njit(cache=True, inline="always")
def tie_noise(i, a, salt):
    """A number in ``[0, TIE_NOISE)`` that looks random in ``(robot i, action a, salt)`` (splitmix64): ties
    of cost-to-go broken by it, not always to the same side, undo PIBT's livelocks where two robots
    push each other back and forth (pibt2 breaks them with random tie-breakers too)."""
    z = np.uint64(i * 9 + a) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(salt) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (TIE_NOISE / 9007199254740992.0)


@njit(cache=True, inline="always")
def insert_ranked(keys, vals, m, key, val):
    """Insert ``val`` with ``key`` into the ``m`` first entries of ``keys``/``vals``, kept in ascending
    key order (an equal key goes after those already there); return the new length ``m + 1``."""
    q = m
    while q > 0 and keys[q - 1] > key:
        keys[q] = keys[q - 1]
        vals[q] = vals[q - 1]
        q -= 1
    keys[q] = key
    vals[q] = val
    return m + 1


@njit(cache=True)
def rank_moves(deciding, cells, proposed, scores, fields, cell_index, move_mask, width, salt, cand):
    """Each deciding robot's candidate cells in its order of preference (``cand[i]``, ``-1`` after).

    With ``proposed[i] >= 0`` the proposed action first, then the others by the cost-to-go of the cell
    they reach; with ``proposed[i] < 0`` by ``scores[i]``, highest first. Ties either way by
    :func:`tie_noise`, for scores scaled to :data:`SCORE_TIES` (an actor whose scores copy the greedy
    rule's then ranks as that rule does).
    Moves the map does not allow (a wall, a corner cut) are left out; stay never is.

    :param deciding: ``(N,)`` bool robots that decide now
    :param cells: ``(N, 2)`` int64 ``(col, row)`` of each robot
    :param proposed: ``(N,)`` int64 actions, ``-1`` where ``scores`` rank the moves
    :param scores: ``(N, 9)`` float64 per-action scores
    :param fields: ``(N, F, 2)`` the robots' distance fields
    :param cell_index: ``(H, W)`` int32 free-cell rank
    :param move_mask: ``(H, W)`` uint16 allowed moves
    :param width: the grid's width
    :param salt: changes the tie-breaking from step to step (the shield's decision count)
    :param cand: ``(N, 9)`` int64 out
    """
    keys = np.empty(9)
    acts = np.empty(9, dtype=np.int64)
    for i in range(cells.shape[0]):
        cand[i, :] = -1
        if not deciding[i]:
            continue
        c = cells[i, 0]
        rw = cells[i, 1]
        m = 0
        for a in range(9):
            if not (move_mask[rw, c] >> a) & 1:
                continue
            if proposed[i] >= 0:
                if a == proposed[i]:
                    key = -np.inf
                elif a == 0:
                    key = field_distance(fields[i], cell_index[rw, c])
                else:
                    key = neighbour_distance(fields[i], cell_index, move_mask, rw, c, a)
                key += tie_noise(i, a, salt)
            else:
                key = -scores[i, a] + tie_noise(i, a, salt) * (SCORE_TIES / TIE_NOISE)
            m = insert_ranked(keys, acts, m, key, a)
        for q in range(m):
            a = acts[q]
            cand[i, q] = (rw + OFFSETS[a, 1]) * width + c + OFFSETS[a, 0]


@njit(cache=True)
def start_moves(cur, nxt, width, steps_per_cell, move, left):
    """Turn each decider's next cell into a move: its action (``move``) and its length in steps (``left``):
    ``steps_per_cell`` for a straight move, twice that for a diagonal one, 1 to stay.

    :param cur: ``(N,)`` int64 current cells
    :param nxt: ``(N,)`` int64 next cells
    :param width: the grid's width
    :param steps_per_cell: env steps of one straight move (``1 / max_speed``)
    :param move: ``(N,)`` int64 out for deciders (``left == 0`` on entry)
    :param left: ``(N,)`` int64 in/out steps left of each robot's move
    """
    for i in range(cur.shape[0]):
        if left[i] > 0:
            continue
        dx = nxt[i] % width - cur[i] % width
        dy = (nxt[i] - cur[i] - dx) // width
        a = OFFSET_ACTION[(dx + 1) + 3 * (dy + 1)]
        move[i] = a
        if a == 0:
            left[i] = 1
        elif dx != 0 and dy != 0:
            left[i] = 2 * steps_per_cell
        else:
            left[i] = steps_per_cell


@njit(cache=True)
def advance_moves(move, left, steps_per_cell, out):
    """The action each robot executes this step (a diagonal move alternates its x and y parts, x first,
    so the robot runs along the staircase inside its square), and one step less of each move.

    :param move: ``(N,)`` int64 each robot's move
    :param left: ``(N,)`` int64 in/out steps left (``>= 1``)
    :param steps_per_cell: env steps of one straight move
    :param out: ``(N,)`` int64 out executed actions
    """
    for i in range(move.shape[0]):
        a = move[i]
        if X_PART[a] != 0 and Y_PART[a] != 0:
            phase = 2 * steps_per_cell - left[i]
            out[i] = X_PART[a] if phase % 2 == 0 else Y_PART[a]
        else:
            out[i] = a
        left[i] -= 1


@njit(cache=True)
def shield_step(state, proposed, scores, fields, cell_index, move_mask, free, steps_per_cell, salt, out):
    """One step of the ``pibt`` shield: the robots at a centre (no steps left) arrive, update their
    priorities, rank their moves and decide by :func:`pibt_grid_step`; every robot then executes the
    next action of its move (``out``).

    :param state: the shield's arrays ``(width, goal, base, priority, cur, nxt, box, move, left, cand,
        occ_now, occ_next, sent, log, stats)`` (see :class:`~sb3_mapf.envs.guides.pibt_shield.PibtShield`)
    :param proposed: ``(N,)`` int64 actions, ``-1`` where ``scores`` rank the moves
    :param scores: ``(N, 9)`` float64 per-action scores
    :param fields: ``(N, F, 2)`` the robots' distance fields
    :param cell_index: ``(H, W)`` int32 free-cell rank
    :param move_mask: ``(H, W)`` uint16 allowed moves
    :param free: ``(H * W,)`` bool cells without a wall
    :param steps_per_cell: env steps of one straight move
    :param salt: the tie-breaking's salt (:func:`rank_moves`)
    :param out: ``(N,)`` int64 out executed actions
    """
    width, goal, base, priority, cur, nxt, box, move, left, cand, occ_now, occ_next, sent, log, stats = state
    n = cur.shape[0]
    deciding = left == 0
    cells = np.empty((n, 2), dtype=np.int64)
    for i in range(n):
        if deciding[i]:
            cur[i] = nxt[i]  # the end of its move (its own cell after a stay)
            priority[i] = base[i] if cur[i] == goal[i] else priority[i] + 1.0
            nxt[i] = -1
        cells[i, 0] = cur[i] % width
        cells[i, 1] = cur[i] // width
    rank_moves(deciding, cells, proposed, scores, fields, cell_index, move_mask, width, salt, cand)
    pibt_grid_step(cur, cand, priority, free, width, nxt, box, occ_now, occ_next, sent, log, stats)
    start_moves(cur, nxt, width, steps_per_cell, move, left)
    advance_moves(move, left, steps_per_cell, out)


@njit(cache=True)
def compiled_stamp():
    """The :data:`~sb3_mapf.envs.constants.KERNEL_STAMP` this module's kernels were compiled with."""
    return KERNEL_STAMP


drop_stale_cache(globals(), compiled_stamp)
