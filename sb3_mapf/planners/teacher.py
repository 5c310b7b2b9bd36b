"""The centralized teacher of training: a planner's action for every agent at any world state.

A teacher sees the whole map and team (knowledge no robot has) and labels the states a learner's own
rollouts visit (DAgger-style). :class:`TeacherWrapper` (a PettingZoo wrapper around ``mapf_v0``, what
``make_vec_env(..., teacher=...)`` and ``make_env(..., teacher=...)`` apply) asks it after every reset
and step and writes its action to ``infos[agent]["teacher_action"]``; nothing of it reaches the
observation, and the env itself knows nothing of planners.

* ``"pibt"``: :class:`OneStepPIBT`, one PIBT step (Okumura et al. 2022; the compiled step of
  :class:`~sb3_mapf.planners.grid_pibt.GridPIBT`, the ``pibt`` shield's) from the agents' current
  cells, with PIBT's priorities carried from step to step as in iterative PIBT. Each decision plans
  only the next grid step, so a learner that leaves the plan at every step costs one PIBT step per
  grid step, not a complete solve.
* ``"lacam"``: :class:`~sb3_mapf.planners.policy.PlannerPolicy` with LaCAM, which makes a complete
  plan and replans whenever the world leaves it (dearer while the learner deviates).
* ``"pibt-local"``: :class:`LocalPIBT`, one PIBT step at every env step from each robot's own cell,
  each robot's label the move towards its next cell from where it is.

``"pibt"`` and ``"lacam"`` track their plan synchronously with the env's actions: while some robot is
off a cell centre they re-centre it and tell every centred robot to wait (under DAgger almost all
their labels are such waits, see ``docs/journal/2026-12-16-imitating-the-teacher.md``).
``"pibt-local"`` never re-centres the team, so a robot's label depends on its own position and the
planner's view, not on other robots' alignment. Figures: ``benchmarks/teacher_cost.py``.
"""

from __future__ import annotations

import time
from typing import Any, Protocol

import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

from sb3_mapf.envs.actions import N_ACTIONS
from sb3_mapf.planners.grid_pibt import GridPIBT
from sb3_mapf.planners.policy import PlannerPolicy, bind_world
from sb3_mapf.planners.solvers import GridPlan
from sb3_mapf.planners.tracking import (
    assign_homes,
    plan_actions,
    safe_actions,
    steps_per_cell,
)

__all__ = ["TEACHERS", "LocalPIBT", "OneStepPIBT", "Teacher", "TeacherWrapper", "make_teacher"]

#: Values of the ``teacher`` argument of ``make_vec_env`` / ``make_env`` / :class:`TeacherWrapper`
#: (besides ``None``); the one list of them.
TEACHERS = ("pibt", "lacam", "pibt-local")


class Teacher(Protocol):
    """What :class:`TeacherWrapper` asks of a teacher: ``reset`` after every env reset, then ``act`` at
    every state."""

    #: Labels given while re-centring the team (some robot off a cell centre, the others told to wait).
    recentre_steps: int

    def reset(self, env: Any, seed: int) -> None: ...

    def act(self, world: Any) -> np.ndarray: ...


class OneStepPIBT(PlannerPolicy):
    """Iterative PIBT: each grid plan is a single PIBT step from the current cells.

    The step is tracked like any plan of :class:`~sb3_mapf.planners.policy.PlannerPolicy` (its
    ``m = 1 / max_speed`` env steps are read from the cache while the world follows it); at its end,
    or as soon as the world leaves it, the next PIBT step is planned from where the robots are.
    Priorities grow by one per grid step while an agent is away from its target and drop back to
    its base (a tie-breaking rank) when it arrives; they are kept for the whole episode.

    :param seed: tie-breaking seed (combined with the episode seed at ``reset``)
    """

    def __init__(self, seed: int = 0) -> None:
        super().__init__("pibt", seed=seed)
        self.name = "pibt-step"

    def clear(self) -> None:
        super().clear()
        self._pibt: GridPIBT | None = None

    def _make_plan(self, world, cells: np.ndarray) -> None:
        started = time.perf_counter()
        n = len(cells)
        pibt = self._pibt
        if pibt is None or len(pibt.goals) != n or not np.array_equal(pibt.goals, world.target_cells):
            # the targets of this episode: fresh priorities and tie-breaking stream
            pibt = self._pibt = GridPIBT(
                world.grid_map, world.target_cells, seed=self.seed * 1_000_003 + self._episode_seed
            )
        step = pibt.step(cells)
        cells_2 = np.stack([cells, step])
        seconds = time.perf_counter() - started
        self.plan = GridPlan(cells_2, "pibt-step", bool((step == world.target_cells).all()), seconds)
        self.n_plans += 1
        self.plan_seconds += seconds
        acts = plan_actions(cells_2, steps_per_cell(world.max_speed))
        if len(acts) == 0:
            acts = np.zeros((1, n), dtype=np.int64)
        expected = np.empty((len(acts) + 1, n, 2))
        expected[0] = world.pos
        for k in range(len(acts)):
            expected[k + 1] = expected[k] + world.moves[acts[k]]
        self._actions = acts
        self._expected = expected


class LocalPIBT:
    """Per-robot labels: one PIBT step from each robot's own cell at every env step, no team re-centring.

    The tracking teachers (:class:`OneStepPIBT`, LaCAM) follow a grid plan synchronously: while any
    robot is off a cell centre they re-centre it and tell every centred robot to wait, so a robot's
    label depends on the alignment of robots it may never see. Here each robot is homed on a
    distinct cell (its own, or the nearest free one when two share a cell:
    :func:`~sb3_mapf.planners.tracking.assign_homes`; a robot half-way along a straight move holds
    the cell it enters and is forced to go on), one PIBT step (priorities carried as in iterative
    PIBT: +1 per step away from the target, back to the base rank on it) gives every robot its next
    cell, and its label is the action that brings its centre closest to that cell's centre without a
    wall shortening it (beside a wall that is a re-centring move, not the straight one). The labels
    then go through the planners' safety filter (:func:`~sb3_mapf.planners.tracking.safe_actions`,
    higher PIBT priority moves first), so a team that follows them never collides.

    Each call plans a fresh step and advances the priorities and the tie-breaking stream, so it is
    asked once per state (as :class:`TeacherWrapper` does after every reset and step).

    :param seed: PIBT's tie-breaking seed (combined with the episode seed at ``reset``)
    """

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        self.name = "pibt-local"
        self.world: Any = None
        self.agents: list[str] = []
        self.names: list[str] = []
        #: Always 0: this teacher never re-centres the team (kept for the tracking teachers' readers).
        self.recentre_steps = 0
        #: PIBT steps planned, wall time spent in them, safety-filter interventions (this episode).
        self.n_plans = 0
        self.plan_seconds = 0.0
        self.filter_waits = 0

    def reset(self, env: Any, seed: int) -> None:
        """Bind the env's world (after ``env.reset``): targets, base priorities, the episode's stream."""
        raw, world = bind_world(env, self.name)
        n = world.n_agents
        self.world = world
        self.agents = list(raw.possible_agents)
        self.names = [str(i) for i in range(n)]
        # PIBT's priorities (distinct fractional ranks, +1 per step off the target) and stream
        self.pibt = GridPIBT(world.grid_map, world.target_cells, seed=self.seed * 1_000_003 + int(seed))
        self.recentre_steps = self.n_plans = self.filter_waits = 0
        self.plan_seconds = 0.0

    def __call__(self, obs: dict[str, np.ndarray]) -> dict[str, int]:
        """The labels as a policy: the actions of the agents in ``obs``."""
        if self.world is None:
            raise RuntimeError("pibt-local: call reset(env, seed) after env.reset() first")
        actions = self.act(self.world)
        return {a: int(actions[i]) for i, a in enumerate(self.agents) if a in obs}

    def act(self, world: Any) -> np.ndarray:
        """Every robot's label ``(N,)`` at the world's current state (int64, safe under the physics).

        :param world: the :class:`~sb3_mapf.envs.world.World` of the episode ``reset`` was given
        """
        if len(self.names) != world.n_agents:
            raise RuntimeError(
                f"pibt-local was reset for {len(self.names)} agents, asked about {world.n_agents}; "
                "call reset(env, seed) after env.reset()"
            )
        started = time.perf_counter()
        # A robot half-way along a straight move (one axis on a cell border, the other on a centre,
        # last displacement along it) is in transit: it holds the cell it enters and must go on.
        offset = world.pos - np.floor(world.pos)
        on_border = np.isclose(offset, 0.0, atol=1e-6) | np.isclose(offset, 1.0, atol=1e-6)
        on_centre = np.isclose(offset, 0.5, atol=1e-6)
        moving = ~np.isclose(world.vel, 0.0, atol=1e-9)
        transit = (on_border & on_centre[:, ::-1] & moving & ~moving[:, ::-1]).any(axis=1)
        aim_pos = np.where(transit[:, None], world.pos + world.vel, world.pos)
        homes = assign_homes(aim_pos, world.grid_map.blocked)
        priority = self.pibt.priority.copy()  # the step's priorities, the safety filter's order
        # the robots in transit hold the cell they enter (PIBT never asks them to move)
        nxt = self.pibt.step(homes, hold=transit)
        aim = nxt + 0.5
        n = len(self.names)
        pos = np.repeat(world.pos, N_ACTIONS, axis=0)
        ends, hit = world.resolve_walls(pos, np.tile(world.moves, (n, 1)))
        gap = np.hypot(*(ends - np.repeat(aim, N_ACTIONS, axis=0)).T)
        gap[hit] = np.inf  # a move a wall would shorten is a collision; stop never is
        labels = np.argmin(gap.reshape(n, N_ACTIONS), axis=1)
        safe, waits = safe_actions(world, labels, priority)
        self.n_plans += 1
        self.filter_waits += waits
        self.plan_seconds += time.perf_counter() - started
        return safe


def make_teacher(name: str, seed: int = 0) -> Teacher:
    """The teacher ``name`` (one of :data:`TEACHERS`).

    :raises ValueError: naming the allowed teachers
    """
    if name == "pibt":
        return OneStepPIBT(seed=seed)
    if name == "lacam":
        return PlannerPolicy("lacam", seed=seed, time_limit=1.0)
    if name == "pibt-local":
        return LocalPIBT(seed=seed)
    raise ValueError(f"unknown teacher {name!r}; allowed: None, {', '.join(map(repr, TEACHERS))}")


class TeacherWrapper(BaseParallelWrapper):
    """``mapf_v0`` with a centralized teacher: after every reset and step, the teacher's action for each
    agent, computed from the whole world state, is ``infos[agent]["teacher_action"]`` (an int).

    Observations, rewards and the other infos are the env's own. The teacher's tie-breaking follows the
    episode seed (the reset seed, else the count of earlier episodes), so seeded runs repeat.

    :param env: a ``mapf_v0`` ParallelEnv (or a wrapper of one)
    :param teacher: one of :data:`TEACHERS`: ``"pibt"`` (one PIBT step from the agents' cells, cheap at
        every step), ``"lacam"`` (a complete LaCAM plan, replanned when the world leaves it) or
        ``"pibt-local"`` (one PIBT step from each robot's own cell at every step, no team re-centring)
    """

    def __init__(self, env: Any, teacher: str) -> None:
        self._teacher = make_teacher(teacher)
        super().__init__(env)
        #: the teacher's name
        self.teacher = teacher
        self._episodes = 0

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        obs, infos = self.env.reset(seed=seed, options=options)
        self._teacher.reset(self, self._episodes if seed is None else int(seed))
        self._episodes += 1
        self._label(infos)
        return obs, infos

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        self._label(infos)
        return obs, rewards, terminations, truncations, infos

    def _label(self, infos: dict[str, dict]) -> None:
        """Write the teacher's action for every agent at the current world state into ``infos``."""
        raw = self.env.unwrapped
        labels = self._teacher.act(raw.world).tolist()
        for i, a in enumerate(raw.possible_agents):
            infos[a]["teacher_action"] = labels[i]
