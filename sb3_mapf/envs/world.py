"""Continuous disc physics on an occupancy grid.

Units: positions in grid cells (x right, y up, cell ``(col, row)`` spans
``[col, col + 1) x [row, row + 1)``), speeds in cells per step.

One step, for all agents at once (compiled loops in :mod:`~sb3_mapf.envs.physics.kernels`; an agent meets
only the agents in the cells around its own, through per-cell buckets, so a step costs
O(N x neighbours), not O(N^2)):

1. Each agent's commanded displacement is ``ACTION_DIRECTIONS[a] * max_speed``
   (diagonals normalised, so every move has the same length).
2. **Walls**, resolved per axis (x, then y): against the blocked cells and the map border
   the agent is its bounding square of half-side ``agent_radius``; a move that would make
   the square overlap a blocked cell stops at the wall face. ``max_speed < 1`` and
   ``2 * agent_radius < 1`` mean the leading edge can enter at most one new column/row
   per axis and step, so this check is exact: no tunnelling.
3. **Agents**: a move that would make two discs overlap is undone: every agent involved
   in an overlap goes back to where it started the step, repeated until no disc overlaps
   (start positions never overlap, so this ends within ``N`` rounds).

With the robot dynamics of :mod:`sb3_mapf.envs.dynamics` (all off by default) step 1 changes: the
executed action is the one chosen ``action_delay`` steps ago, and the displacement is that of an
acceleration-limited drive (``max_accel``) starting from the velocity :attr:`World.drive_vel`; a
wall stops the axis it shortens, an undone overlap stops the agent. ``obs_noise`` changes only
what the observations and the guide see (:attr:`World.seen_pos`).

Collisions, one per agent per step at most of each kind: ``wall`` when the agent's
commanded move was shortened by a wall or the border (also when it pushes against a wall
it already touches), ``agent`` when the agent was part of an overlap in step 3 (both the
mover and the agent it would have hit). Invariants: no disc overlaps another, no square
overlaps a blocked cell or leaves the map, positions stay finite.
"""

from __future__ import annotations

import math

import numpy as np

from sb3_mapf.envs import field_kernels
from sb3_mapf.envs.actions import ACTION_DIRECTIONS
from sb3_mapf.envs.dynamics import check_action_delay, check_max_accel, check_obs_noise
from sb3_mapf.envs.expert import FIELD_CACHE, allowed_moves, cell_index, field_nbytes, move_mask
from sb3_mapf.envs.layout import RAY_CAP, WINDOW_RADIUS
from sb3_mapf.envs.maps import GridMap
from sb3_mapf.envs.memory_budget import check_map_fits
from sb3_mapf.envs.physics import drive_kernels, kernels


class MapTables:
    """Per-map lookup tables (built once per map and shared by every world on it).

    About :data:`~sb3_mapf.envs.memory_budget.TABLE_BYTES_PER_CELL` bytes per cell: the window of
    a cell is a slice of the padded grid, not a copy, and ray runs are ``uint8``.

    :param grid_map: the map
    :raises ~sb3_mapf.envs.memory_budget.MapTooLargeError: before allocating anything, when the map
        cannot fit in memory
    """

    def __init__(self, grid_map: GridMap) -> None:
        check_map_memory(grid_map, n_fields=1)
        self.grid_map = grid_map
        h, w = grid_map.height, grid_map.width
        self.pad = WINDOW_RADIUS + 1
        self.padded = grid_map.padded(self.pad)
        # Obstacle window of cell (col, row): windows[row : row + 9, col : col + 9], row 0 = bottom.
        self.windows = grid_map.padded(WINDOW_RADIUS)
        # Distance-field layout: the row of each free cell in a field, and the allowed moves as bits.
        self.cell_index = cell_index(grid_map)
        self.move_mask = move_mask(grid_map)
        # Free run (cells, capped) from each cell along each of the 8 move directions,
        # diagonal steps following the no-corner-cutting rule.
        self.ray_runs = np.empty((h, w, 8), dtype=np.uint8)
        field_kernels.ray_runs(self.move_mask, int(np.ceil(RAY_CAP)) + 1, self.ray_runs)
        self.diag = float(np.hypot(w, h))
        self.size = np.array([w, h], dtype=np.float64)

    @property
    def nbytes(self) -> int:
        """Bytes of the tables (including the map's cached padded grids, masks and index)."""
        arrays = (self.padded, self.windows, self.cell_index, self.move_mask, self.ray_runs)
        return sum(a.nbytes for a in arrays) + allowed_moves(self.grid_map).nbytes


def check_map_memory(grid_map: GridMap, n_fields: int) -> None:
    """Refuse (:class:`MapTooLargeError`) a map whose tables and ``n_fields`` fields cannot fit in memory."""
    free = grid_map.blocked.size - int(np.count_nonzero(grid_map.blocked))  # no temporary array
    check_map_fits(grid_map.name, grid_map.height, grid_map.width, free, n_fields, FIELD_CACHE.max_bytes)


_TABLES: dict[str, MapTables] = {}


def map_tables(grid_map: GridMap) -> MapTables:
    """Cached :class:`MapTables` for ``grid_map``."""
    tables = _TABLES.get(grid_map.key)
    if tables is None:
        tables = _TABLES[grid_map.key] = MapTables(grid_map)
    return tables


class World:
    """State and physics of ``n_agents`` discs on a grid.

    Pairwise work (contacts, the guide's margins, the observation's neighbours) finds the other
    agents through per-cell buckets of the agents' centres, rebuilt in O(N) by each kernel that
    needs them from the positions it is given (so positions set by hand are always seen); teams
    of at most :attr:`pairwise_max_agents` compare all pairs instead, which is cheaper for a few
    agents. Both give the same results, bit for bit.

    :param grid_map: the map
    :param n_agents: number of agents
    :param max_speed: cells per step, in (0, 1)
    :param agent_radius: disc radius in cells, in (0, 0.5)
    :param goal_tolerance: on target = centre within this many cells of the target centre
    :param max_accel: acceleration limit per axis, cells/step^2 (``None``: none), see
        :mod:`~sb3_mapf.envs.dynamics`
    :param action_delay: ``(lo, hi)`` steps of actuation delay; each episode's per-agent delays are
        given to :meth:`reset`
    :param obs_noise: std (cells) of the noise on :attr:`seen_pos`, drawn from :attr:`noise_rng`
    """

    #: Whether this physics lets a disc overlap a wall (soft contacts; a simulator's robots): then what
    #: observations and the guide see is always held out of the walls (:meth:`perceive`), never ``pos``.
    soft_walls: bool = False
    #: Largest team that compares all pairs instead of using the cell buckets (measured crossover).
    pairwise_max_agents: int = 32

    def __init__(
        self,
        grid_map: GridMap,
        n_agents: int,
        max_speed: float,
        agent_radius: float,
        goal_tolerance: float,
        max_accel: float | None = None,
        action_delay: int | tuple[int, int] = 0,
        obs_noise: float = 0.0,
    ) -> None:
        self.n_agents = n_agents
        self.max_speed = float(max_speed)
        self.radius = float(agent_radius)
        self.goal_tolerance = float(goal_tolerance)
        self.max_accel = check_max_accel(max_accel)
        self.action_delay = check_action_delay(action_delay)
        self.obs_noise = check_obs_noise(obs_noise)
        #: the noise's random stream (the env reseeds it every episode from its own)
        self.noise_rng = np.random.default_rng(0)
        self.moves = np.ascontiguousarray(ACTION_DIRECTIONS * self.max_speed)
        self._arange = np.arange(n_agents)
        self.set_map(grid_map)

    def set_map(self, grid_map: GridMap) -> None:
        """Use ``grid_map`` from the next reset on.

        :raises ~sb3_mapf.envs.memory_budget.MapTooLargeError: when the map's tables and the team's
            fields cannot fit in memory
        """
        check_map_memory(grid_map, n_fields=self.n_agents)
        self.grid_map = grid_map
        self.tables = map_tables(grid_map)
        self.field_moves = None
        FIELD_CACHE.reserve(self, self.n_agents * field_nbytes(grid_map))

    @property
    def dynamic(self) -> bool:
        """Whether the drives are acceleration-limited or delayed (then the guide plans with them)."""
        return self.max_accel is not None or self.action_delay[1] > 0

    @property
    def horizon(self) -> int:
        """Steps after which an agent that chooses ``stop`` from now on stands still: its queued
        actions, the one it chooses now, then braking from at most ``max_speed`` per axis."""
        brake = 0 if self.max_accel is None else math.ceil(self.max_speed / self.max_accel)
        return self.action_delay[1] + 1 + brake

    # ------------------------------------------------------------------ reset
    def reset(self, starts: np.ndarray, targets: np.ndarray, delays: np.ndarray | None = None) -> None:
        """Place agents at ``starts`` (``(N, 2)`` positions) with target cells ``targets`` (``(N, 2)``),
        at rest, with ``delays`` ``(N,)`` steps of actuation delay (``None``: the lowest of
        ``action_delay`` for all) and a queue of ``stop`` actions."""
        n = self.n_agents
        self.pos = np.array(starts, dtype=np.float64).reshape(n, 2)
        self.seen_pos = self.pos  # starts are known exactly
        self.vel = np.zeros((n, 2))
        self.drive_vel = np.zeros((n, 2))
        lo, hi = self.action_delay
        self.delays = np.full(n, lo, dtype=np.int64) if delays is None else np.asarray(delays, dtype=np.int64)
        if self.delays.shape != (n,) or ((self.delays < lo) | (self.delays > hi)).any():
            raise ValueError(f"delays must be {n} integers in [{lo}, {hi}], got {delays!r}")
        self.queue = np.zeros((n, hi), dtype=np.int64)
        self._futures = None
        self.last_action = np.zeros(n, dtype=np.int64)
        self.target_cells = np.array(targets, dtype=np.int64).reshape(n, 2)
        self.target_pos = self.target_cells + 0.5
        self._load_fields()
        self.wall_hit = np.zeros(n, dtype=bool)
        self.agent_hit = np.zeros(n, dtype=bool)
        d = self.target_pos - self.pos
        self.on_target = (d * d).sum(axis=1) <= self.goal_tolerance**2
        self._make_buckets()

    def _make_buckets(self) -> None:
        # Scratch space of the cell buckets (see physics.kernels.fill_buckets), sized for this map and team.
        n = self.n_agents
        self.buckets = (
            np.full(self.grid_map.height * self.grid_map.width, -1, dtype=np.int64),
            np.empty(n, dtype=np.int64),
            np.full(n, -1, dtype=np.int64),
        )

    @property
    def pairwise(self) -> bool:
        """Whether this team compares all pairs (see :attr:`pairwise_max_agents`)."""
        return self.n_agents <= self.pairwise_max_agents

    def _load_fields(self) -> None:
        """Copy the agents' distance fields into ``field_moves`` ``(N, F, 2)`` (see
        :class:`~sb3_mapf.envs.expert.TargetField`): the world owns its copy, so the cache may evict
        them, and the array is reused from reset to reset on one map (no second team's worth)."""
        n = self.n_agents
        first = FIELD_CACHE.checkout(self.grid_map, tuple(self.target_cells[0]))
        shape = (n, *first.moves.shape)
        old = self.field_moves
        if old is None or old.shape != shape or old.dtype != first.moves.dtype:
            old = None
            self.field_moves = None  # free the old copy before allocating the new one
            self.field_moves = np.empty(shape, dtype=first.moves.dtype)
        self.field_moves[0] = first.moves
        for i in range(1, n):
            self.field_moves[i] = FIELD_CACHE.checkout(self.grid_map, tuple(self.target_cells[i])).moves

    def __getstate__(self) -> dict:
        # Tables and fields follow from the map and the targets: pickles (env checkpoints) leave them out.
        state = self.__dict__.copy()
        state["field_moves"] = None
        state.pop("tables", None)
        state.pop("buckets", None)  # scratch space, rebuilt for the map and team
        state["_futures"] = None  # a cache of the current state's
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._upgrade()
        self.tables = map_tables(self.grid_map)
        FIELD_CACHE.reserve(self, self.n_agents * field_nbytes(self.grid_map))
        if "target_cells" in state:
            self._load_fields()
            self._make_buckets()

    def _upgrade(self) -> None:
        # Worlds pickled before the robot dynamics existed: the kinematic world they were.
        d = self.__dict__
        d.setdefault("max_accel", None)
        d.setdefault("action_delay", (0, 0))
        d.setdefault("obs_noise", 0.0)
        d.setdefault("noise_rng", np.random.default_rng(0))
        d.setdefault("_futures", None)
        if "pos" in d and "_seen_pos" not in d:
            n = self.n_agents
            self.seen_pos = self.pos
            self.drive_vel = np.zeros((n, 2))
            self.delays = np.zeros(n, dtype=np.int64)
            self.queue = np.zeros((n, 0), dtype=np.int64)

    # ------------------------------------------------------------------ physics

    def resolve_walls(self, pos: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Move squares at ``pos`` by ``delta`` per axis, stopping at wall faces, as a step would
        (the planners' tracking and ORCA predict their moves with it).

        :return: new positions ``(M, 2)`` and a bool ``(M,)`` mask of moves a wall shortened
        """
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        delta = np.ascontiguousarray(delta, dtype=np.float64)
        out = np.empty_like(pos)
        hit = np.empty(len(pos), dtype=bool)
        kernels.resolve_walls(pos, delta, self.tables.padded, self.tables.pad, self.radius, out, hit)
        return out, hit

    def executed_actions(self, actions: np.ndarray) -> np.ndarray:
        """Queue the chosen ``actions`` ``(N,)`` and return those the drives execute this step: agent
        ``i``'s choice of ``delays[i]`` steps ago (``stop`` before the episode had that many), its
        own choice when its delay is 0. The one implementation of the delay (MuJoCo's uses it too)."""
        if self.action_delay[1] == 0:
            return actions
        n = self.n_agents
        # Row i: the queue, then the new choice at column delays[i]; the drive takes column 0 and the
        # rest moves up. Columns past delays[i] are never read.
        line = np.empty((n, self.action_delay[1] + 1), dtype=np.int64)
        line[:, :-1] = self.queue
        line[self._arange, self.delays] = actions
        self.queue = line[:, 1:].copy()
        return line[:, 0].copy()

    @property
    def seen_pos(self) -> np.ndarray:
        """``(N, 2)`` the positions observations and the guide see: :attr:`pos` itself without
        ``obs_noise`` in a world of hard walls (so code that sets ``pos`` moves what is seen too), else
        the last :meth:`perceive` result."""
        return self.pos if self.obs_noise == 0.0 and not self.soft_walls else self._seen_pos

    @seen_pos.setter
    def seen_pos(self, value: np.ndarray) -> None:
        self._seen_pos = value

    def perceive(self) -> np.ndarray:
        """The positions observations and the guide see: :attr:`pos` itself without noise, else ``pos``
        plus Gaussian noise (``obs_noise`` cells per axis), kept where the kernels can hold them:
        moved from the last seen positions by the wall rule (:meth:`resolve_walls`), as every kernel
        assumes that no square overlaps a blocked cell (with :attr:`soft_walls`, also without noise).
        The one implementation of the noise and of that holding."""
        if self.obs_noise == 0.0:
            return self.hold(self.pos) if self.soft_walls else self.pos
        return self.hold(self.pos + self.noise_rng.normal(0.0, self.obs_noise, size=self.pos.shape))

    def hold(self, seen: np.ndarray) -> np.ndarray:
        """``seen`` positions moved out of the walls: from the last :attr:`seen_pos` toward ``seen``
        by the wall rule, so no square overlaps a blocked cell."""
        # the wall rule is exact for moves under one cell per axis (module docstring)
        held, _ = self.resolve_walls(self.seen_pos, np.clip(seen - self.seen_pos, -0.99, 0.99))
        return held

    def step(self, actions: np.ndarray) -> None:
        """Advance one step with validated int64 actions ``(N,)``."""
        executed = self.executed_actions(actions)
        if self.max_accel is None:
            self._physics(executed, self.moves)
            if self.action_delay[1] > 0:
                self.drive_vel = self.vel  # no lag: the drive's velocity is the step's
        else:
            n = self.n_agents
            disp = np.empty((n, 2))
            drive_vel = np.empty((n, 2))
            commands = self.moves[executed]
            drive_kernels.drive_step(self.drive_vel, commands, self.max_accel, disp, drive_vel)
            self._physics(self._arange, disp)  # agent i makes "move" i: its own displacement
            # A wall stops the axis it shortened, an undone overlap the whole drive.
            drive_vel[np.abs(self.vel - disp) > 1e-12] = 0.0
            drive_vel[self.agent_hit] = 0.0
            self.drive_vel = drive_vel
        self.last_action = actions
        self.seen_pos = self.perceive()
        self._futures = None

    def _physics(self, actions: np.ndarray, moves: np.ndarray) -> None:
        n = self.n_agents
        new = np.empty((n, 2))
        vel = np.empty((n, 2))
        wall_hit = np.empty(n, dtype=bool)
        agent_hit = np.empty(n, dtype=bool)
        on_target = np.empty(n, dtype=bool)
        tables = self.tables
        kernels.physics_step(
            self.pos,
            actions,
            moves,
            tables.padded,
            tables.pad,
            self.radius,
            self.target_cells,
            self.goal_tolerance,
            new,
            vel,
            wall_hit,
            agent_hit,
            on_target,
            *self.buckets,
            self.pairwise,
        )
        self.pos = new
        self.vel = vel
        self.wall_hit = wall_hit
        self.agent_hit = agent_hit
        self.on_target = on_target

    # ------------------------------------------------------------------ queries
    @property
    def cells(self) -> np.ndarray:
        """``(N, 2)`` ``(col, row)`` cell of each agent's centre."""
        return np.floor(self.pos).astype(np.intp)

    def futures(self) -> tuple[np.ndarray, np.ndarray]:
        """Each agent's future for each action (see the yield guide,
        :func:`~sb3_mapf.envs.guides.yield_guide.yield_actions`), from where it is seen, its drive
        velocity and its queue: ``(N, 9, horizon, 2)`` step-end positions and an ``(N, 9)`` mask
        of futures a wall shortens. Computed once per state."""
        if self._futures is None:
            n = self.n_agents
            fut = np.empty((n, len(self.moves), self.horizon, 2))
            wall = np.empty((n, len(self.moves)), dtype=bool)
            accel = math.inf if self.max_accel is None else self.max_accel
            tables = self.tables
            drive_kernels.futures(
                np.ascontiguousarray(self.seen_pos),
                np.ascontiguousarray(self.drive_vel, dtype=np.float64),
                self.queue,
                self.delays,
                self.moves,
                accel,
                tables.padded,
                tables.pad,
                self.radius,
                self.horizon,
                fut,
                wall,
            )
            self._futures = fut, wall
        return self._futures

    def acting_positions(self) -> np.ndarray:
        """``(N, 2)``: where each agent will be when the action it chooses now starts to act (after
        its queued actions), as seen; :attr:`seen_pos` without a delay."""
        if self.action_delay[1] == 0:
            return self.seen_pos
        fut, _ = self.futures()
        at = self.seen_pos.copy()
        late = self.delays > 0
        at[late] = fut[late, 0, self.delays[late] - 1]
        return at

    def grid_moves(self) -> np.ndarray:
        """``(N,)`` int64: the first move of each agent's shortest path from the cell its centre is in
        (the grid expert, blind to the others; 0 on the target cell)."""
        out = np.empty(self.n_agents, dtype=np.int64)
        field_kernels.stored_moves_at(self.field_moves, self.tables.cell_index, self.cells, out)
        return out

    def path_to_go(self) -> np.ndarray:
        """Expert path length (cells) from each agent's cell to its target."""
        out = np.empty(self.n_agents)
        field_kernels.field_distances_at(self.field_moves, self.tables.cell_index, self.cells, out)
        return out
