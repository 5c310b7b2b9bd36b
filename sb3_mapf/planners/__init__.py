"""Centralized MAPF planners and a classical decentralized baseline, as policies of ``mapf_v0``.

* ``pibt``, ``lacam``: a grid MAPF solver plans for the whole team, the robots track the plan in the
  continuous world (:class:`PlannerPolicy`; usable at any state, e.g. as a teacher). ``pibt`` is the
  compiled PIBT of :mod:`sb3_mapf.planners.grid_pibt` (the ``pibt`` shield's step; it also serves the
  PIBT teachers and every solver's window fallback), ``lacam`` is ``pymapf``'s LaCAM (with its own
  pure-Python PIBT step inside) reading compiled BFS distances; ``pymapf``'s PIBT is the solver
  ``"pibt-pymapf"`` of :func:`solve`. 1 024 robots on ``Berlin_1_256`` plan in about 2 s
  (``docs/PLANNERS.md``).
* ``orca``: each robot follows its own shortest path with ORCA velocities (:class:`ORCAPolicy`).

All of them are policies ``obs_dict -> action_dict`` with ``reset(env, seed)``, evaluated by
:func:`sb3_mapf.evaluation.evaluate` like every other method, and expose
``act(world) -> actions`` for any world state. A planner method's policy by name, with extra
arguments: :func:`sb3_mapf.methods.make_planner_policy` (the registry knows the names).
"""

from __future__ import annotations

from typing import Any

from sb3_mapf.planners.orca import ORCAPolicy
from sb3_mapf.planners.policy import PlannerPolicy
from sb3_mapf.planners.solvers import GridPlan, solve
from sb3_mapf.planners.validity import plan_conflicts

__all__ = [
    "GridPlan",
    "ORCAPolicy",
    "PlannerPolicy",
    "lacam_policy",
    "orca_policy",
    "pibt_policy",
    "plan_conflicts",
    "solve",
]


def pibt_policy(seed: int = 0, **kwargs: Any) -> PlannerPolicy:
    """The ``pibt`` method: the compiled PIBT plans, the robots track them (:class:`PlannerPolicy`)."""
    return PlannerPolicy("pibt", seed=seed, **kwargs)


def lacam_policy(seed: int = 0, **kwargs: Any) -> PlannerPolicy:
    """The ``lacam`` method: LaCAM plans, the robots track them (:class:`PlannerPolicy`)."""
    return PlannerPolicy("lacam", seed=seed, **kwargs)


def orca_policy(seed: int = 0, **kwargs: Any) -> ORCAPolicy:
    """The ``orca`` method: shortest-path waypoints with ORCA velocities (:class:`ORCAPolicy`)."""
    return ORCAPolicy(seed=seed, **kwargs)
