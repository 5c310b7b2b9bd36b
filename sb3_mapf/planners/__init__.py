"""Centralized MAPF planners and a classical decentralized baseline, as policies of ``mapf_v0``.

* ``pibt``, ``lacam``: a grid MAPF solver (``pymapf``) plans for the whole team, the robots track
  the plan in the continuous world (:class:`PlannerPolicy`; usable at any state, e.g. as a teacher).
* ``orca``: each robot follows its own shortest path with ORCA velocities (:class:`ORCAPolicy`).

All of them are policies ``obs_dict -> action_dict`` with ``reset(env, seed)``, evaluated by
:func:`sb3_mapf.training.evaluation.evaluate` like every other method, and expose
``act(world) -> actions`` for any world state.
"""

from __future__ import annotations

from typing import Any

from sb3_mapf.planners.orca import ORCAPolicy
from sb3_mapf.planners.policy import PlannerPolicy
from sb3_mapf.planners.solvers import GridPlan, solve
from sb3_mapf.planners.validity import plan_conflicts

__all__ = [
    "PLANNER_METHODS",
    "GridPlan",
    "ORCAPolicy",
    "PlannerPolicy",
    "make_planner_policy",
    "plan_conflicts",
    "solve",
]

#: Names accepted by :func:`make_planner_policy`.
PLANNER_METHODS = ("pibt", "lacam", "orca")


def make_planner_policy(name: str, seed: int = 0, **kwargs: Any) -> PlannerPolicy | ORCAPolicy:
    """The policy of a planner method.

    :param name: ``"pibt"``, ``"lacam"`` or ``"orca"``
    :param seed: tie-breaking seed of the grid solvers, the jitter seed of ORCA
    :param kwargs: further arguments of :class:`PlannerPolicy` (``time_limit``, ``replan_every``,
        ``window``) or :class:`ORCAPolicy` (``time_horizon``, ``margin``, ...)
    :raises ValueError: for an unknown name, naming the allowed ones
    """
    if name in ("pibt", "lacam"):
        return PlannerPolicy(name, seed=seed, **kwargs)
    if name == "orca":
        return ORCAPolicy(seed=seed, **kwargs)
    raise ValueError(f"unknown planner method {name!r}; allowed: {', '.join(PLANNER_METHODS)}")
