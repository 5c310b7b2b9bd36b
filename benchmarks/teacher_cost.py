"""What the centralized teacher costs per env step, beside the env without it.

The teacher (``make_env(..., teacher=...)``, a wrapper of ``mapf_v0``) labels every state after every
reset and step. Its cost depends on how often the world leaves its plan, so the learner here follows
the label with probability ``--follow`` and takes a uniformly random action otherwise (a learner
early in training). Printed per map and team size: milliseconds per env step for no teacher, every env
teacher (:data:`~sb3_mapf.planners.teacher.TEACHERS`: the one-step PIBT teacher ``"pibt"``, LaCAM
``"lacam"``, complete plan replanned on deviation, and the per-robot ``"pibt-local"``, one PIBT step
at every env step) and a complete PIBT solve replanned on deviation (``PlannerPolicy("pibt")``, the
alternative to the one-step teacher), with the ratio to no teacher.

    python benchmarks/teacher_cost.py            # env1 K=4, random-32-32-10 K=8, 32
    python benchmarks/teacher_cost.py --quick    # one case, a few seconds
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from sb3_mapf import vec_env  # noqa: E402
from sb3_mapf.envs import mapf_v0  # noqa: E402
from sb3_mapf.planners.policy import PlannerPolicy  # noqa: E402
from sb3_mapf.planners.teacher import TEACHERS as ENV_TEACHERS  # noqa: E402

TEACHERS = (None, *ENV_TEACHERS, "pibt-complete")


def make_env(map_name: str, n: int, teacher: str | None) -> mapf_v0.MAPFParallelEnv:
    """The env with ``teacher``; ``"pibt-complete"`` is PlannerPolicy("pibt") put in as the teacher."""
    if teacher != "pibt-complete":
        return vec_env.make_env("mapf_v0", n_agents=n, map_name=map_name, teacher=teacher)
    env = vec_env.make_env("mapf_v0", n_agents=n, map_name=map_name, teacher="pibt")
    env._teacher = PlannerPolicy("pibt", time_limit=1.0)
    return env


def ms_per_step(map_name: str, n: int, teacher: str | None, episodes: int, follow: float) -> float:
    """Wall milliseconds per env step (reset included) of seeded episodes of a partly-following learner."""
    env = make_env(map_name, n, teacher)
    labeller = make_env(map_name, n, "pibt") if teacher is None else env  # same actions for None
    rng = np.random.default_rng(0)
    steps, seconds = 0, 0.0
    for ep in range(episodes):
        started = time.perf_counter()
        _, infos = env.reset(seed=ep)
        seconds += time.perf_counter() - started
        if labeller is not env:
            _, infos = labeller.reset(seed=ep)
        while env.agents:
            acts = {
                a: infos[a]["teacher_action"] if rng.uniform() < follow else int(rng.integers(9))
                for a in env.agents
            }
            started = time.perf_counter()
            _, _, _, _, infos = env.step(acts)
            seconds += time.perf_counter() - started
            if labeller is not env:
                _, _, _, _, infos = labeller.step(acts)
            steps += 1
    return 1000 * seconds / steps


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--follow", type=float, default=0.8)
    args = parser.parse_args(argv)
    cases = [("random-32-32-10", 8)]
    if not args.quick:
        cases = [("env1", 4), *cases, ("random-32-32-10", 32)]
    ms_per_step("env1", 3, "pibt", 1, 1.0)  # compile the numba kernels outside the timings
    print(f"ms per env step, learner follows the label with p={args.follow}, {args.episodes} episodes")
    print(f"{'map':18s} {'K':>3s} " + " ".join(f"{str(t):>20s}" for t in TEACHERS))
    for map_name, n in cases:
        figures = [ms_per_step(map_name, n, t, args.episodes, args.follow) for t in TEACHERS]
        cells = [f"{f:8.3f} ({f / figures[0]:5.1f}x)" for f in figures]
        print(f"{map_name:18s} {n:3d} " + " ".join(f"{c:>20s}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
