"""The env's :class:`~sb3_mapf.envs.world.World` with its physics replaced by MuJoCo.

Everything that is not physics (the distance fields, the guide, the observations, the bookkeeping of
``mapf_v0``, the actuation delay and the observation noise of :mod:`sb3_mapf.envs.dynamics`) is the
training world's own code, run on the state MuJoCo produces. One env step:

1. **Command** (what a robot driver does with the env's action ``a``): the velocity set-point
   ``ACTION_DIRECTIONS[a] * max_speed * cell_size / dt`` m/s (cells per env step turned into metres
   per second; diagonals have the same speed as the axes), shortened to ``speed_limit`` when that is
   lower, sent to the two drives of the robot and held for the whole env step. The action is the
   one the world's delay executes (:meth:`World.executed_actions`: the env's ``action_delay``).
2. **Physics**: ``substeps`` MuJoCo steps of ``dt / substeps`` seconds; each drive pushes with
   ``kv * (v_set - v)`` N, at most ``mass * max_accel`` N beyond floor friction, so a robot needs
   ``v / max_accel`` seconds to reach its set-point and the same to stop.
3. **State back to the world**: ``pos`` = the robots' MuJoCo positions in cells, ``vel`` = the
   displacement of this step (cells), ``drive_vel`` = the MuJoCo velocity in cells per env step,
   ``on_target`` from the goal tolerance, ``last_action`` = the policy's actions; ``wall_hit`` /
   ``agent_hit`` = the robot touched a wall / another robot in some substep (``data.contact``: one
   per agent per step at most of each kind, like the env's counters).
4. **Perception**: ``seen_pos`` (what observations, the guide and planners' inputs see) is ``pos``
   plus the env's ``obs_noise`` (:meth:`World.perceive`), always moved out of the walls by the
   training world's own wall rule (:meth:`World.hold`): the env's kernels assume that no robot's
   square overlaps a blocked cell, and a disc in a corner's rounded-off part (up to
   ``r (sqrt 2 - 1)`` cells from where the square would stop) can break that even without noise.
   Starts are known exactly. The true positions drive every metric, reward and picture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_mapf.envs.actions import ACTION_DIRECTIONS
from sb3_mapf.envs.dynamics import accel_si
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
    """What the robots are like, beyond the env's geometry, speed, delay and noise.

    :param max_accel: acceleration limit per axis, m/s^2; ``None``: the env's ``max_accel`` (converted,
        :func:`~sb3_mapf.envs.dynamics.accel_si`) when it has one, else the commanded speed reached in
        :attr:`DEFAULT_ACCEL_STEPS` env steps (1 000 m/s^2 at the env's defaults); ``math.inf``: no
        force limit (the drive tracks its set-point within its gain's time constant)
    :param speed_limit: the largest speed the driver accepts, m/s (``None``: the commanded speed)
    :param substeps: MuJoCo steps per env step (>= 1)
    :param mass: robot mass, kg
    :param floor_friction: Coulomb friction coefficient against the floor
    :param contact_friction: sliding friction of robot-robot and robot-wall contacts
    :param tracking_time: time constant of the drive's velocity loop, in env steps (``kv = mass / tau``)
    """

    #: env steps from rest to the commanded speed of the default acceleration limit
    DEFAULT_ACCEL_STEPS = 0.5

    max_accel: float | None = None
    speed_limit: float | None = None
    substeps: int = 10
    mass: float = 1.0
    floor_friction: float = 0.5
    contact_friction: float = 0.5
    tracking_time: float = 0.05

    def __post_init__(self) -> None:
        for name in ("max_accel", "speed_limit"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float)) and value > 0):
                raise ValueError(f"{name} must be None or a positive number (inf allowed), got {value!r}")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps!r}")
        for name in ("floor_friction", "contact_friction"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 <= value < math.inf):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        for name in ("mass", "tracking_time"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 < value < math.inf):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")

    def accel(self, speed: float, dt: float, cell_size: float, env_accel: float | None = None) -> float:
        """The acceleration limit in m/s^2 for a commanded ``speed`` (m/s), env step ``dt`` (s),
        ``cell_size`` (m) and the env's ``max_accel`` ``env_accel`` (cells/step^2, ``None``: none)."""
        if self.max_accel is not None:
            return float(self.max_accel)
        if env_accel is not None:
            return accel_si(env_accel, cell_size, dt)
        return speed / (self.DEFAULT_ACCEL_STEPS * dt)


class MujocoWorld(World):
    """A :class:`~sb3_mapf.envs.world.World` whose ``step`` is simulated by MuJoCo (module docstring).

    :param grid_map: the map
    :param n_agents: number of robots
    :param max_speed: cells per env step (the command's size)
    :param agent_radius: robot radius, cells
    :param goal_tolerance: on target = centre within this many cells of the target centre
    :param cell_size: metres per cell
    :param dt: seconds per env step
    :param dynamics: the robots' dynamics
    :param world_kwargs: the training world's dynamics options (``max_accel``, ``action_delay``,
        ``obs_noise``): the delay and the noise act as in the training world, and the guide plans
        with ``max_accel``
    """

    # robots of a simulator may touch into a wall: what is seen is held out (module docstring, 4.)
    soft_walls = True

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
        **world_kwargs: Any,
    ) -> None:
        self.mujoco = import_mujoco()
        self.cell_size = float(cell_size)
        self.dt = float(dt)
        self.dynamics = dynamics or MujocoDynamics()
        self.speed = max_speed * self.cell_size / self.dt  # m/s of a full move
        # set_map (called by World.__init__) builds the MuJoCo model, which needs the radius
        self.radius = float(agent_radius)
        super().__init__(grid_map, n_agents, max_speed, agent_radius, goal_tolerance, **world_kwargs)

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
            max_accel=dyn.accel(self.speed, self.dt, self.cell_size, self.max_accel),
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
        ids = np.array(
            [[mj.mj_name2id(self.model, joint, f"robot_{i}_{a}") for a in "xy"] for i in range(self.n_agents)]
        )
        self._qadr = self.model.jnt_qposadr[ids]
        self._vadr = self.model.jnt_dofadr[ids]

    # ------------------------------------------------------------------ reset / step
    def reset(self, starts: np.ndarray, targets: np.ndarray, delays: np.ndarray | None = None) -> None:
        super().reset(starts, targets, delays)
        mj = self.mujoco
        mj.mj_resetData(self.model, self.data)
        self.data.qpos[self._qadr] = self.pos * self.cell_size
        mj.mj_forward(self.model, self.data)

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
        data.ctrl[:] = self.set_points(self.executed_actions(actions)).reshape(-1)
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
        self.vel = new - self.pos
        self.pos = new
        self.drive_vel = data.qvel[self._vadr] * (self.dt / self.cell_size)
        d = self.target_pos - new
        self.on_target = (d * d).sum(axis=1) <= self.goal_tolerance**2
        self.wall_hit = wall_hit
        self.agent_hit = agent_hit
        self.last_action = np.asarray(actions, dtype=np.int64)
        self.seen_pos = self.perceive()
        self._futures = None
