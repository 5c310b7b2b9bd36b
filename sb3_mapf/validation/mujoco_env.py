"""``mapf_v0`` on MuJoCo robots: the env's own bookkeeping, observations and infos, MuJoCo's physics.

:class:`MujocoMAPFEnv` is a :class:`~sb3_mapf.envs.mapf_v0.MAPFParallelEnv` whose world is a
:class:`~sb3_mapf.validation.mujoco_world.MujocoWorld`: the env calls ``world.step`` as always and
reads back positions, displacements, contacts and arrivals, so targets, episode limits, rewards,
infos, the 279-value observations, the actuation delay and the observation noise
(``action_delay``, ``obs_noise``) are exactly the training env's code. Every policy runs on it
unchanged, planners included (they read ``env.unwrapped.world``). ``trajectory()`` gives the true
MuJoCo positions.
"""

from __future__ import annotations

from typing import Any

from sb3_mapf.envs.mapf_v0 import MAPFParallelEnv
from sb3_mapf.validation.mujoco_world import MujocoDynamics, MujocoWorld

__all__ = ["MujocoMAPFEnv"]


class MujocoMAPFEnv(MAPFParallelEnv):
    """The MAPF ParallelEnv simulated by MuJoCo.

    :param dynamics: the robots' dynamics (mass, friction, acceleration and speed limits)
    :param env_kwargs: the ``mapf_v0`` arguments (map, team size, speed, radius, ``dt``, ``cell_size``,
        ``max_accel``, ``action_delay``, ``obs_noise``, ...); ``dt`` is the simulated duration of one
        env step and ``cell_size`` the metres per cell
    """

    metadata = {**MAPFParallelEnv.metadata, "name": "mapf_v0_mujoco"}

    def __init__(self, dynamics: MujocoDynamics | None = None, **env_kwargs: Any) -> None:
        super().__init__(**env_kwargs)
        self.dynamics = dynamics or MujocoDynamics()
        self.world = MujocoWorld(
            self.world.grid_map,
            self.n_agents,
            self.max_speed,
            self.agent_radius,
            self.goal_tolerance,
            cell_size=self.cell_size,
            dt=self.dt,
            dynamics=self.dynamics,
            max_accel=self.max_accel,
            action_delay=self.action_delay,
            obs_noise=self.obs_noise,
        )
