"""A centralized grid planner (PIBT or LaCAM) as a policy of the continuous env.

:class:`PlannerPolicy` plans for the whole team on the grid from where the robots are and tracks
the plan with the env's own actions (:mod:`sb3_mapf.planners.tracking` has the rule and its
proof). It can be asked at any state: ``act(world)`` replans when the world is not where the
cached plan expects it (another policy moved the robots, a robot was pushed, a new episode), and
first re-centres robots that are off their cell centres. That makes it usable as a teacher that
labels states other policies visit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_mapf.planners.solvers import SOLVERS, GridPlan, solve
from sb3_mapf.planners.tracking import (
    CENTRE_TOL,
    RecentreTable,
    assign_homes,
    check_geometry,
    plan_actions,
    recentre_actions,
    recentre_search,
    safe_actions,
    steps_per_cell,
)

__all__ = ["PlannerPolicy", "bind_world"]

_TABLES: dict[float, RecentreTable] = {}


def bind_world(env: Any, who: str) -> tuple[Any, Any]:
    """The raw ``mapf_v0`` env under ``env`` (wrappers removed) and its world, checked for the geometry
    the grid planners assume.

    :param who: the planner's name, for the error
    :raises TypeError: ``env`` is not a ``mapf_v0`` env
    """
    raw = env.unwrapped if hasattr(env, "unwrapped") else env
    world = getattr(raw, "world", None)
    if world is None:
        raise TypeError(f"{who} needs a mapf_v0 env (with .world), got {type(raw).__name__}")
    check_geometry(world.radius, world.max_speed, world.goal_tolerance)
    return raw, world


def _table(max_speed: float) -> RecentreTable:
    table = _TABLES.get(max_speed)
    if table is None:
        table = _TABLES[max_speed] = RecentreTable(max_speed)
    return table


class PlannerPolicy:
    """Plan on the grid for the whole team and track the plan in the continuous world.

    ``reset(env, seed)`` binds the env's world; ``__call__(obs_dict)`` returns the actions of the
    agents in ``obs_dict``. ``act(world)`` is the same decision for any
    :class:`~sb3_mapf.envs.world.World` and state.

    Per call: if the robots are exactly where the cached plan puts them at this step, its next
    actions are returned (no planning). Otherwise, when every robot is within
    :data:`~sb3_mapf.planners.tracking.CENTRE_TOL` of a cell centre, a new grid plan is made from
    those cells to the targets; when some are not, those robots re-centre first (the others wait).
    A robot on its target stays there unless the solver moves it aside. ``replan_every`` grid steps
    (``None``: only on deviation or at the plan's end) a new plan is made even on track.

    :param solver: a grid solver of :data:`~sb3_mapf.planners.solvers.SOLVERS` (``"pibt"``: the
        compiled PIBT, ``"lacam"``, ``"pibt-pymapf"``)
    :param seed: the solver's tie-breaking seed (combined with the episode seed at ``reset``)
    :param time_limit: seconds per LaCAM solve
    :param replan_every: replan every this many grid steps, ``None`` for never while on track
    :param window: PIBT steps planned when the complete solve fails
    """

    def __init__(
        self,
        solver: str = "lacam",
        seed: int = 0,
        time_limit: float = 10.0,
        replan_every: int | None = None,
        window: int = 64,
    ) -> None:
        if solver not in SOLVERS:
            raise ValueError(f"unknown planner {solver!r}; allowed: {', '.join(SOLVERS)}")
        if replan_every is not None and (isinstance(replan_every, bool) or int(replan_every) < 1):
            raise ValueError(f"replan_every must be None or an integer >= 1, got {replan_every!r}")
        if not time_limit > 0:
            raise ValueError(f"time_limit must be a positive number of seconds, got {time_limit!r}")
        self.solver = self.name = solver
        self.seed = int(seed)
        self.time_limit = float(time_limit)
        self.replan_every = None if replan_every is None else int(replan_every)
        self.window = int(window)
        self.world: Any = None
        self.agents: list[str] = []
        self._episode_seed = 0
        self.clear()

    # ------------------------------------------------------------------ state
    def clear(self) -> None:
        """Forget the cached plan and the counters (the next call plans afresh)."""
        self.plan: GridPlan | None = None
        self._actions: np.ndarray | None = None
        self._expected: np.ndarray | None = None
        self._k = 0
        self._homes: np.ndarray | None = None
        # robot -> (expected position, remaining actions) of a searched re-centring sequence
        self._sequences: dict[int, tuple[np.ndarray, list[int]]] = {}
        #: Number of grid plans made, wall time spent planning, safety-filter interventions.
        self.n_plans = 0
        self.plan_seconds = 0.0
        self.filter_waits = 0
        self.recentre_steps = 0

    def reset(self, env: Any, seed: int) -> None:
        """Bind the env's world (after ``env.reset``) and forget the previous episode's plan."""
        raw, world = bind_world(env, self.solver)
        self.world = world
        self.agents = list(raw.possible_agents)
        self._episode_seed = int(seed)
        self.clear()

    def __call__(self, obs: dict[str, np.ndarray]) -> dict[str, int]:
        if self.world is None:
            raise RuntimeError(f"{self.solver}: call reset(env, seed) after env.reset() first")
        actions = self.act(self.world)
        return {a: int(actions[i]) for i, a in enumerate(self.agents) if a in obs}

    # ------------------------------------------------------------------ decision
    def act(self, world: Any) -> np.ndarray:
        """The team's actions ``(N,)`` at the world's current state.

        :param world: a :class:`~sb3_mapf.envs.world.World` (any state)
        :return: int64 actions, safe under the env's physics (no wall or agent collision)
        """
        check_geometry(world.radius, world.max_speed, world.goal_tolerance)
        pos = world.pos
        if self._expected is not None and self._expected.shape[1] == len(pos):
            # The same state asked twice (a teacher's label, then the step) gives the same answer.
            for k in (self._k, self._k - 1):
                if 0 <= k < len(self._actions) and np.array_equal(pos, self._expected[k]):
                    if k == self._k and not self._due(k, world.max_speed):
                        self._k = k + 1
                        return self._filtered(world, self._actions[k])
                    if k == self._k - 1:
                        return self._filtered(world, self._actions[k])
        self._expected = self._actions = self.plan = None
        cells = np.floor(pos).astype(np.int64)
        centred = np.hypot(*(pos - cells - 0.5).T) <= CENTRE_TOL
        if not centred.all():
            if self._homes is None or np.abs(pos - self._homes - 0.5).max() > 1.5:
                self._homes = assign_homes(pos, world.grid_map.blocked)
            self.recentre_steps += 1
            return self._filtered(world, self._recentre(world))
        self._homes = None
        self._sequences = {}
        if (cells == world.target_cells).all():
            return np.zeros(len(pos), dtype=np.int64)
        self._make_plan(world, cells)
        self._k = 1
        return self._filtered(world, self._actions[0])

    def _recentre(self, world: Any) -> np.ndarray:
        """Re-centring actions; robots the look-ahead cannot bring closer follow a searched sequence."""
        actions = recentre_actions(world, self._homes, _table(world.max_speed))
        for i in np.nonzero(actions < 0)[0].tolist():
            cached = self._sequences.get(i)
            if cached is None or not np.array_equal(cached[0], world.pos[i]) or not cached[1]:
                allowed = ~world.grid_map.blocked.copy()
                others = np.delete(self._homes, i, axis=0)
                allowed[others[:, 1], others[:, 0]] = False
                found = recentre_search(world, i, allowed)
                if found is None:
                    self._sequences.pop(i, None)
                    actions[i] = 0  # boxed in for now; the others' moves may free it
                    continue
                seq, cell = found
                self._homes[i] = cell
                cached = (world.pos[i].copy(), seq)
            first = cached[1][0]
            self._sequences[i] = (world.pos[i] + world.moves[first], cached[1][1:])
            actions[i] = first
        return actions

    def _due(self, k: int, max_speed: float) -> bool:
        """Is a periodic replan due at env step ``k`` of the plan?"""
        if self.replan_every is None:
            return False
        return k > 0 and k % (self.replan_every * steps_per_cell(max_speed)) == 0

    def _make_plan(self, world: Any, cells: np.ndarray) -> None:
        plan = solve(
            self.solver,
            world.grid_map,
            cells,
            world.target_cells,
            seed=self.seed * 1_000_003 + self._episode_seed + self.n_plans,
            time_limit=self.time_limit,
            window=self.window,
        )
        self.plan = plan
        self.n_plans += 1
        self.plan_seconds += plan.seconds
        m = steps_per_cell(world.max_speed)
        acts = plan_actions(plan.cells, m)
        if len(acts) == 0:  # everyone already where the plan ends: wait one step
            acts = np.zeros((1, len(cells)), dtype=np.int64)
        expected = np.empty((len(acts) + 1, len(cells), 2))
        expected[0] = world.pos
        for k in range(len(acts)):
            # the same float additions as the physics, so "on track" is an exact comparison
            expected[k + 1] = expected[k] + world.moves[acts[k]]
        self._actions = acts
        self._expected = expected

    def _filtered(self, world: Any, actions: np.ndarray) -> np.ndarray:
        priority = world.path_to_go() + np.arange(len(actions)) * 1e-6
        safe, waits = safe_actions(world, actions, priority)
        self.filter_waits += waits
        return safe
