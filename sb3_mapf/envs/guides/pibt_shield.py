r"""The ``pibt`` shield: collision shielding by PIBT (CS-PIBT, Veerapaneni et al., ICAPS 2024) in the
continuous world.

**The rule.** A robot decides only when it stands at a cell centre; a decision is a *grid move*: stay
(one env step), a straight move to a side neighbour (``m = 1 / max_speed`` env steps of that action)
or a diagonal move to a corner neighbour (``2 m`` env steps alternating the move's x and y parts, x
first: a staircase inside the 2x2 square of cells it crosses; a diagonal action itself would never
end at a centre, its per-axis step ``max_speed / sqrt 2`` being irrational). Between centres a robot
continues its move whatever it is told. Each deciding robot ranks its 9 moves: when it is given an
int action, that action first, then the others by the cost-to-go of the cell they reach (its distance
field); when it is given 9 scores (e.g. an actor's probabilities), by the scores. Ties either way
(scores within :data:`~sb3_mapf.envs.guides.pibt_kernels.SCORE_TIES` of each other count as tied) are
broken by a hash of robot, move and step. One step of PIBT
(:func:`~sb3_mapf.envs.guides.pibt_kernels.pibt_grid_step`) turns the rankings into grid moves, the
robots in the middle of a move taking part only as holders of their cells. Priorities are PIBT's:
a robot's priority grows by one at each of its decisions off its target and falls back to its
initial tie-breaker ``(N - i) / (N + 1)`` on it.

**Cells held.** Each robot ``i`` holds a *box* ``B_i``: the lattice of the cell centres it may occupy
until its next decision, ``{a}`` at a centre ``a`` or staying, ``{a, b}`` on a straight move from
``a`` to ``b``, the four centres of the square on a diagonal one. Its centre always lies in the
convex hull ``H_i`` of ``B_i`` (a point, a unit segment or a unit square of the lattice of centres).
PIBT claims cells so that a decider's new box holds, besides its own cell, only cells no robot holds
or claims, with one exception, the *follow*: a straight move into the cell of a robot that leaves it
straight in the same step (never a swap: the two would trade cells). A diagonal move needs its target
and both side cells free of walls, robots and claims, and claims its own cell too, so nobody follows
it; a robot asked to make room therefore never leaves diagonally.

**Claim.** Robots that start at cell centres with ``2 r <= 1 / sqrt 2`` and ``1 / max_speed`` an
integer never overlap and never touch a wall under the shield, on any map and with any team.

*Proof.* Invariant: any two robots ``i, j`` either have disjoint boxes, or are in a follow that both
started at the same step (true at the start: all boxes are distinct single centres). A decision keeps
it: a decider's new box meets no other box except in its own cell (which no one else holds: the
invariant) or by a follow; robots that do not decide keep theirs. Both moves of a follow are straight,
start together and take ``m`` steps, so they end together and then hold disjoint single cells.

*Disjoint boxes.* ``H_i`` and ``H_j`` are axis-aligned boxes with corners on the integer lattice of
centres and sides of length 0 or 1, so every lattice point of such a box is one of its corners. If
their projections overlapped on both axes, their intersection would be a lattice box holding a
lattice point, a corner of both: a shared cell. So they are separated by at least 1 on one axis, and
``|p_i - p_j| >= 1 > 2 r`` at every moment.

*A follow* (``i`` enters the cell ``a_j`` that ``j`` leaves, both straight, synchronous): the centre
difference at phase ``s in [0, 1]`` is ``d(s) = D0 + s (D1 - D0)``, ``D0 = a_i - a_j`` a unit vector,
``D1 = b_i - b_j = a_j - b_j`` non-zero (``b_j != a_j``) and ``!= -D0`` (no swap). The same direction
gives ``|d| = 1``; perpendicular moves run along the diagonal of a unit lattice square from one corner
to the next-but-one, at least ``1 / sqrt 2 >= 2 r`` from the origin (the tracking claim of
:mod:`sb3_mapf.planners.tracking` with ``tol = 0``); the opposite direction is the swap, excluded.

*Walls.* A straight move runs between two free centres along a row or column: the robot's square of
half-side ``r < 1/2`` stays inside the two cells. A staircase stays inside the 2x2 square whose four
cells are free (the map's move mask lets a diagonal only where both side cells are free), and the
square of half-side ``r`` around any point of it inside those four cells. Each env step is one straight
action of ``max_speed`` on one axis, so the physics moves it exactly and undoes nothing.
So no disc overlaps another or a wall at any moment, in particular at the step ends where the
physics looks; ``tests/test_pibt_shield.py`` checks it on random maps, teams and scores. Positions
stay multiples of ``max_speed`` from the centres: exact in floating point for ``max_speed = 1/2``,
``1/4``, ..., within rounding (``~1e-15`` cells) otherwise.

Physics that can move a robot off that lattice (``mpe``'s forces, an acceleration limit, an action
delay) or positions seen with noise are refused (:func:`check_pibt_physics`): the claim does not
cover them.

**Communication** (measured in ``infos``: ``shield_messages`` a robot sent and ``shield_decided``, whether
it decided, at each step): see :func:`~sb3_mapf.envs.guides.pibt_kernels.pibt_grid_step`
and docs/ENVIRONMENT.md; every message is between robots within 2 cells (Chebyshev) of each other.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from sb3_mapf.envs.actions import N_ACTIONS
from sb3_mapf.envs.guides import pibt_kernels
from sb3_mapf.envs.world import World


class PhysicsOptions(Protocol):
    """What the shield reads of :class:`sb3_mapf.envs.options.PhysicsOptions` (not imported: the options
    import the guides' choice lists)."""

    model: str
    max_speed: float
    agent_radius: float
    max_accel: float | None
    action_delay: tuple[int, int]
    obs_noise: float


__all__ = ["PibtShield", "check_pibt_physics", "steps_per_cell"]

#: Largest disc radius the claim covers: the perpendicular follow's closest approach is ``1 / sqrt 2``.
MAX_RADIUS = 1.0 / (2.0 * math.sqrt(2.0))


def steps_per_cell(max_speed: float) -> int | None:
    """``1 / max_speed`` when it is an integer (within 1e-9), else ``None``.

    :param max_speed: cells per env step
    """
    m = round(1.0 / max_speed)
    return m if m >= 1 and abs(m * max_speed - 1.0) <= 1e-9 else None


def check_pibt_physics(physics: PhysicsOptions) -> None:
    """Refuse a physics whose robots may leave the lattice of centres the shield's claim needs.

    :param physics: the env's :class:`~sb3_mapf.envs.options.PhysicsOptions`
    :raises ValueError: naming the value and what is allowed
    """
    if physics.model != "rigid":
        raise ValueError(
            "shield='pibt' needs the 'rigid' physics (robots that stop at cell centres), "
            f"got model={physics.model!r}"
        )
    if physics.max_accel is not None:
        raise ValueError(
            f"shield='pibt' needs max_accel=None (moves of whole cells), got {physics.max_accel!r}"
        )
    if physics.action_delay != (0, 0):
        raise ValueError(f"shield='pibt' needs action_delay=0, got {physics.action_delay!r}")
    if physics.obs_noise != 0.0:
        raise ValueError(f"shield='pibt' needs obs_noise=0 (exact positions), got {physics.obs_noise!r}")
    if steps_per_cell(physics.max_speed) is None:
        raise ValueError(
            "shield='pibt' needs 1 / max_speed to be an integer (0.5, 0.25, ...), "
            f"got max_speed={physics.max_speed!r}"
        )
    if physics.agent_radius > MAX_RADIUS:
        raise ValueError(
            f"shield='pibt' needs agent_radius <= 1 / (2 sqrt 2) = {MAX_RADIUS:.4f}, "
            f"got {physics.agent_radius!r}"
        )


class PibtShield:
    """The ``pibt`` shield's state across the steps of an episode: each robot's move and priority, and
    what the last decision cost in messages.

    :param physics: the env's :class:`~sb3_mapf.envs.options.PhysicsOptions` (checked by
        :func:`check_pibt_physics`)
    """

    #: the shield takes per-action scores as well as actions
    scored = True

    def __init__(self, physics: PhysicsOptions) -> None:
        check_pibt_physics(physics)
        self.steps_per_cell = steps_per_cell(physics.max_speed)
        #: ``(N,)`` messages each robot sent at the last step (0 while it is in the middle of a move)
        self.messages = np.zeros(0, dtype=np.int64)
        #: ``(N,)`` which robots decided at the last step (stood at a cell centre before it)
        self.decided = np.zeros(0, dtype=bool)
        #: longest inheritance chain (robots asked to make room one after the other) of the last step
        self.chain = 0
        #: message rounds of the last step (see :func:`~sb3_mapf.envs.guides.pibt_kernels.pibt_grid_step`)
        self.rounds = 0

    def reset(self, world: World) -> None:
        """Start an episode: every robot at the centre of its cell, deciding.

        :param world: the world, just reset
        :raises ValueError: when a robot is not at a cell centre
        """
        n = world.n_agents
        off = np.abs(world.pos - np.floor(world.pos) - 0.5).max(initial=0.0)
        if off > 1e-9:
            raise ValueError(
                f"shield='pibt' needs every robot at a cell centre at reset, one is {off:.3g} off"
            )
        gm = world.grid_map
        self.width = gm.width
        self.cells = np.floor(world.pos).astype(np.int64)
        self.cur = self.cells[:, 1] * gm.width + self.cells[:, 0]
        self.nxt = self.cur.copy()
        self.goal = world.target_cells[:, 1] * gm.width + world.target_cells[:, 0]
        self.base = (n - np.arange(n)) / (n + 1.0)
        self.priority = self.base.copy()
        self.move = np.zeros(n, dtype=np.int64)
        self.left = np.zeros(n, dtype=np.int64)
        self.box = np.full((n, 4), -1, dtype=np.int64)
        self.box[:, 0] = self.cur
        self.free = np.ascontiguousarray(~gm.blocked.reshape(-1))
        self.occ_now = np.full(gm.height * gm.width, -1, dtype=np.int64)
        self.occ_next = self.occ_now.copy()
        self.cand = np.empty((n, N_ACTIONS), dtype=np.int64)
        self.no_scores = np.zeros((n, N_ACTIONS))
        self.messages = np.zeros(n, dtype=np.int64)
        self.decided = np.zeros(n, dtype=bool)
        self.stats = np.zeros(4, dtype=np.int64)
        self.log = np.zeros((0, 2), dtype=np.int64)
        self.chain = self.rounds = 0
        self.clock = 0  # steps of the episode: the salt of the tie-breaking

    def actions(self, world: World, proposed: np.ndarray, scores: np.ndarray | None) -> np.ndarray:
        """The actions the robots execute this step; the robots at a centre decide first.

        :param world: the world before the step
        :param proposed: ``(N,)`` int64 actions, ``-1`` where ``scores`` rank the moves
        :param scores: ``(N, 9)`` float64 per-action scores (``None``: all given as actions)
        :return: ``(N,)`` int64 executed actions
        """
        if scores is None:
            scores = self.no_scores
        out = np.empty(world.n_agents, dtype=np.int64)
        state = (
            self.width, self.goal, self.base, self.priority, self.cur, self.nxt, self.box, self.move,
            self.left, self.cand, self.occ_now, self.occ_next, self.messages, self.log, self.stats,
        )  # fmt: skip
        tables = world.tables
        np.equal(self.left, 0, out=self.decided)  # the kernel starts the deciders' moves: look before
        pibt_kernels.shield_step(
            state, proposed, scores, world.field_moves, tables.cell_index, tables.move_mask, self.free,
            self.steps_per_cell, self.clock, out,
        )  # fmt: skip
        self.clock += 1
        self.chain = int(self.stats[pibt_kernels.STAT_CHAIN])
        self.rounds = int(self.stats[pibt_kernels.STAT_ROUNDS])
        return out

    def add_infos(self, infos: dict[str, dict], agents: list[str]) -> None:
        """Write the last step's ``shield_messages`` and ``shield_decided`` (per robot), ``shield_chain``
        and ``shield_rounds`` into each agent's info.

        :param infos: the step's ``{agent: info}``
        :param agents: the agents in world order
        """
        chain, rounds = self.chain, self.rounds
        for a, sent, decided in zip(agents, self.messages.tolist(), self.decided.tolist(), strict=True):
            info = infos[a]
            info["shield_messages"] = sent
            info["shield_decided"] = decided
            info["shield_chain"] = chain
            info["shield_rounds"] = rounds
