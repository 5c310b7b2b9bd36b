"""Gradient-update cost of the full-stack central critic ("MlpPolicy") against the k-nearest one
("KNearestPolicy") for growing teams, side by side in one run.

    python benchmarks/critic_update_cost.py [--quick] [--agents 3 4 8 16 32 64] [--k 4] [--algo matd3]
        [--batch 256] [--repeats 2] [--device cpu|cuda]

One MATD3 (or MADDPG) gradient step of ``model.train`` (batch sampling, target, critics, delayed actor and
target updates) on CPU with one torch thread, batch 256 joint transitions, the mapf_v0 observation (279
values) and Discrete(9) actions, the default widths (actor [256, 256], critic 4 x 512 + output). The
replay buffer is filled with random observations (positions uniform in the unit square, lattice values in
multiples of 0.5), as ``train_throughput.py`` does: the cost does not depend on the values. Timing: one
cycle = ``policy_delay`` steps (so each holds one actor update); the two models' cycles alternate after a
warm-up cycle each, and the best of ``--repeats`` is kept, which filters out other jobs on a shared machine.
``--device cuda`` runs the same updates on the GPU (replay samples and networks there; the clock waits
for the device after each cycle). The
full-stack critic's input is ``N * 288`` values per agent row, the k-nearest one's ``288 + k * 289``, and
each has ``256 * N`` rows per batch: O(N²) against O(N * k). ``select`` is the k-nearest selection alone
(distances of all pairs, stable sort; no network), per update (it runs for the target critic, the critic
and every ``policy_delay``-th step for the actor).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch as th  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from train_throughput import ACT, OBS, PI, QF, _null_logger, update_flops  # noqa: E402

FULL_AGENTS = (3, 4, 8, 16, 32, 64)
QUICK_AGENTS = (3, 8)
QUICK_BATCH = 32  # --quick is the smoke test: the same code path on an eighth of the rows


def make_model(
    policy: str, n_agents: int, k: int, algo_name: str, batch: int, venv, buffer, device: str = "cpu"
):
    """A model on ``venv`` with the given critic; ``buffer`` (None: fill a new one) is shared by both."""
    from sb3_mapf import MADDPG, MATD3

    algo = MADDPG if algo_name == "maddpg" else MATD3
    kwargs = dict(critic_k=k) if policy == "KNearestPolicy" else {}
    model = algo(policy, venv, batch_size=batch, buffer_size=512, policy_kwargs=kwargs, seed=0, device=device)
    model.set_logger(_null_logger())
    if buffer is not None:
        model.replay_buffer = buffer
        return model
    rng = np.random.default_rng(0)
    for _ in range(300):
        obs = rng.random((n_agents, OBS), dtype=np.float32)
        obs[:, 36:] = rng.integers(0, 3, (n_agents, OBS - 36)) * 0.5  # lattice values as in mapf_v0
        model.replay_buffer.add(
            obs, obs, rng.random((n_agents, ACT)), rng.random(n_agents), np.zeros(n_agents), [{}] * n_agents
        )
    return model


def time_cycle(model) -> float:
    """Seconds per gradient step over one cycle of ``policy_delay`` steps (one actor update)."""
    steps = model.policy_delay
    t = time.perf_counter()
    model.train(gradient_steps=steps, batch_size=model.batch_size)
    if model.device.type == "cuda":
        th.cuda.synchronize(model.device)
    return (time.perf_counter() - t) / steps


def time_pair(full, knn, repeats: int) -> tuple[float, float]:
    """Best seconds per step of each model, their cycles interleaved after one warm-up cycle each."""
    time_cycle(full), time_cycle(knn)  # allocations, first-call costs
    best_full = best_knn = float("inf")
    for _ in range(repeats):
        best_full = min(best_full, time_cycle(full))
        best_knn = min(best_knn, time_cycle(knn))
    return best_full, best_knn


def time_selection(model, repeats: int = 5) -> float:
    """Seconds per call of the k-nearest selection on a sampled batch (best of ``repeats``)."""
    obs = model.replay_buffer.sample(model.batch_size).observations
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        model.critic.neighbours(obs)
        if model.device.type == "cuda":
            th.cuda.synchronize(model.device)
        best = min(best, time.perf_counter() - t)
    return best


def _device_name(device: str) -> str:
    return th.cuda.get_device_name(0) if device == "cuda" else "CPU"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, nargs="+", help=f"team sizes (default {FULL_AGENTS})")
    parser.add_argument("--k", type=int, default=4, help="neighbours of the k-nearest critic")
    parser.add_argument("--algo", choices=("matd3", "maddpg"), default="matd3")
    parser.add_argument("--batch", type=int, help="joint transitions per update (default 256)")
    parser.add_argument("--repeats", type=int, default=2, help="timed cycles per model and N (best kept)")
    parser.add_argument(
        "--quick", action="store_true", help=f"N = {QUICK_AGENTS}, batch {QUICK_BATCH} (the smoke test)"
    )
    parser.add_argument("--device", choices=("cpu", "cuda"), default="cpu", help="where the updates run")
    args = parser.parse_args()
    if args.device == "cuda" and not th.cuda.is_available():
        parser.error("--device cuda: torch sees no CUDA device here (torch.cuda.is_available() is False)")
    agents = args.agents or (QUICK_AGENTS if args.quick else FULL_AGENTS)
    batch = args.batch or (QUICK_BATCH if args.quick else 256)
    th.set_num_threads(1)

    from sb3_mapf import make_vec_env
    from sb3_mapf.envs.maps import random_map

    grid = random_map(32, 32, 0.1, seed=0)  # room for 64 agents; the map does not enter the update
    n_critics, delay = (1, 1) if args.algo == "maddpg" else (2, 2)
    calls = 2 + 1 / delay  # selections per update: target critic, critic, actor every `delay` steps
    print(
        f"{args.algo} on {_device_name(args.device)}, torch {th.__version__}, 1 thread, "
        f"batch {batch} joint transitions, obs {OBS}, "
        f"actions {ACT}, critic {QF} + 1, actor {PI}; best of {args.repeats} interleaved cycles"
    )
    print(
        f"| N | MlpPolicy ms/update | KNearestPolicy k={args.k} ms/update | ratio | "
        "GFLOP/update full / knn | select ms/update |"
    )
    print("|---|---|---|---|---|---|")
    for n in agents:
        venv = make_vec_env("mapf_v0", n_envs=1, n_agents=n, map_name=grid)
        full = make_model("MlpPolicy", n, args.k, args.algo, batch, venv, None, args.device)
        knn = make_model("KNearestPolicy", n, args.k, args.algo, batch, venv, full.replay_buffer, args.device)
        full_s, knn_s = time_pair(full, knn, args.repeats)
        select_s = time_selection(knn) * calls
        rows, block = batch * n, OBS + ACT
        flops_full = update_flops([OBS, *PI, ACT], [n * block, *QF, 1], rows, n_critics, delay)
        flops_knn = update_flops([OBS, *PI, ACT], [knn.critic.input_dim(), *QF, 1], rows, n_critics, delay)
        print(
            f"| {n} | {full_s * 1e3:.1f} | {knn_s * 1e3:.1f} | {full_s / knn_s:.2f}× | "
            f"{flops_full / 1e9:.1f} / {flops_knn / 1e9:.1f} | {select_s * 1e3:.1f} |",
            flush=True,
        )
        del full, knn  # the full critic's activations at N = 64 are gigabytes
        venv.close()


if __name__ == "__main__":
    main()
