"""Continuous disc physics on an occupancy grid.

Units: positions in grid cells (x right, y up, cell ``(col, row)`` spans
``[col, col + 1) x [row, row + 1)``), speeds in cells per step.

One step, for all agents at once (compiled loops in :mod:`~sb3_mapf.envs._kernels`; an agent meets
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

Collisions, one per agent per step at most of each kind: ``wall`` when the agent's
commanded move was shortened by a wall or the border (also when it pushes against a wall
it already touches), ``agent`` when the agent was part of an overlap in step 3 (both the
mover and the agent it would have hit). Invariants: no disc overlaps another, no square
overlaps a blocked cell or leaves the map, positions stay finite.
"""

from __future__ import annotations

import numpy as np

from sb3_mapf.envs import _kernels
from sb3_mapf.envs.actions import ACTION_DIRECTIONS, ACTION_OFFSETS
from sb3_mapf.envs.expert import FIELD_CACHE, allowed_moves, cell_index, field_nbytes, move_mask
from sb3_mapf.envs.layout import RAY_CAP, WINDOW_RADIUS
from sb3_mapf.envs.maps import GridMap
from sb3_mapf.envs.memory_budget import check_map_fits

#: Back-off weight and range (cells) of the ``yield`` guide (measured in docs/LEARNING.md).
YIELD_BACKOFF = 0.8
YIELD_BACKOFF_RANGE = 2.5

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
        _kernels.ray_runs(self.move_mask, int(np.ceil(RAY_CAP)) + 1, self.ray_runs)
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
    """

    #: Largest team that compares all pairs instead of using the cell buckets (measured crossover).
    pairwise_max_agents: int = 32

    def __init__(
        self, grid_map: GridMap, n_agents: int, max_speed: float, agent_radius: float, goal_tolerance: float
    ) -> None:
        self.n_agents = n_agents
        self.max_speed = float(max_speed)
        self.radius = float(agent_radius)
        self.goal_tolerance = float(goal_tolerance)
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

    # ------------------------------------------------------------------ reset
    def reset(self, starts: np.ndarray, targets: np.ndarray) -> None:
        """Place agents at ``starts`` (``(N, 2)`` positions) with target cells ``targets`` (``(N, 2)``)."""
        n = self.n_agents
        self.pos = np.array(starts, dtype=np.float64).reshape(n, 2)
        self.vel = np.zeros((n, 2))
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
        # Scratch space of the cell buckets (see _kernels.fill_buckets), sized for this map and team.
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
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.tables = map_tables(self.grid_map)
        FIELD_CACHE.reserve(self, self.n_agents * field_nbytes(self.grid_map))
        if "target_cells" in state:
            self._load_fields()
            self._make_buckets()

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
        _kernels.resolve_walls(pos, delta, self.tables.padded, self.tables.pad, self.radius, out, hit)
        return out, hit

    def step(self, actions: np.ndarray) -> None:
        """Advance one step with validated int64 actions ``(N,)``."""
        n = self.n_agents
        new = np.empty((n, 2))
        vel = np.empty((n, 2))
        wall_hit = np.empty(n, dtype=bool)
        agent_hit = np.empty(n, dtype=bool)
        on_target = np.empty(n, dtype=bool)
        tables = self.tables
        _kernels.physics_step(
            self.pos,
            actions,
            self.moves,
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
        self.last_action = actions

    # ------------------------------------------------------------------ queries
    @property
    def cells(self) -> np.ndarray:
        """``(N, 2)`` ``(col, row)`` cell of each agent's centre."""
        return np.floor(self.pos).astype(np.intp)

    def expert_actions(self) -> np.ndarray:
        """The expert's action for each agent at its current position.

        The grid expert's move from the agent's cell (``TargetField.action``) when the agent's
        square can make it. Otherwise (the square pokes into a neighbouring row or column
        beside a wall, or the agent is in its target cell but not yet on target) the action
        whose wall-resolved result minimises the continuous potential
        ``min_n |p - centre(n)| + distance(n)`` over the cell and its allowed neighbours
        (ties: lowest action index), among the moves no wall shortens; a wall-sliding move
        only when no free move makes progress. ``0`` once on target.
        """
        out = np.empty(self.n_agents, dtype=np.int64)
        tables = self.tables
        _kernels.expert_actions(
            self.pos,
            self.target_cells,
            self.on_target,
            self.field_moves,
            tables.cell_index,
            tables.move_mask,
            ACTION_OFFSETS,
            self.moves,
            tables.padded,
            tables.pad,
            self.radius,
            out,
        )
        return out

    def yield_actions(
        self, expert: np.ndarray, backoff: float = YIELD_BACKOFF, backoff_range: float = YIELD_BACKOFF_RANGE
    ) -> np.ndarray:
        """The expert's moves made safe against the other agents each agent sees (the ``yield`` guide).

        A decentralized rule: agent ``i`` uses only its own expert move and distance field and the
        positions and last displacements of the agents inside its 9x9 window, all of which its
        observation holds. Pairs are ranked by position (the one further right, then further up,
        has priority), which both agents of a pair see alike. Agent ``i`` may end its step at
        ``p'`` only if no wall shortens the move and, for every visible agent ``j`` at ``p_j``,
        ``|p' - p_j| >= 2 r + m`` with ``m = max_speed`` when ``j`` has priority and moved last step
        (it may come closer by that much) or when ``j`` does not and ``i`` itself stood still
        (a restarting agent gives way), else ``m = 0``. Staying is always allowed. If every agent
        follows the rule no two discs ever overlap (the pair cases are checked in the tests), so
        there is no collision of any kind. An agent takes its expert move when that is allowed;
        otherwise the allowed move (or stay) of least potential ``min_n |p' - centre(n)| + distance(n)``
        where an off-target agent subtracts ``backoff`` x the distance from ``p'`` to the nearest
        agent of priority within ``backoff_range`` cells, so that in a head-on meeting the lower
        one backs out of the way instead of both waiting for ever.

        :param expert: ``(N,)`` the expert actions at the current positions (:meth:`expert_actions`)
        :param backoff: weight of the back-off term (0 turns it off)
        :param backoff_range: cells within which an agent of priority counts for the back-off term
        :return: ``(N,)`` int64 actions
        """
        out = np.empty(self.n_agents, dtype=np.int64)
        tables = self.tables
        _kernels.yield_actions(
            self.pos,
            self.vel,
            self.on_target,
            np.ascontiguousarray(expert, dtype=np.int64),
            self.field_moves,
            tables.cell_index,
            tables.move_mask,
            ACTION_OFFSETS,
            self.moves,
            tables.padded,
            tables.pad,
            self.radius,
            self.max_speed,
            float(backoff),
            float(backoff_range),
            *self.buckets,
            self.pairwise,
            out,
        )
        return out

    def grid_moves(self) -> np.ndarray:
        """``(N,)`` int64: the first move of each agent's shortest path from the cell its centre is in
        (the grid expert, blind to the others; 0 on the target cell)."""
        out = np.empty(self.n_agents, dtype=np.int64)
        _kernels.stored_moves_at(self.field_moves, self.tables.cell_index, self.cells, out)
        return out

    def path_to_go(self) -> np.ndarray:
        """Expert path length (cells) from each agent's cell to its target."""
        out = np.empty(self.n_agents)
        _kernels.field_distances_at(self.field_moves, self.tables.cell_index, self.cells, out)
        return out
