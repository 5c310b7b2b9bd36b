"""Gradient-update throughput of MADDPG / MATD3 at the paper's sizes, against this machine's GEMM rate
and SB3's DDPG / TD3 with equal network sizes; replay memory per joint transition.

    python benchmarks/train_throughput.py [--threads 2] [--updates 6] [--agents 3 6]

Each configuration runs in float32 and in bfloat16 autocast (``MATD3(precision=...)``), side by side,
with this CPU's float32 and bfloat16 GEMM rates (bfloat16 pays only where the hardware multiplies it
natively: AVX-512 BF16 or AMX), and the minutes of gradient updates of a paper-budget run
(``configs/paper.yaml``: one update per 100 joint transitions, 5 000 episodes of at most 200 steps:
at most ``PAPER_UPDATES``; fewer when episodes end early).

Sizes: obs 279, Discrete(9) actions, batch 1024 joint transitions, actor [256, 256], central critic
4 hidden x 512 + output (five linear layers). FLOPs are counted for the matmuls only (2 per
multiply-add); a backward pass costs 2x its forward (weights and inputs), so forward + backward = 3x.

Reference: SB3's DDPG (for MADDPG) / TD3 (for MATD3) on a single-agent env whose observation is the
N stacked observations and whose action is the N stacked 9-vectors, critic and actor of the same widths,
batch ``1024 * N`` (the central critic evaluates N rows per joint transition). Costs are compared per
FLOP, since the two do different amounts of work per update.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import DDPG, TD3

OBS, ACT, BATCH, PI, QF = 279, 9, 1024, [256, 256], [512, 512, 512, 512]
#: Gradient updates of a paper-budget run at the most: 5 000 episodes x 200 joint transitions / 100.
PAPER_UPDATES = 5000 * 200 // 100


def mlp_flops(sizes: list[int], rows: int) -> float:
    """Forward matmul FLOPs of an MLP with layer sizes ``sizes`` (input ... output) on ``rows`` rows."""
    return 2.0 * rows * sum(a * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))


def update_flops(actor: list[int], critic: list[int], rows: int, n_critics: int, policy_delay: int) -> float:
    """FLOPs of one gradient update of (MA)DDPG/TD3: target actor + target critics forward, critics
    forward + backward, and every ``policy_delay`` updates the actor forward + backward through critic 1."""
    fa, fc = mlp_flops(actor, rows), mlp_flops(critic, rows)
    return fa + n_critics * fc + 3 * n_critics * fc + (3 * fa + 3 * fc) / policy_delay


def gemm_flops_per_s(rows: int, repeats: int = 20, dtype: th.dtype = th.float32) -> float:
    a, b = th.randn(rows, 512, dtype=dtype), th.randn(512, 512, dtype=dtype)
    if dtype != th.float32:  # a slow path can be 100x slower: time what one product costs first
        t = time.perf_counter()
        a @ b
        repeats = max(1, min(repeats, int(1.0 / max(time.perf_counter() - t, 1e-6))))
    for _ in range(3):
        a @ b
    t = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2.0 * rows * 512 * 512 * repeats / (time.perf_counter() - t)


def time_train(model, updates: int, warmup: int = 2) -> float:
    model.train(gradient_steps=warmup, batch_size=model.batch_size)  # allocations, first-call costs
    t = time.perf_counter()
    model.train(gradient_steps=updates, batch_size=model.batch_size)
    return (time.perf_counter() - t) / updates


def ours(
    algo_name: str, n_agents: int, updates: int, precision: str = "float32"
) -> tuple[float, float, float]:
    from sb3_mapf import MADDPG, MATD3, make_vec_env

    algo = MADDPG if algo_name == "maddpg" else MATD3
    venv = make_vec_env("mapf_v0", n_envs=1, n_agents=n_agents, map_name="env1")
    model = algo(
        "MlpPolicy", venv, batch_size=BATCH, buffer_size=4096, seed=0, device="cpu", precision=precision
    )
    model.set_logger(_null_logger())
    rng = np.random.default_rng(0)
    for _ in range(300):
        obs = rng.random((n_agents, OBS), dtype=np.float32)
        obs[:, 36:] = rng.integers(0, 3, (n_agents, OBS - 36)) * 0.5  # lattice values as in mapf_v0
        model.replay_buffer.add(
            obs, obs, rng.random((n_agents, ACT)), rng.random(n_agents), np.zeros(n_agents), [{}] * n_agents
        )
    seconds = time_train(model, updates, warmup=2 if precision == "float32" else 1)
    n_critics, delay = (1, 1) if algo_name == "maddpg" else (2, 2)
    flops = update_flops(
        [OBS, *PI, ACT], [n_agents * (OBS + ACT), *QF, 1], BATCH * n_agents, n_critics, delay
    )
    venv.close()
    return seconds, flops, model.replay_buffer.bytes_per_transition()


class _StackedEnv(gym.Env):
    def __init__(self, n_agents: int):
        self.observation_space = spaces.Box(-1, 1, (n_agents * OBS,), np.float32)
        self.action_space = spaces.Box(-1, 1, (n_agents * ACT,), np.float32)

    def reset(self, seed=None, options=None):
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        return np.zeros(self.observation_space.shape, np.float32), 0.0, False, False, {}


def sb3_reference(algo_name: str, n_agents: int, updates: int) -> tuple[float, float]:
    cls = DDPG if algo_name == "maddpg" else TD3
    env = _StackedEnv(n_agents)
    rows = BATCH * n_agents
    model = cls(
        "MlpPolicy",
        env,
        batch_size=rows,
        buffer_size=4096,
        policy_kwargs=dict(net_arch=dict(pi=PI, qf=QF)),
        seed=0,
        device="cpu",
    )
    model.set_logger(_null_logger())
    rng = np.random.default_rng(0)
    for _ in range(300):
        o = rng.random((1, n_agents * OBS), dtype=np.float32)
        model.replay_buffer.add(o, o, rng.random((1, n_agents * ACT)), rng.random(1), np.zeros(1), [{}])
    seconds = time_train(model, updates)
    n_critics, delay = (1, 1) if algo_name == "maddpg" else (2, 2)
    flops = update_flops(
        [n_agents * OBS, *PI, n_agents * ACT], [n_agents * (OBS + ACT), *QF, 1], rows, n_critics, delay
    )
    return seconds, flops


def _null_logger():
    from stable_baselines3.common.logger import configure

    return configure(None, [])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    parser.add_argument("--updates", type=int, default=6, help="timed gradient updates per configuration")
    parser.add_argument("--agents", type=int, nargs="+", default=[3, 6])
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    print(
        f"torch {th.__version__}, {args.threads} threads, batch {BATCH} joint transitions, "
        f"critic {QF} + 1, actor {PI}"
    )
    print(
        f"{'algo':7} {'N':>2} {'upd/s':>7} {'GFLOP/upd':>9} {'GFLOP/s':>8} {'GEMM GF/s':>9} {'share':>6} "
        f"{'ref upd/s':>9} {'ref GF/s':>8} {'cost/FLOP vs ref':>16}"
    )
    for n in args.agents:
        for algo in ("maddpg", "matd3"):
            gemm = gemm_flops_per_s(BATCH * n)
            sec, flops, _ = ours(algo, n, args.updates)
            ref_sec, ref_flops = sb3_reference(algo, n, args.updates)
            gemm = max(gemm, gemm_flops_per_s(BATCH * n))  # best of two, before and after
            rate, ref_rate = flops / sec, ref_flops / ref_sec
            print(
                f"{algo:7} {n:>2} {1 / sec:7.2f} {flops / 1e9:9.2f} {rate / 1e9:8.1f} {gemm / 1e9:9.1f} "
                f"{rate / gemm:6.0%} {1 / ref_sec:9.2f} {ref_rate / 1e9:8.1f} {ref_rate / rate:16.2f}"
            )
    print(
        f"\nprecision (MADDPG, {args.threads} threads): seconds per update and minutes of the "
        f"{PAPER_UPDATES} updates of a paper-budget run at the most"
    )
    print(f"{'N':>2} {'precision':9} {'GEMM GF/s':>9} {'s/upd':>7} {'vs f32':>7} {'paper min':>9}")
    for n in args.agents:
        base = None
        for precision, dtype in (("float32", th.float32), ("bfloat16", th.bfloat16)):
            gemm = gemm_flops_per_s(BATCH * n, dtype=dtype)
            sec = ours("maddpg", n, max(1, args.updates // 3) if base else args.updates, precision)[0]
            base = base or sec
            print(
                f"{n:>2} {precision:9} {gemm / 1e9:9.1f} {sec:7.3f} {sec / base:7.2f} "
                f"{sec * PAPER_UPDATES / 60:9.0f}"
            )
    # replay memory, 4 agents, the mapf_v0 observation
    from sb3_mapf.maddpg.buffers import JointReplayBuffer, ObsSegment

    box, act = spaces.Box(0, 1, (OBS,), np.float32), spaces.Discrete(ACT)
    compact = [ObsSegment(0, 36, "float32"), ObsSegment(36, OBS, "uint8", 0.5)]
    print("\nreplay memory per joint transition, 4 agents:")
    for name, segments, optimize in (
        ("float32, next obs stored (SB3 default layout)", None, False),
        ("float32, optimize_memory_usage", None, True),
        ("lattice uint8 (exact), optimize_memory_usage [default]", compact, True),
    ):
        buf = JointReplayBuffer(
            1000,
            box,
            act,
            device="cpu",
            n_envs=4,
            optimize_memory_usage=optimize,
            n_agents=4,
            obs_segments=segments,
        )
        b = buf.bytes_per_transition()
        print(f"  {name:55} {b:7.0f} B  -> 1 M joint transitions: {b * 1e6 / 1e9:5.2f} GB")


if __name__ == "__main__":
    main()
