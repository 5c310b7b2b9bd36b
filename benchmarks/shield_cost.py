"""Cost of one shield decision (``pibt``, ``yield``) against one env step without a shield, and how
greedy-preference ``pibt``-shield episodes end.

Part 1, at each team size: the same greedy actions (each robot's expert move from its cell) drive an
env without a shield and one with ``shield="pibt"``, stepped in turn for ``--steps`` steps; timed are
the plain env's whole ``step``, the ``pibt`` shield's decision inside the shielded env's step (every
step: robots between centres only continue their moves) and the ``yield`` rule on the plain env's
state. Best of ``--rounds`` rounds (the machine is shared). Target: a shield decision costs no more
than one env step (ratio <= 1).

Part 2: ``--episodes`` greedy-preference episodes under the ``pibt`` shield at each ``--success-agents``
size (on the same maps): success (every robot on its target before the step limit), steps, messages
per robot and decision, the longest inheritance chain and message rounds of a step.

Usage: ``python benchmarks/shield_cost.py [--agents 8,32,128,512,1024] [--steps 20] [--rounds 3]
[--success-agents 8,32,128,512] [--episodes 5] [--quick]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.guides.yield_guide import yield_actions

#: The map of each team size: the small MovingAI map up to 128 robots, Berlin beyond.
SMALL_MAP, LARGE_MAP, LARGE_FROM = "random-32-32-10", "Berlin_1_256", 512


def map_for(n_agents: int) -> str:
    """The map a team of ``n_agents`` is timed on."""
    return LARGE_MAP if n_agents >= LARGE_FROM else SMALL_MAP


class Timed:
    """Wrap the shield state's ``actions`` to add up the seconds its decisions take."""

    def __init__(self, state) -> None:
        self.inner, self.seconds = state.actions, 0.0

    def __call__(self, *args):
        start = time.perf_counter()
        out = self.inner(*args)
        self.seconds += time.perf_counter() - start
        return out


def greedy(env: mapf_v0.MAPFParallelEnv) -> dict[str, int]:
    """Each live robot's expert move from its cell."""
    return dict(zip(env.agents, env.world.grid_moves().tolist(), strict=True))


def time_round(plain, shielded, timer: Timed, steps: int) -> tuple[float, float, float]:
    """Seconds per step of the plain env's step, the pibt decision and the yield rule."""
    t_env = t_yield = 0.0
    timer.seconds = 0.0
    for _ in range(steps):
        for env in (plain, shielded):
            if not env.agents:
                env.reset(seed=0)
        actions = greedy(plain)
        proposed = np.array(list(actions.values()), dtype=np.int64)
        start = time.perf_counter()
        yield_actions(plain.world, proposed)
        t_yield += time.perf_counter() - start
        start = time.perf_counter()
        plain.step(actions)
        t_env += time.perf_counter() - start
        shielded.step(greedy(shielded))
    return t_env / steps, timer.seconds / steps, t_yield / steps


def cost_table(agents: list[int], steps: int, rounds: int) -> None:
    print(f"one decision vs one env step, greedy actions, {steps} steps x {rounds} rounds, best kept")
    print(
        f"{'K':>5} {'map':16s} {'env step ms':>11} {'pibt ms':>8} {'yield ms':>8} "
        f"{'pibt/env':>8} {'yield/env':>9}"
    )
    for k in agents:
        kwargs = {"n_agents": k, "map_name": map_for(k), "max_steps": 10_000}
        plain = mapf_v0.parallel_env(**kwargs)
        shielded = mapf_v0.parallel_env(shield="pibt", **kwargs)
        plain.reset(seed=0)
        shielded.reset(seed=0)
        timer = Timed(shielded.shield_state)
        shielded.shield_state.actions = timer
        time_round(plain, shielded, timer, 2)  # compiles the kernels
        best = [np.inf, np.inf, np.inf]
        for _ in range(rounds):
            best = [min(b, t) for b, t in zip(best, time_round(plain, shielded, timer, steps), strict=True)]
        env_s, pibt_s, yield_s = best
        print(
            f"{k:5d} {map_for(k):16s} {env_s * 1e3:11.3f} {pibt_s * 1e3:8.3f} {yield_s * 1e3:8.3f} "
            f"{pibt_s / env_s:8.2f} {yield_s / env_s:9.2f}"
        )


def success_table(agents: list[int], episodes: int, max_steps: int | str) -> None:
    print(f"greedy-preference episodes under shield='pibt', {episodes} per size")
    print(
        f"{'K':>5} {'map':16s} {'success':>7} {'steps':>7} {'msgs/decision':>13} "
        f"{'chain max':>9} {'rounds max':>10}"
    )
    for k in agents:
        env = mapf_v0.parallel_env(n_agents=k, map_name=map_for(k), shield="pibt", max_steps=max_steps)
        wins, steps, messages, decisions, chain, rounds = 0, 0, 0, 0, 0, 0
        for episode in range(episodes):
            env.reset(seed=episode)
            while env.agents:
                deciding = int((env.shield_state.left == 0).sum())
                _, _, terminated, _, infos = env.step(greedy(env))
                steps += 1
                decisions += deciding
                messages += sum(i["shield_messages"] for i in infos.values())
                chain = max(chain, infos["agent_0"]["shield_chain"])
                rounds = max(rounds, infos["agent_0"]["shield_rounds"])
            wins += bool(terminated["agent_0"])
        print(
            f"{k:5d} {map_for(k):16s} {wins / episodes:7.2f} {steps / episodes:7.1f} "
            f"{messages / max(decisions, 1):13.2f} {chain:9d} {rounds:10d}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", default="8,32,128,512,1024", help="team sizes of the cost table")
    parser.add_argument("--steps", type=int, default=20, help="timed steps per round")
    parser.add_argument("--rounds", type=int, default=3, help="timed rounds (best kept)")
    parser.add_argument("--success-agents", default="8,32,128,512", help="team sizes of the episodes")
    parser.add_argument("--episodes", type=int, default=5, help="episodes per team size")
    parser.add_argument("--quick", action="store_true", help="small teams, few steps: a smoke test")
    args = parser.parse_args()
    if args.quick:
        cost_table([8, 32], steps=3, rounds=1)
        success_table([8], episodes=1, max_steps=30)
        return
    cost_table([int(k) for k in args.agents.split(",")], args.steps, args.rounds)
    success_table([int(k) for k in args.success_agents.split(",")], args.episodes, "auto")


if __name__ == "__main__":
    main()
