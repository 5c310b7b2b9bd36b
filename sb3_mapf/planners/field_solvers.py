"""``pymapf``'s PIBT and LaCAM with the compiled goal distances of :mod:`sb3_mapf.planners.distances`.

``PIBT.solve`` and ``LaCAM._search`` build their distance tables inside the method (a pure-Python
Dijkstra per agent, minutes at 1 024 agents on ``Berlin_1_256``) and offer no way to pass them in;
everything else they call takes a ``distance(name, cell)`` callable. These subclasses override
exactly those two methods with the same search, given :class:`GoalDistances` instead: the step
(``pymapf``'s ``pibt_step``), LaCAM's nodes, constraint tree, configuration order, backtracking and
path trimming are ``pymapf``'s own objects, and the tables hold the same numbers, so a seeded solve
returns the same paths as ``pymapf``'s class (``tests/test_planners.py`` compares them).

One thing differs from the originals, not in the plan: no search events are emitted (the
``observer`` hook must be ``None``).
"""

from __future__ import annotations

import random
import time

from pymapf.algorithms import PIBT, LaCAM, pibt_step
from pymapf.algorithms.lacam import _as_paths, _backtrack, _Constraint, _Node, _priority_order
from pymapf.algorithms.pibt import _trim
from pymapf.core import MAPFProblem, Solution

from sb3_mapf.envs.maps import GridMap
from sb3_mapf.planners.distances import GoalDistances

__all__ = ["FieldLaCAM", "FieldPIBT"]

Cell = tuple[int, int]


def _check(solver: str, grid_map: GridMap, problem: MAPFProblem, observer) -> None:
    shape = (problem.grid.height, problem.grid.width)
    if shape != (grid_map.height, grid_map.width):
        raise ValueError(
            f"{solver}: the problem's grid is {shape[0]}x{shape[1]}, the distances' map {grid_map.name!r} "
            f"is {grid_map.height}x{grid_map.width}; give the solver the problem's map"
        )
    if observer is not None:
        raise ValueError(f"{solver} with compiled distances emits no search events; observer must be None")
    if problem.allow_diagonals:
        raise ValueError(f"{solver}: the compiled distances are 4-connected; allow_diagonals must be False")


class FieldPIBT(PIBT):
    """``pymapf``'s PIBT reading its distances from :class:`GoalDistances`.

    :param grid_map: the map the problems are on (``problem.grid`` is ``pymapf``'s view of it)
    :param max_timestep: give up after this many steps (``None``: ``pymapf``'s bound)
    :param seed: tie-breaking seed
    :param time_limit: wall-clock budget in seconds (``None``: none)
    """

    def __init__(
        self,
        grid_map: GridMap,
        max_timestep: int | None = None,
        seed: int | None = 0,
        time_limit: float | None = None,
    ) -> None:
        super().__init__(max_timestep=max_timestep, seed=seed, time_limit=time_limit)
        self.grid_map = grid_map

    def solve(self, problem: MAPFProblem, observer=None) -> Solution | None:
        """``PIBT.solve`` with the compiled distances.

        :param problem: the instance, on ``pymapf``'s view of ``grid_map``, 4-connected
        :param observer: must be ``None`` (no search events)
        :return: the plan, or ``None`` (unreachable goal, time limit, no valid step, livelock)
        """
        _check("pibt", self.grid_map, problem, observer)
        started = time.perf_counter()
        rng = random.Random(self.seed)
        names = [a.name for a in problem.agents]
        goals = {a.name: a.goal for a in problem.agents}
        positions = {a.name: a.start for a in problem.agents}
        distance = GoalDistances(self.grid_map, goals)
        if not all(distance.reachable(name, positions[name]) for name in names):
            return None
        base = {name: index / (len(names) + 1) for index, name in enumerate(names)}
        priorities = dict(base)
        horizon = self.max_timestep or (problem.grid.free_cells + 4 * len(names) + 8)
        paths: dict[str, list[Cell]] = {name: [positions[name]] for name in names}
        for _ in range(horizon):
            if positions == goals:
                break
            if self.time_limit is not None and time.perf_counter() - started > self.time_limit:
                return None
            nxt = pibt_step(problem.grid, names, positions, goals, priorities, distance, rng=rng)
            if nxt is None:
                return None
            positions = nxt
            for name in names:
                paths[name].append(positions[name])
                priorities[name] = base[name] if positions[name] == goals[name] else priorities[name] + 1
        if positions != goals:
            return None
        trimmed = {name: _trim(path, goals[name]) for name, path in paths.items()}
        return Solution(
            paths=trimmed,
            algorithm=self.name,
            expansions=max((len(p) - 1 for p in trimmed.values()), default=0),
            runtime=time.perf_counter() - started,
        )


class FieldLaCAM(LaCAM):
    """``pymapf``'s LaCAM reading its distances from :class:`GoalDistances`.

    :param grid_map: the map the problems are on (``problem.grid`` is ``pymapf``'s view of it)
    :param anytime: restart with fresh seeds until the budget is spent (``LaCAM``'s option)
    :param time_limit: wall-clock budget in seconds
    :param max_expansions: cap on high-level nodes
    :param seed: tie-breaking seed
    """

    def __init__(
        self,
        grid_map: GridMap,
        anytime: bool = False,
        time_limit: float | None = 10.0,
        max_expansions: int = 200000,
        seed: int | None = 0,
    ) -> None:
        super().__init__(anytime=anytime, time_limit=time_limit, max_expansions=max_expansions, seed=seed)
        self.grid_map = grid_map

    def _search(
        self, problem: MAPFProblem, observer=None, seed: int | None = 0, budget: float | None = None
    ) -> Solution | None:
        """``LaCAM._search`` with the compiled distances (``LaCAM.solve`` calls it once, or per restart).

        :param problem: the instance, on ``pymapf``'s view of ``grid_map``, 4-connected
        :param observer: must be ``None`` (no search events)
        :param seed: tie-breaking seed of this search
        :param budget: seconds for this search (``None``: no limit)
        :return: the plan, or ``None`` (unreachable goal, budget or expansions spent, space exhausted)
        """
        _check("lacam", self.grid_map, problem, observer)
        started = time.perf_counter()
        rng = random.Random(seed)
        agents = list(problem.agents)
        names = [a.name for a in agents]
        goals_by_name = {a.name: a.goal for a in agents}
        goal_config = tuple(a.goal for a in agents)
        start_config = tuple(a.start for a in agents)
        distance = GoalDistances(self.grid_map, goals_by_name)
        if not all(distance.reachable(a.name, a.start) for a in agents):
            return None

        def heuristic(config: tuple[Cell, ...]) -> float:
            return sum(distance(names[i], cell) for i, cell in enumerate(config))

        base_priority = {name: index / (len(names) + 1) for index, name in enumerate(names)}
        root = _Node(
            start_config, None, 0.0, heuristic(start_config), list(range(len(agents))), dict(base_priority)
        )
        explored = {start_config: root}
        open_stack = [root]  # depth-first: what makes LaCAM reach a goal fast
        best = None
        expansions = 0
        while open_stack:
            if expansions >= self.max_expansions:
                break
            if budget is not None and time.perf_counter() - started > budget:
                break
            node = open_stack[-1]
            if node.config == goal_config:
                best = _backtrack(node)
                break
            if not node.tree:
                open_stack.pop()
                continue
            constraint = node.tree.popleft()
            if constraint.depth < len(agents):  # grow the constraint tree one agent deeper
                index = node.order[constraint.depth]
                current = node.config[index]
                for cell in [*problem.grid.neighbors(current), current]:
                    node.tree.append(
                        _Constraint(
                            constraint.who + (index,), constraint.where + (cell,), constraint.depth + 1
                        )
                    )
            positions = {names[i]: cell for i, cell in enumerate(node.config)}
            nxt = pibt_step(
                problem.grid,
                names,
                positions,
                goals_by_name,
                node.priorities,
                distance,
                forced=constraint.as_forced(names),
                rng=rng,
            )
            if nxt is None:
                continue
            child_config = tuple(nxt[name] for name in names)
            step_cost = self._transition_cost(node.config, child_config, goal_config)
            expansions += 1
            child_priorities = {
                name: base_priority[name] if nxt[name] == goals_by_name[name] else node.priorities[name] + 1
                for name in names
            }
            known = explored.get(child_config)
            if known is None:
                child = _Node(
                    child_config,
                    node,
                    node.g + step_cost,
                    heuristic(child_config),
                    _priority_order(child_config, goal_config, node.order),
                    child_priorities,
                )
                explored[child_config] = child
                node.neighbours.append(child)
                open_stack.append(child)
            else:
                node.neighbours.append(known)
        if best is None:
            return None
        paths = _as_paths(best, names)
        paths = {name: _trim(path, goals_by_name[name]) for name, path in paths.items()}
        return Solution(
            paths=paths, algorithm=self.name, expansions=expansions, runtime=time.perf_counter() - started
        )
