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
from sb3_mapf.envs.actions import ACTION_DIRECTIONS, ACTION_OFFSETS, N_ACTIONS
from sb3_mapf.envs.expert import TargetField, allowed_moves, target_field
from sb3_mapf.envs.layout import RAY_CAP, WINDOW_RADIUS, WINDOW_SIZE
from sb3_mapf.envs.maps import GridMap

#: Back-off weight and range (cells) of the ``yield`` guide (measured in docs/LEARNING.md).
YIELD_BACKOFF = 0.8
YIELD_BACKOFF_RANGE = 2.5

_WIN_DX = np.tile(
    np.arange(-WINDOW_RADIUS, WINDOW_RADIUS + 1), WINDOW_SIZE
)  # column offset of flat window index
_WIN_DY = np.repeat(np.arange(-WINDOW_RADIUS, WINDOW_RADIUS + 1), WINDOW_SIZE)  # row offset (row 0 = bottom)


class MapTables:
    """Per-map lookup tables (built once per map and shared by every world on it).

    :param grid_map: the map
    """

    def __init__(self, grid_map: GridMap) -> None:
        self.grid_map = grid_map
        h, w = grid_map.height, grid_map.width
        self.pad = WINDOW_RADIUS + 1
        self.padded = grid_map.padded(self.pad)
        # Obstacle window around every cell, flattened row-major with row 0 = bottom.
        windows = np.lib.stride_tricks.sliding_window_view(
            grid_map.padded(WINDOW_RADIUS), (WINDOW_SIZE, WINDOW_SIZE)
        )
        self.windows = np.ascontiguousarray(
            windows.reshape(h, w, WINDOW_SIZE * WINDOW_SIZE), dtype=np.float32
        )
        blocked_win = self.windows > 0.5
        # Geometry of the blocked cells of each window for the wall clearance: offsets, with
        # free cells pushed far away so they never win the minimum.
        far = 1e6
        self.win_dx = np.where(blocked_win, _WIN_DX, far).astype(np.float64)
        self.win_dy = np.where(blocked_win, _WIN_DY, far).astype(np.float64)
        # Free run (cells, capped) from each cell along each of the 8 move directions,
        # diagonal steps following the no-corner-cutting rule.
        allowed = allowed_moves(grid_map)
        cap = int(np.ceil(RAY_CAP)) + 1
        runs = np.zeros((h, w, 8), dtype=np.float64)
        rows, cols = np.indices((h, w))
        for a in range(1, N_ACTIONS):
            dx, dy = ACTION_OFFSETS[a]
            r, c = rows.copy(), cols.copy()
            alive = allowed[0].copy()
            for _ in range(cap):
                ok = alive & allowed[a, np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)]
                runs[:, :, a - 1] += ok
                alive = ok
                r = r + dy
                c = c + dx
        self.ray_runs = runs
        self.diag = float(np.hypot(w, h))
        self.size = np.array([w, h], dtype=np.float64)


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
        self.grid_map = grid_map
        self.tables = map_tables(grid_map)

    # ------------------------------------------------------------------ reset
    def reset(self, starts: np.ndarray, targets: np.ndarray) -> None:
        """Place agents at ``starts`` (``(N, 2)`` positions) with target cells ``targets`` (``(N, 2)``)."""
        n = self.n_agents
        self.pos = np.array(starts, dtype=np.float64).reshape(n, 2)
        self.vel = np.zeros((n, 2))
        self.last_action = np.zeros(n, dtype=np.int64)
        self.target_cells = np.array(targets, dtype=np.int64).reshape(n, 2)
        self.target_pos = self.target_cells + 0.5
        fields: list[TargetField] = [target_field(self.grid_map, tuple(t)) for t in self.target_cells]
        self.field_dist = np.stack([f.distance for f in fields])
        self.field_action = np.stack([f.action for f in fields])
        self.field_nbr = np.stack([f.neighbour_distance for f in fields])
        self.field_path = np.stack([f.path for f in fields])
        self.wall_hit = np.zeros(n, dtype=bool)
        self.agent_hit = np.zeros(n, dtype=bool)
        d = self.target_pos - self.pos
        self.on_target = (d * d).sum(axis=1) <= self.goal_tolerance**2
        # Scratch space of the cell buckets (see _kernels.fill_buckets), sized for this map and team.
        self.buckets = (
            np.full(self.grid_map.height * self.grid_map.width, -1, dtype=np.int64),
            np.empty(n, dtype=np.int64),
            np.full(n, -1, dtype=np.int64),
        )

    @property
    def pairwise(self) -> bool:
        """Whether this team compares all pairs (see :attr:`pairwise_max_agents`)."""
        return self.n_agents <= self.pairwise_max_agents

    # ------------------------------------------------------------------ physics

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
            self.field_action,
            self.field_nbr,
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
            self.field_nbr,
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

    def path_to_go(self) -> np.ndarray:
        """Expert path length (cells) from each agent's cell to its target."""
        cells = self.cells
        return self.field_dist[self._arange, cells[:, 1], cells[:, 0]]
