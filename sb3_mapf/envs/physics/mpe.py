"""The particle environment's physics (``PhysicsOptions(model="mpe")``): OpenAI's multi-agent particle
environment (MPE) engine on the occupancy grid.

The reference is MPE's ``core.py`` (``World.step``, ``apply_action_force``, ``apply_environment_force``,
``integrate_state``, ``get_collision_force``) and ``simple_env.py`` (``_set_action``); it is not
imported. One decision, for every disc at once (compiled in :mod:`~sb3_mapf.envs.physics.mpe_kernels`),
is :attr:`MPEConstants.substeps` of MPE's integration steps, each:

1. **Forces** at the positions the step starts from: the action's force ``u = direction * sensitivity``
   (the nine actions of :mod:`~sb3_mapf.envs.actions`, diagonals normalised), plus MPE's soft contact
   force of every overlapping (or nearly touching) pair of discs and of every blocked cell a disc
   touches: ``penetration = k * log(1 + exp(-(dist - dist_min) / k))`` with ``k = contact_margin``,
   ``force = contact_force * delta_pos / dist * penetration``, equal and opposite between two discs
   (``dist_min = 2 * radius``). A blocked cell (and the outside of the map) is a static body: ``delta_pos``
   runs from the cell's nearest point to the disc centre, ``dist_min = radius``, only the disc moves.
   Each disc sums its forces as MPE does: its action, then the other discs in index order, then the
   blocked cells.
2. **Integration**, MPE's ``integrate_state`` in its order: ``p += v * dt`` (the velocity the step starts
   with), ``v *= 1 - damping``, ``v += force / mass * dt``, then ``|v|`` capped at the env's ``max_speed``.

Units: lengths in cells (1 MPE distance unit = 1 cell, so MPE's disc sizes 0.05-0.15 and contact margin
keep their scale against a disc of radius 0.3), MPE time units (``dt = 0.1`` per integration step), mass 1.
One decision is one MPE ``world.step`` (MPE's env steps its world once per env step), i.e. 0.1 MPE time
units, reported as the env's ``PhysicsOptions.dt`` (0.01 s, the paper's step): the mapping only scales
reported times. ``max_speed`` (cells per decision) caps MPE's velocity at ``max_speed / (substeps * dt)``
cells per time unit. Free of contacts, a held action's speed tends to ``sensitivity * dt / (mass *
damping)`` = 2 cells per time unit = 0.2 cells per decision (under the default cap of 0.5).

Two additions MPE has no need of, both documented in :class:`MPEConstants`: a contact whose gap is past
746 margins is skipped (its softplus is exactly 0.0 in float64, so nothing changes, and the cell buckets
give the all-pairs sums bit for bit); and the centre of a disc never enters a blocked cell or leaves the
map (the rigid world's wall rule applied to the centre, :attr:`MPEConstants.centre_guard`; the axis it
stops loses its velocity), so the grid's lookups always hold. Soft contacts let discs overlap each other
and the walls (what observations and the guide see is held out of the walls, :meth:`MPEWorld.perceive`):
**a collision is an overlap after the step** (``agent``: the disc overlaps another disc,
``wall``: it overlaps a blocked cell or the border), one per agent and step at most of each kind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sb3_mapf.envs.physics import mpe_kernels
from sb3_mapf.envs.world import World

__all__ = ["MPE", "MPEConstants", "MPEWorld"]


@dataclass(frozen=True)
class MPEConstants:
    """Every constant of the particle physics, its source and its unit (cells, MPE time units ``tu``).

    :param sensitivity: force of a unit action (mass cells / tu^2): ``simple_env.py`` ``_set_action``,
        ``sensitivity = 5.0`` (agents without ``accel``)
    :param mass: disc mass (mass units): ``core.py`` ``Entity.initial_mass = 1.0``
    :param damping: fraction of the velocity lost per integration step (unitless): ``core.py``
        ``World.damping = 0.25``
    :param contact_force: contact stiffness (mass / tu^2, force per cell of penetration): ``core.py``
        ``World.contact_force = 1e2``
    :param contact_margin: softness ``k`` of the contact (cells): ``core.py`` ``World.contact_margin = 1e-3``
    :param dt: integration step (tu): ``core.py`` ``World.dt = 0.1``
    :param substeps: integration steps per decision: 1, as MPE's env calls ``world.step()`` once per env
        step (``simple_env.py`` ``_execute_world_step``); a decision is ``substeps * dt`` tu, reported as
        the env's ``PhysicsOptions.dt`` seconds (0.01 s, the paper's)
    :param cutoff_margins: contacts with a gap over this many margins are skipped (ours, changes nothing:
        ``exp(-746)`` underflows to 0.0 in float64, so MPE's force there is exactly 0)
    :param centre_guard: half-side (cells) of the square the rigid wall rule keeps a disc centre out of
        blocked cells and inside the map with (ours; MPE has no grid)

    The speed cap is the env's ``max_speed`` (cells per decision, MPE's ``Entity.max_speed`` per agent):
    :meth:`speed_cap` in cells per tu.
    """

    sensitivity: float = 5.0
    mass: float = 1.0
    damping: float = 0.25
    contact_force: float = 1e2
    contact_margin: float = 1e-3
    dt: float = 0.1
    substeps: int = 1
    cutoff_margins: float = 746.0
    centre_guard: float = 1e-6

    def speed_cap(self, max_speed: float) -> float:
        """MPE's ``max_speed`` (cells per tu) for the env's ``max_speed`` (cells per decision)."""
        return max_speed / (self.substeps * self.dt)

    def reach(self, dist_min: float) -> int:
        """Cells (per axis, from a disc centre's cell) within which a body of contact distance
        ``dist_min`` can feel a non-zero force."""
        return int(math.floor(dist_min + self.cutoff_margins * self.contact_margin)) + 1


#: The particle physics' constants.
MPE = MPEConstants()


class MPEWorld(World):
    """The discs under MPE's physics (module docstring); state, observations and queries are
    :class:`~sb3_mapf.envs.world.World`'s.

    :attr:`vel` stays the step's displacement (cells per decision: what observations and rewards
    read), :attr:`p_vel` is MPE's velocity (cells per tu). The robot drives of
    :mod:`~sb3_mapf.envs.dynamics` are the rigid world's: ``max_accel`` is refused (MPE's damping and
    forces are its dynamics); ``action_delay`` and ``obs_noise`` work as there.

    :raises ValueError: for a ``max_accel``
    """

    # soft contacts let a disc into a wall by its penetration: observations and the guide see it held
    # out (the env's kernels assume no square overlaps a blocked cell); the truth drives the rest
    soft_walls = True

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if self.max_accel is not None:
            raise ValueError(
                f"physics 'mpe' has its own dynamics (damping, forces): max_accel must be None, "
                f"got {self.max_accel!r}"
            )
        assert max(MPE.reach(2 * self.radius), MPE.reach(self.radius)) <= self.tables.pad

    def reset(self, starts: np.ndarray, targets: np.ndarray, delays: np.ndarray | None = None) -> None:
        """:meth:`World.reset`, with MPE's velocity at rest."""
        super().reset(starts, targets, delays)
        self.p_vel = np.zeros((self.n_agents, 2))

    def step(self, actions: np.ndarray) -> None:
        """Advance one decision with validated int64 actions ``(N,)``."""
        executed = self.executed_actions(actions)
        n = self.n_agents
        new, p_vel, disp = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
        wall_hit, agent_hit, on_target = (np.empty(n, dtype=bool) for _ in range(3))
        tables = self.tables
        mpe_kernels.mpe_step(
            self.pos,
            self.p_vel,
            executed,
            mpe_kernels.DIRECTIONS,
            MPE.sensitivity,
            MPE.mass,
            MPE.damping,
            MPE.contact_force,
            MPE.contact_margin,
            MPE.dt,
            MPE.substeps,
            MPE.speed_cap(self.max_speed),
            MPE.cutoff_margins * MPE.contact_margin,
            MPE.reach(2 * self.radius),
            MPE.reach(self.radius),
            MPE.centre_guard,
            tables.padded,
            tables.pad,
            self.radius,
            self.target_cells,
            self.goal_tolerance,
            new,
            p_vel,
            disp,
            wall_hit,
            agent_hit,
            on_target,
            *self.buckets,
            self.pairwise,
        )
        self.pos, self.p_vel, self.vel = new, p_vel, disp
        self.wall_hit, self.agent_hit, self.on_target = wall_hit, agent_hit, on_target
        if self.action_delay[1] > 0:
            self.drive_vel = self.vel  # what the guide's futures start from, as in the rigid world
        self.last_action = actions
        self.seen_pos = self.perceive()
        self._futures = None
