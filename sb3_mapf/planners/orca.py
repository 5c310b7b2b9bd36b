"""``orca``: each robot follows its own shortest path with ORCA velocities (van den Berg et al. 2011).

The classical decentralized baseline of robotics: every robot wants to go to the next waypoint of
its own shortest path and picks the velocity closest to that among those that avoid every
neighbour for ``time_horizon`` steps, assuming the neighbours take half of the avoidance
(Optimal Reciprocal Collision Avoidance). The velocities come from RVO2 through ``pyrvo``
(PyPI, Apache-2.0), which solves ORCA's 2-D linear program per robot.

* **Waypoint**: the centre of the next cell of the robot's own shortest path from its current
  cell (the env's expert distance field, 8-connected without corner cutting); in its target cell,
  the target centre. Preferred velocity: towards it at ``max_speed`` (slower for the last bit).
* **Walls**: the map's blocked cells and the border are RVO2 polygon obstacles (runs of blocked
  cells per row merged into rectangles), so ORCA's velocities also keep off the walls.
* **Symmetry**: as in RVO2's own examples, each preferred velocity gets a small random turn
  (``jitter`` radians at most, seeded per episode), so that perfectly symmetric meetings do not
  stall with every robot waiting for the others.
* **Discs**: ORCA's radius is the env's plus ``margin``, slack for the mapping below.
* **Mapping to the 9 actions**: speed below ``max_speed / 2`` -> stop; otherwise the move whose
  direction is closest in angle to ORCA's velocity. If a wall would shorten that move (the
  robot knows the map, so this stays decentralized) the next-closest move within 90 degrees that no
  wall shortens is taken, else stop. The env's physics then decides; its collision counts are
  ORCA's (nothing centralized filters them).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyrvo

from sb3_mapf.envs.actions import ACTION_DIRECTIONS, ACTION_OFFSETS, N_ACTIONS
from sb3_mapf.envs.maps import GridMap

__all__ = ["ORCAPolicy", "obstacle_rectangles"]


def obstacle_rectangles(grid_map: GridMap) -> list[tuple[int, int, int, int]]:
    """Blocked cells and a one-cell border as rectangles ``(x0, y0, x1, y1)``, one per row run."""
    padded = grid_map.padded(1)
    rects = []
    for r in range(padded.shape[0]):
        row = padded[r]
        c = 0
        while c < len(row):
            if row[c]:
                start = c
                while c < len(row) and row[c]:
                    c += 1
                rects.append((start - 1, r - 1, c - 1, r))
            else:
                c += 1
    return rects


class ORCAPolicy:
    """Shortest-path waypoints with ORCA velocities, mapped to the env's discrete actions.

    :param time_horizon: steps ahead ORCA keeps robots apart
    :param time_horizon_obst: steps ahead it keeps them off obstacles
    :param neighbour_dist: cells within which other robots are considered
    :param max_neighbours: most robots considered per robot
    :param margin: added to the disc radius in ORCA (cells)
    :param jitter: largest random turn of the preferred velocities (radians)
    :param seed: base seed of the jitter (episode ``s`` draws from ``default_rng([seed, s])``)
    """

    name = "orca"

    def __init__(
        self,
        time_horizon: float = 4.0,
        time_horizon_obst: float = 1.0,
        neighbour_dist: float = 3.0,
        max_neighbours: int = 10,
        margin: float = 0.05,
        jitter: float = 0.1,
        seed: int = 0,
    ) -> None:
        for label, value in (
            ("time_horizon", time_horizon),
            ("time_horizon_obst", time_horizon_obst),
            ("neighbour_dist", neighbour_dist),
        ):
            if not value > 0:
                raise ValueError(f"{label} must be > 0, got {value!r}")
        if int(max_neighbours) < 1 or margin < 0:
            raise ValueError(
                f"max_neighbours must be >= 1 and margin >= 0, got {max_neighbours!r}, {margin!r}"
            )
        self.time_horizon = float(time_horizon)
        self.time_horizon_obst = float(time_horizon_obst)
        self.neighbour_dist = float(neighbour_dist)
        self.max_neighbours = int(max_neighbours)
        self.margin = float(margin)
        self.jitter = float(jitter)
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self.world: Any = None
        self.agents: list[str] = []
        self._sim: Any = None
        self._sim_key: tuple | None = None

    def reset(self, env: Any, seed: int) -> None:
        raw = env.unwrapped if hasattr(env, "unwrapped") else env
        world = getattr(raw, "world", None)
        if world is None:
            raise TypeError(f"orca needs a mapf_v0 env (with .world), got {type(raw).__name__}")
        self.world = world
        self.agents = list(raw.possible_agents)
        self.rng = np.random.default_rng([self.seed, int(seed)])

    def __call__(self, obs: dict[str, np.ndarray]) -> dict[str, int]:
        if self.world is None:
            raise RuntimeError("orca: call reset(env, seed) after env.reset() first")
        actions = self.act(self.world)
        return {a: int(actions[i]) for i, a in enumerate(self.agents) if a in obs}

    def _simulator(self, world: Any) -> Any:
        key = (world.grid_map.key, world.n_agents, world.radius, world.max_speed)
        if self._sim_key != key:
            sim = pyrvo.RVOSimulator()
            sim.set_time_step(1.0)  # velocities in cells per env step
            sim.set_agent_defaults(
                self.neighbour_dist,
                self.max_neighbours,
                self.time_horizon,
                self.time_horizon_obst,
                world.radius + self.margin,
                world.max_speed,
            )
            for x0, y0, x1, y1 in obstacle_rectangles(world.grid_map):
                sim.add_obstacle([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])  # counter-clockwise
            sim.process_obstacles()
            for p in world.pos:
                sim.add_agent((float(p[0]), float(p[1])))
            self._sim, self._sim_key = sim, key
        return self._sim

    def preferred_velocities(self, world: Any) -> np.ndarray:
        """``(N, 2)`` velocity towards each robot's next shortest-path waypoint (0 on target)."""
        cells = world.cells
        waypoint = cells + ACTION_OFFSETS[world.grid_moves()] + 0.5
        in_target = (cells == world.target_cells).all(axis=1)
        waypoint[in_target] = world.target_pos[in_target]
        d = waypoint - world.pos
        norm = np.hypot(d[:, 0], d[:, 1])
        scale = np.where(norm > world.max_speed, world.max_speed / np.maximum(norm, 1e-12), 1.0)
        pref = d * scale[:, None]
        turn = self.rng.uniform(-self.jitter, self.jitter, world.n_agents)
        cos, sin = np.cos(turn), np.sin(turn)
        pref = np.stack([cos * pref[:, 0] - sin * pref[:, 1], sin * pref[:, 0] + cos * pref[:, 1]], axis=1)
        pref[world.on_target] = 0.0
        return pref

    def orca_velocities(self, world: Any) -> np.ndarray:
        """``(N, 2)`` ORCA velocities at the world's state."""
        sim = self._simulator(world)
        pref = self.preferred_velocities(world)
        for i in range(world.n_agents):
            sim.set_agent_position(i, (float(world.pos[i, 0]), float(world.pos[i, 1])))
            sim.set_agent_velocity(i, (float(world.vel[i, 0]), float(world.vel[i, 1])))
            sim.set_agent_pref_velocity(i, (float(pref[i, 0]), float(pref[i, 1])))
        sim.do_step()
        return np.array([sim.get_agent_velocity(i).to_tuple() for i in range(world.n_agents)])

    def act(self, world: Any) -> np.ndarray:
        """``(N,)`` discrete actions from the ORCA velocities (see the module's mapping)."""
        vel = self.orca_velocities(world)
        speed = np.hypot(vel[:, 0], vel[:, 1])
        cos = (vel @ ACTION_DIRECTIONS[1:].T) / np.maximum(speed, 1e-12)[:, None]  # (N, 8)
        n = world.n_agents
        _, hit = world.resolve_walls(
            np.repeat(world.pos, N_ACTIONS - 1, axis=0), np.tile(world.moves[1:], (n, 1))
        )
        cos = np.where(hit.reshape(n, N_ACTIONS - 1), -np.inf, cos)
        best = np.argmax(cos, axis=1)
        ok = (speed >= world.max_speed / 2) & (cos[np.arange(n), best] > 0)
        return np.where(ok, best + 1, 0).astype(np.int64)
