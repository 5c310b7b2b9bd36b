"""The env's :class:`~sb3_mapf.envs.world.World` with its physics replaced by MuJoCo.

Everything that is not physics (the distance fields, the guide, the observations, the bookkeeping of
``mapf_v0``) is the training world's own code, run on the state MuJoCo produces. One env step:

1. **Command** (what a robot driver does with the env's action ``a``): the velocity set-point
   ``ACTION_DIRECTIONS[a] * max_speed * cell_size / dt`` m/s (cells per env step turned into metres
   per second; diagonals have the same speed as the axes), shortened to ``speed_limit`` when that is
   lower, sent to the two drives of the robot and held for the whole env step. With an actuation
   delay of ``d`` steps the robot executes the action its policy chose ``d`` steps ago (``stop`` at
   the start of an episode).
2. **Physics**: ``substeps`` MuJoCo steps of ``dt / substeps`` seconds; each drive pushes with
   ``kv * (v_set - v)`` N, at most ``mass * max_accel`` N beyond floor friction, so a robot needs
   ``v / max_accel`` seconds to reach its set-point and the same to stop.
3. **State back to the world**: ``pos`` = the robots' MuJoCo positions in cells, ``vel`` = the
   displacement of this step (cells), ``on_target`` from the goal tolerance, ``last_action`` = the
   policy's actions; ``wall_hit`` / ``agent_hit`` = the robot touched a wall / another robot in some
   substep (``data.contact``: one per agent per step at most of each kind, like the env's counters).
4. **Perception**: the position the world holds (what observations, the guide and planners see) is
   the true one, plus Gaussian noise with ``obs_noise > 0`` (std in cells, per axis), then moved out of
   the walls by the training world's own wall rule (:meth:`World.resolve_walls` from the last held
   position): the env's kernels assume that no robot's square overlaps a blocked cell, and a disc in a
   corner's rounded-off part (up to ``r (sqrt 2 - 1)`` cells from where the square would stop) or a
   noisy estimate can break that. Starts are known exactly, so the reset state is noise-free. The
   true positions stay in :attr:`MujocoWorld.true_pos` and drive every metric (arrivals, contacts,
   path length, the picture) except the reward's distance term.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sb3_mapf.envs.actions import ACTION_DIRECTIONS
from sb3_mapf.envs.maps import GridMap
from sb3_mapf.envs.world import World
from sb3_mapf.validation.mjcf import RobotModel, build_mjcf

__all__ = ["MujocoDynamics", "MujocoWorld", "import_mujoco"]

INSTALL_HINT = "the MuJoCo engine needs the optional package: pip install 'sb3-mapf[mujoco]' (mujoco>=3.2,<4)"


def import_mujoco():
    """The ``mujoco`` module, or an ``ImportError`` that says how to install it."""
    try:
        import mujoco
    except ImportError as exc:
        raise ImportError(INSTALL_HINT) from exc
    if not hasattr(mujoco, "MjModel"):  # the engine-less placeholder wheels of mujoco>=4
        raise ImportError(
            f"this 'mujoco' ({getattr(mujoco, '__version__', '?')}) has no engine; {INSTALL_HINT}"
        )
    return mujoco


@dataclass(frozen=True)
class MujocoDynamics:
    """What the robots are like, beyond the env's geometry and speed.

    :param max_accel: acceleration limit per axis, m/s^2; ``None``: the commanded speed is reached in
        :attr:`DEFAULT_ACCEL_STEPS` env steps (1 000 m/s^2 at the env's defaults); ``math.inf``: no
        force limit (the drive tracks its set-point within its gain's time constant)
    :param speed_limit: the largest speed the driver accepts, m/s (``None``: the commanded speed)
    :param delay: actuation delay, env steps (an integer >= 0)
    :param obs_noise: std of the position noise in the observations, cells (>= 0)
    :param substeps: MuJoCo steps per env step (>= 1)
    :param mass: robot mass, kg
    :param floor_friction: Coulomb friction coefficient against the floor
    :param contact_friction: sliding friction of robot-robot and robot-wall contacts
    :param tracking_time: time constant of the drive's velocity loop, in env steps (``kv = mass / tau``)
    :param seed: base seed of the observation noise (episode with reset seed ``s``: ``[seed, s]``)
    """

    #: env steps from rest to the commanded speed of the default acceleration limit
    DEFAULT_ACCEL_STEPS = 0.5

    max_accel: float | None = None
    speed_limit: float | None = None
    delay: int = 0
    obs_noise: float = 0.0
    substeps: int = 10
    mass: float = 1.0
    floor_friction: float = 0.5
    contact_friction: float = 0.5
    tracking_time: float = 0.05
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("max_accel", "speed_limit"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float)) and value > 0):
                raise ValueError(f"{name} must be None or a positive number (inf allowed), got {value!r}")
        if isinstance(self.delay, bool) or not isinstance(self.delay, int) or self.delay < 0:
            raise ValueError(f"delay must be an integer number of env steps >= 0, got {self.delay!r}")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps!r}")
        for name in ("obs_noise", "floor_friction", "contact_friction"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 <= value < math.inf):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        for name in ("mass", "tracking_time"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 < value < math.inf):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")

    def accel(self, speed: float, dt: float) -> float:
        """The acceleration limit in m/s^2 for a commanded ``speed`` (m/s) and env step ``dt`` (s)."""
        if self.max_accel is None:
            return speed / (self.DEFAULT_ACCEL_STEPS * dt)
        return float(self.max_accel)


class MujocoWorld(World):
    """A :class:`~sb3_mapf.envs.world.World` whose ``step`` is simulated by MuJoCo (module docstring).

    :param grid_map: the map
    :param n_agents: number of robots
    :param max_speed: cells per env step (the command's size)
    :param agent_radius: robot radius, cells
    :param goal_tolerance: on target = centre within this many cells of the target centre
    :param cell_size: metres per cell
    :param dt: seconds per env step
    :param dynamics: the robots' dynamics, delay and noise
    """

    def __init__(
        self,
        grid_map: GridMap,
        n_agents: int,
        max_speed: float,
        agent_radius: float,
        goal_tolerance: float,
        cell_size: float,
        dt: float,
        dynamics: MujocoDynamics | None = None,
    ) -> None:
        self.mujoco = import_mujoco()
        self.cell_size = float(cell_size)
        self.dt = float(dt)
        self.dynamics = dynamics or MujocoDynamics()
        self.speed = max_speed * self.cell_size / self.dt  # m/s of a full move
        self._noise_rng = np.random.default_rng(self.dynamics.seed)
        # set_map (called by World.__init__) builds the MuJoCo model, which needs the radius
        self.radius = float(agent_radius)
        super().__init__(grid_map, n_agents, max_speed, agent_radius, goal_tolerance)

    # ------------------------------------------------------------------ model
    def robot_model(self) -> RobotModel:
        """The MJCF constants of these robots."""
        dyn = self.dynamics
        timestep = self.dt / dyn.substeps
        return RobotModel(
            cell_size=self.cell_size,
            radius=self.radius * self.cell_size,
            timestep=timestep,
            mass=dyn.mass,
            max_accel=dyn.accel(self.speed, self.dt),
            floor_friction=dyn.floor_friction,
            contact_friction=dyn.contact_friction,
            kv=dyn.mass / (dyn.tracking_time * self.dt),
        )

    def set_map(self, grid_map: GridMap) -> None:
        super().set_map(grid_map)
        mj = self.mujoco
        self.mjcf = build_mjcf(grid_map, self.n_agents, self.robot_model())
        self.model = mj.MjModel.from_xml_string(self.mjcf)
        self.data = mj.MjData(self.model)
        # geom id -> robot index, -1 for walls (the floor never touches anything)
        self._geom_robot = np.full(self.model.ngeom, -2, dtype=np.int64)
        for i in range(self.n_agents):
            self._geom_robot[mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_GEOM, f"robot_{i}")] = i
        for g in range(self.model.ngeom):
            name = mj.mj_id2name(self.model, mj.mjtObj.mjOBJ_GEOM, g) or ""
            if name.startswith("wall_"):
                self._geom_robot[g] = -1
        # qpos / qvel layout: joints robot_i_x, robot_i_y in body order
        joint = mj.mjtObj.mjOBJ_JOINT
        self._qadr = np.array(
            [
                [self.model.jnt_qposadr[mj.mj_name2id(self.model, joint, f"robot_{i}_{a}")] for a in "xy"]
                for i in range(self.n_agents)
            ]
        )

    def seed_noise(self, seed: int | None) -> None:
        """Restart the observation noise for the episode of reset seed ``seed`` (``None``: continue)."""
        if seed is not None:
            self._noise_rng = np.random.default_rng([self.dynamics.seed, int(seed)])

    # ------------------------------------------------------------------ reset / step
    def reset(self, starts: np.ndarray, targets: np.ndarray) -> None:
        super().reset(starts, targets)
        mj = self.mujoco
        mj.mj_resetData(self.model, self.data)
        self.data.qpos[self._qadr] = self.pos * self.cell_size
        mj.mj_forward(self.model, self.data)
        self.true_pos = self.pos.copy()
        self.true_history = [self.true_pos.copy()]
        self._pending = deque(np.zeros(self.n_agents, dtype=np.int64) for _ in range(self.dynamics.delay))

    def set_points(self, actions: np.ndarray) -> np.ndarray:
        """``(N, 2)`` velocity set-points, m/s, of the executed actions (the driver's mapping)."""
        v = ACTION_DIRECTIONS[actions] * self.speed
        limit = self.dynamics.speed_limit
        if limit is not None and limit < self.speed:
            v = v * (limit / self.speed)  # every move has the same length, so one factor shortens all
        return v

    def step(self, actions: np.ndarray) -> None:
        mj, model, data = self.mujoco, self.model, self.data
        n = self.n_agents
        self._pending.append(np.asarray(actions, dtype=np.int64).copy())
        executed = self._pending.popleft()
        data.ctrl[:] = self.set_points(executed).reshape(-1)
        wall_hit = np.zeros(n, dtype=bool)
        agent_hit = np.zeros(n, dtype=bool)
        geom_robot = self._geom_robot
        for _ in range(self.dynamics.substeps):
            mj.mj_step(model, data)
            if data.ncon:
                contact = data.contact
                touching = contact.dist <= 0.0
                a = geom_robot[contact.geom1[touching]]
                b = geom_robot[contact.geom2[touching]]
                robot_robot = (a >= 0) & (b >= 0)
                agent_hit[a[robot_robot]] = True
                agent_hit[b[robot_robot]] = True
                wall_hit[a[(a >= 0) & (b == -1)]] = True
                wall_hit[b[(b >= 0) & (a == -1)]] = True
        new = data.qpos[self._qadr] / self.cell_size
        self.vel = new - self.true_pos
        self.true_pos = new
        self.true_history.append(new.copy())
        d = self.target_pos - new
        self.on_target = (d * d).sum(axis=1) <= self.goal_tolerance**2
        self.wall_hit = wall_hit
        self.agent_hit = agent_hit
        self.last_action = np.asarray(actions, dtype=np.int64)
        self.pos = self.perceive(new)

    def perceive(self, true_pos: np.ndarray) -> np.ndarray:
        """The positions the robots observe: ``true_pos`` plus the observation noise, kept where the
        training world's kernels can hold them (module docstring)."""
        sigma = self.dynamics.obs_noise
        seen = true_pos
        if sigma > 0:
            seen = true_pos + self._noise_rng.normal(0.0, sigma, size=true_pos.shape)
        # the wall rule is exact for moves under one cell per axis (World's docstring)
        delta = np.clip(seen - self.pos, -0.99, 0.99)
        held, _ = self.resolve_walls(self.pos, delta)
        return held
