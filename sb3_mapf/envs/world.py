"""Continuous disc physics on an occupancy grid.

Units: positions in grid cells (x right, y up, cell ``(col, row)`` spans
``[col, col + 1) x [row, row + 1)``), speeds in cells per step.

One step, for all agents at once (numpy over agents):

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

from sb3_mapf.envs.actions import ACTION_DIRECTIONS, ACTION_OFFSETS, N_ACTIONS
from sb3_mapf.envs.expert import TargetField, allowed_moves, target_field
from sb3_mapf.envs.maps import GridMap

#: Geometric tolerance (cells): touching is not overlapping.
EPS = 1e-9
#: Half-width of the observation window (9 x 9 cells).
WINDOW_RADIUS = 4
WINDOW_SIZE = 2 * WINDOW_RADIUS + 1
#: Ray length cap (cells) of the personal observation.
RAY_CAP = 4.0

_WIN_DX = np.tile(np.arange(-WINDOW_RADIUS, WINDOW_RADIUS + 1), WINDOW_SIZE)  # column offset of flat window index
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
        windows = np.lib.stride_tricks.sliding_window_view(grid_map.padded(WINDOW_RADIUS), (WINDOW_SIZE, WINDOW_SIZE))
        self.windows = np.ascontiguousarray(windows.reshape(h, w, WINDOW_SIZE * WINDOW_SIZE), dtype=np.float32)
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

    :param grid_map: the map
    :param n_agents: number of agents
    :param max_speed: cells per step, in (0, 1)
    :param agent_radius: disc radius in cells, in (0, 0.5)
    :param goal_tolerance: an agent is on target when its centre is within this many cells of the target centre
    """

    def __init__(
        self, grid_map: GridMap, n_agents: int, max_speed: float, agent_radius: float, goal_tolerance: float
    ) -> None:
        self.n_agents = n_agents
        self.max_speed = float(max_speed)
        self.radius = float(agent_radius)
        self.goal_tolerance = float(goal_tolerance)
        self._moves = ACTION_DIRECTIONS * self.max_speed
        self._eye = np.eye(n_agents, dtype=bool)
        self._arange = np.arange(n_agents)
        self.set_map(grid_map)

    def set_map(self, grid_map: GridMap) -> None:
        self.grid_map = grid_map
        self.tables = map_tables(grid_map)

    # ------------------------------------------------------------------ reset
    def reset(self, starts: np.ndarray, targets: np.ndarray) -> None:
        """Place agents at ``starts`` (``(N, 2)`` positions) with target cells ``targets`` (``(N, 2)`` ints)."""
        n = self.n_agents
        self.pos = np.array(starts, dtype=np.float64).reshape(n, 2)
        self.prev_pos = self.pos.copy()
        self.vel = np.zeros((n, 2))
        self.last_action = np.zeros(n, dtype=np.int64)
        self.target_cells = np.array(targets, dtype=np.int64).reshape(n, 2)
        self.target_pos = self.target_cells + 0.5
        fields: list[TargetField] = [target_field(self.grid_map, tuple(t)) for t in self.target_cells]
        self.fields = fields
        self.field_dist = np.stack([f.distance for f in fields])
        self.field_action = np.stack([f.action for f in fields])
        self.field_nbr = np.stack([f.neighbour_distance for f in fields])
        self.field_path = np.stack([f.path for f in fields])
        self.wall_hit = np.zeros(n, dtype=bool)
        self.agent_hit = np.zeros(n, dtype=bool)
        self._update_geometry()

    # ------------------------------------------------------------------ physics
    def resolve_walls(self, pos: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Move the squares at ``pos`` by ``delta`` per axis, stopping at wall faces.

        :return: new positions ``(M, 2)`` and a bool ``(M,)`` mask of moves a wall shortened
        """
        r = self.radius
        p = self.pad_offset
        padded = self.tables.padded
        x0, y0 = pos[:, 0], pos[:, 1]
        dx, dy = delta[:, 0], delta[:, 1]
        # x pass: rows the square covers at its current y.
        row_lo = np.floor(y0 - r + EPS).astype(np.intp) + p
        row_hi = np.ceil(y0 + r - EPS).astype(np.intp) - 1 + p
        x1 = x0 + dx
        right = dx > 0
        lead = np.where(right, np.ceil(x1 + r - EPS) - 1, np.floor(x1 - r + EPS)).astype(np.intp)
        hit_x = (dx != 0) & (padded[row_lo, lead + p] | padded[row_hi, lead + p])
        x1 = np.where(hit_x, np.where(right, lead - r, lead + 1 + r), x1)
        # y pass: columns the square covers at its new x.
        col_lo = np.floor(x1 - r + EPS).astype(np.intp) + p
        col_hi = np.ceil(x1 + r - EPS).astype(np.intp) - 1 + p
        y1 = y0 + dy
        up = dy > 0
        lead = np.where(up, np.ceil(y1 + r - EPS) - 1, np.floor(y1 - r + EPS)).astype(np.intp)
        hit_y = (dy != 0) & (padded[lead + p, col_lo] | padded[lead + p, col_hi])
        y1 = np.where(hit_y, np.where(up, lead - r, lead + 1 + r), y1)
        return np.stack([x1, y1], axis=1), hit_x | hit_y

    @property
    def pad_offset(self) -> int:
        return self.tables.pad

    def step(self, actions: np.ndarray) -> None:
        """Advance one step with validated int actions ``(N,)``."""
        start = self.pos
        new, self.wall_hit = self.resolve_walls(start, self._moves[actions])
        agent_hit = np.zeros(self.n_agents, dtype=bool)
        if self.n_agents > 1:
            limit = (2.0 * self.radius) ** 2 - EPS
            for _ in range(self.n_agents):
                d = new[:, None, :] - new[None, :, :]
                overlap = (d[..., 0] ** 2 + d[..., 1] ** 2) < limit
                overlap[self._eye] = False
                involved = overlap.any(axis=1)
                if not involved.any():
                    break
                agent_hit |= involved
                new[involved] = start[involved]
        self.agent_hit = agent_hit
        self.prev_pos = start
        self.pos = new
        self.vel = new - start
        self.last_action = actions
        self._update_geometry()

    def _update_geometry(self) -> None:
        """Quantities of the current positions shared by observation and reward."""
        self.cells = np.floor(self.pos).astype(np.intp)
        self.to_target = self.target_pos - self.pos
        self.target_dist = np.hypot(self.to_target[:, 0], self.to_target[:, 1])
        self.on_target = self.target_dist <= self.goal_tolerance
        if self.n_agents > 1:
            self.pair_delta = self.pos[None, :, :] - self.pos[:, None, :]  # [i, j] = p_j - p_i
            self.pair_dist = np.hypot(self.pair_delta[..., 0], self.pair_delta[..., 1])

    # ------------------------------------------------------------------ queries
    def wall_clearance(self) -> np.ndarray:
        """Gap (cells) between each disc and the nearest blocked cell or border within the 9x9 window.

        Walls farther than the window are ignored (``inf`` if none): their gap is over
        ``WINDOW_RADIUS - agent_radius`` cells.
        """
        col, row = self.cells[:, 0], self.cells[:, 1]
        fx = (self.pos[:, 0] - col)[:, None]
        fy = (self.pos[:, 1] - row)[:, None]
        ox = self.tables.win_dx[row, col]
        oy = self.tables.win_dy[row, col]
        gx = np.maximum(np.maximum(ox - fx, fx - ox - 1.0), 0.0)
        gy = np.maximum(np.maximum(oy - fy, fy - oy - 1.0), 0.0)
        d = np.sqrt((gx * gx + gy * gy).min(axis=1))
        return np.where(d > 1e5, np.inf, d - self.radius)

    def ray_distances(self) -> np.ndarray:
        """``(N, 8)`` free distance (cells, capped at ``RAY_CAP``) along the 8 move directions.

        Exact from the agent's centre for the 4 axis directions; for diagonals it is the
        distance to the own cell's edge along the ray plus sqrt 2 per free diagonal cell
        step (no corner cutting), i.e. how far diagonal moves could go.
        """
        col, row = self.cells[:, 0], self.cells[:, 1]
        fx = self.pos[:, 0] - col
        fy = self.pos[:, 1] - row
        ex, wx, ny, sy = 1.0 - fx, fx, 1.0 - fy, fy
        s2 = np.sqrt(2.0)
        edge = np.stack(
            [
                ex,
                np.minimum(ex, ny) * s2,
                ny,
                np.minimum(wx, ny) * s2,
                wx,
                np.minimum(wx, sy) * s2,
                sy,
                np.minimum(ex, sy) * s2,
            ],
            axis=1,
        )
        runs = self.tables.ray_runs[row, col]
        runs = runs * np.array([1.0, s2, 1.0, s2, 1.0, s2, 1.0, s2])
        return np.minimum(edge + runs, RAY_CAP)

    def expert_actions(self) -> np.ndarray:
        """The expert's action for each agent at its current position.

        The grid expert's move from the agent's cell (``TargetField.action``) is used when the
        agent's square can make it; otherwise (the square pokes into a neighbouring row or
        column beside a wall, or the agent is in its target cell but not yet on target) the
        expert picks the action whose wall-resolved result minimises the continuous
        potential ``min_n |p - centre(n)| + distance(n)`` over the cell and its allowed
        neighbours. ``0`` once on target.
        """
        col, row = self.cells[:, 0], self.cells[:, 1]
        idx = self._arange
        act = self.field_action[idx, row, col].astype(np.int64)
        _, blocked = self.resolve_walls(self.pos, self._moves[act])
        at_target_cell = (col == self.target_cells[:, 0]) & (row == self.target_cells[:, 1])
        fallback = (blocked | at_target_cell) & ~self.on_target
        if fallback.any():
            agents = np.nonzero(fallback)[0]
            m = len(agents)
            start = np.repeat(self.pos[agents], N_ACTIONS, axis=0)
            cand, _ = self.resolve_walls(start, np.tile(self._moves, (m, 1)))
            cc = np.floor(cand).astype(np.intp)
            owner = np.repeat(agents, N_ACTIONS)
            nbr = self.field_nbr[owner, cc[:, 1], cc[:, 0]]  # (m*9, 9)
            cx = cc[:, 0:1] + 0.5 + ACTION_OFFSETS[:, 0]
            cy = cc[:, 1:2] + 0.5 + ACTION_OFFSETS[:, 1]
            phi = (np.hypot(cand[:, 0:1] - cx, cand[:, 1:2] - cy) + nbr).min(axis=1).reshape(m, N_ACTIONS)
            act[agents] = np.argmin(phi, axis=1)
        act[self.on_target] = 0
        return act

    def path_to_go(self) -> np.ndarray:
        """Expert path length (cells) from each agent's cell to its target."""
        return self.field_dist[self._arange, self.cells[:, 1], self.cells[:, 0]]
