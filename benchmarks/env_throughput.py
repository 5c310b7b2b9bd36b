"""Agent-steps per second of mapf_v0 at N = 8 ... 1024, raw and through SuperSuit, beside its peers.

For each team size N, in one run, on one map (default: MovingAI ``random-64-64-10``):

- ``raw``: ``parallel_env.step`` in a loop;
- ``vec``: ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1(..., base_class="stable_baselines3")``;
- ``ceiling``: a do-nothing ParallelEnv with the same spaces through the same pipeline (what the
  pipeline itself costs: no env can be faster through it);
- ``mpe2``: mpe2 ``simple_spread`` (discrete actions, N agents) through the same pipeline, the
  usual PettingZoo peer (up to ``--mpe2-max`` agents: its step is quadratic in Python);
- ``reset s``: wall time of one ``reset`` (placement and distance fields), not in the step rates.

Random actions; episodes are longer than the timed window, so the rates are per-step cost and
resets are timed on their own. Best of ``--repeats`` timings (the machine is shared). Ratios are
what to compare; absolute figures depend on the machine.

Usage: ``python benchmarks/env_throughput.py [--map PATH] [--agents 8 16 ...] [--quick]``
"""

from __future__ import annotations

import argparse
import importlib
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import supersuit as ss
from gymnasium import spaces
from pettingzoo import ParallelEnv

import sb3_mapf
from sb3_mapf.envs import N_ACTIONS, OBS_SIZE, mapf_v0

AGENTS = (8, 16, 32, 64, 128, 256, 512, 1024)
MAP_NAME = "random-64-64-10.map"
#: Where the benchmark map is looked for: the package's copy, then the shared benchmark folder.
MAP_SEARCH = (
    Path(sb3_mapf.__file__).resolve().parent / "envs" / "maps" / "movingai" / MAP_NAME,
    Path(sb3_mapf.__file__).resolve().parents[1] / ".." / "shared" / "movingai" / MAP_NAME,
)
#: Agent rows per vec step is kept near this by using fewer copies for big teams (memory).
VEC_ROWS = 512
WARMUP = 20


def default_map() -> str:
    for path in MAP_SEARCH:
        if path.is_file():
            return str(path)
    raise SystemExit(f"{MAP_NAME} not found in {[str(p) for p in MAP_SEARCH]}; pass --map PATH")


def simple_spread() -> Callable[..., ParallelEnv]:
    """mpe2's ``simple_spread`` factory, whichever version the install has (v4 since mpe2 1.2)."""
    import mpe2

    for name in ("simple_spread_v4", "simple_spread_v3"):
        try:
            return importlib.import_module(f"mpe2.{name}").parallel_env
        except ImportError:
            continue
    raise ImportError(f"mpe2 {getattr(mpe2, '__version__', '?')} has neither simple_spread_v4 nor _v3")


class NullEnv(ParallelEnv):
    """Does nothing, with mapf_v0's spaces: the pipeline's ceiling."""

    metadata = {"name": "null_v0", "render_modes": []}

    def __init__(self, n_agents: int, max_steps: int) -> None:
        self.possible_agents = [f"agent_{i}" for i in range(n_agents)]
        self.render_mode = None
        self.max_steps = max_steps
        self._obs_space = spaces.Box(-np.inf, np.inf, (OBS_SIZE,), np.float32)
        self._act_space = spaces.Discrete(N_ACTIONS)
        self._t = 0

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    def _obs(self):
        obs = np.zeros((len(self.possible_agents), OBS_SIZE), dtype=np.float32)
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def reset(self, seed=None, options=None):
        self.agents = list(self.possible_agents)
        self._t = 0
        return self._obs(), {a: {} for a in self.agents}

    def step(self, actions):
        self._t += 1
        done = self._t >= self.max_steps
        out = (
            self._obs(),
            dict.fromkeys(self.agents, 0.0),
            dict.fromkeys(self.agents, False),
            dict.fromkeys(self.agents, done),
            {a: {} for a in self.agents},
        )
        if done:
            self.agents = []
        return out


def vec_rate(make: Callable[[], ParallelEnv], copies: int, steps: int, repeats: int) -> float:
    venv = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(make()), copies, num_cpus=0, base_class="stable_baselines3"
    )
    venv.reset()
    rng = np.random.default_rng(0)
    actions = rng.integers(0, venv.action_space.n, size=(16, venv.num_envs))
    for k in range(WARMUP):  # compiled kernels, caches
        venv.step(actions[k % 16])
    best = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        for k in range(steps):
            venv.step(actions[k % 16])
        best = max(best, steps * venv.num_envs / (time.perf_counter() - t))
    venv.close()
    return best


def raw_rate(make: Callable[[], ParallelEnv], steps: int, repeats: int) -> tuple[float, float]:
    """Best agent-steps/s of ``env.step`` and the wall time of the first ``reset``."""
    env = make()
    t = time.perf_counter()
    env.reset(seed=0)
    reset_s = time.perf_counter() - t
    rng = np.random.default_rng(0)
    n = len(env.possible_agents)
    table = [dict(zip(env.possible_agents, row.tolist(), strict=True)) for row in rng.integers(0, 9, (16, n))]
    for k in range(WARMUP):
        env.step(table[k % 16])
    best = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        for k in range(steps):
            env.step(table[k % 16])
        best = max(best, steps * n / (time.perf_counter() - t))
    if not env.agents:
        raise RuntimeError("the episode ended inside the timed window; the rates would include a reset")
    env.close()
    return best, reset_s


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", default=None, help=f"map name or .map path (default: MovingAI {MAP_NAME})")
    parser.add_argument("--agents", type=int, nargs="+", default=list(AGENTS), help="team sizes")
    parser.add_argument("--agent-steps", type=int, default=200_000, help="agent-steps per timing")
    parser.add_argument("--repeats", type=int, default=3, help="timings per figure (best is kept)")
    parser.add_argument("--mpe2-max", type=int, default=64, help="largest N to time mpe2 at")
    parser.add_argument("--quick", action="store_true", help="tiny run (N = 8, 16, few steps): a smoke test")
    args = parser.parse_args(argv)
    if args.quick:
        args.agents = [a for a in args.agents if a <= 16] or [8]
        args.agent_steps, args.repeats = 2_000, 1
    map_name = args.map or default_map()
    warnings.simplefilter("ignore")
    spread = simple_spread()

    name = Path(map_name).name
    print(f"agent-steps/s on {name}, best of {args.repeats}, ~{args.agent_steps} agent-steps each")
    print(
        f"{'N':>5} {'copies':>6} {'raw':>9} {'vec':>9} {'ceiling':>9} {'mpe2':>9} "
        f"{'vec/mpe2':>8} {'vec/ceil':>8} {'reset s':>8}"
    )
    for n in args.agents:
        steps = max(10, args.agent_steps // n)
        copies = max(1, min(8, VEC_ROWS // n))
        vec_steps = max(10, args.agent_steps // (n * copies))
        # Long enough that no episode ends inside a timed window.
        episode = WARMUP + args.repeats * max(steps, vec_steps) + 1

        def make(n=n, episode=episode):
            return mapf_v0.parallel_env(n_agents=n, map_name=map_name, max_steps=episode)

        raw, reset_s = raw_rate(make, steps, args.repeats)
        vec = vec_rate(make, copies, vec_steps, args.repeats)
        ceiling = vec_rate(lambda n=n, e=episode: NullEnv(n, e), copies, vec_steps, args.repeats)
        if n <= args.mpe2_max:
            mpe_steps = max(10, vec_steps // 8)  # its episodes are 25 steps; resets are part of its rate
            mpe = vec_rate(lambda n=n: spread(N=n, continuous_actions=False), copies, mpe_steps, args.repeats)
            mpe_cols = f"{mpe:>9.0f} {vec / mpe:>7.1f}x"
        else:
            mpe_cols = f"{'-':>9} {'-':>8}"
        print(
            f"{n:>5} {copies:>6} {raw:>9.0f} {vec:>9.0f} {ceiling:>9.0f} {mpe_cols} "
            f"{100 * vec / ceiling:>7.0f}% {reset_s:>8.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
