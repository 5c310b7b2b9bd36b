"""The scripted experts' collisions: every robot follows its guide's action, per map and guide.

Run: ``python benchmarks/guide_collisions.py [--episodes 50] [--agents 4] [--maps env1 ... env5]
[--guides astar local-astar yield]``. Each guide plays the same seeded episodes (``0 .. episodes - 1``)
as a scripted policy (:class:`~sb3_mapf.benchmark.scripted.ExpertPolicy`) through the evaluation's
own path (:func:`~sb3_mapf.evaluation.evaluate`); printed per map and guide: the per-agent collision
rate (share of agent-episodes with at least one collision, ``agent_collision_rate`` of
:func:`~sb3_mapf.evaluation.metrics.compute_map_metrics`), the share of agents on target at the end,
and the guide's cost per env step (microseconds for the whole team, the policy call timed).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from sb3_mapf.benchmark.scripted import ExpertPolicy
from sb3_mapf.envs.guides import GUIDES
from sb3_mapf.evaluation import evaluate

MAPS = ("env1", "env2", "env3", "env4", "env5")


class TimedPolicy:
    """A policy that adds up the seconds its wrapped policy spends per call.

    :param policy: the scripted policy
    """

    def __init__(self, policy: ExpertPolicy) -> None:
        self.policy = policy
        self.name = policy.name
        self.seconds = 0.0
        self.calls = 0

    def reset(self, env: Any, seed: int) -> None:
        self.policy.reset(env, seed)

    def __call__(self, obs: dict[str, np.ndarray]) -> dict[str, int]:
        start = time.perf_counter()
        actions = self.policy(obs)
        self.seconds += time.perf_counter() - start
        self.calls += 1
        return actions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50, help="seeded episodes per map and guide")
    parser.add_argument("--agents", type=int, default=4, help="team size")
    parser.add_argument("--maps", nargs="+", default=list(MAPS))
    parser.add_argument("--guides", nargs="+", default=["astar", "local-astar", "yield"], choices=GUIDES)
    args = parser.parse_args()
    print(f"{args.agents} agents, {args.episodes} episodes per map and guide (seeds 0..{args.episodes - 1})")
    print(f"{'map':<8} {'guide':<12} {'collided':>9} {'on target':>10} {'us/step':>8}")
    for map_name in args.maps:
        for guide in args.guides:
            policy = TimedPolicy(ExpertPolicy(guide))
            evaluate(policy, [map_name], args.agents, episodes=1)  # kernels loaded outside the timing
            policy.seconds, policy.calls = 0.0, 0
            result = evaluate(policy, [map_name], args.agents, episodes=args.episodes, method=guide)
            m = result.get(map_name, args.agents).aggregates
            per_step = 1e6 * policy.seconds / max(policy.calls, 1)
            print(
                f"{map_name:<8} {guide:<12} {100 * m['agent_collision_rate']:>8.1f}% "
                f"{100 * m['on_target_share']:>9.1f}% {per_step:>8.1f}"
            )


if __name__ == "__main__":
    main()
