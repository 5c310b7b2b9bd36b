"""Soak run: long training with periodic checkpoints; resident memory and open files must stay flat.

Trains MADDPG on a small, fixed setting (quickstart.yaml pinned to env1, 2 agents, 30-step
episodes, the blind A* guide, no guidance terms, actor 64-64, critic 128-128) for
``--steps`` agent-steps with a checkpoint every ``--checkpoint-freq``, and prints every
``--every`` agent-steps the resident set size (RSS) and the number of open file descriptors
(psutil). At the end: the RSS curve, the least-squares slope of RSS after the replay buffer is full
(MiB per 10^5 agent-steps; flat means ~0), and the open-file count at the first and last sample.

    nice -n 10 python benchmarks/soak.py --steps 1000000
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_mapf.config import load_config
from sb3_mapf.training.train import train

ROOT = Path(__file__).resolve().parents[1]


class MemoryProbe(BaseCallback):
    """Records (agent-steps, RSS MiB, open fds, buffer full) every ``every`` agent-steps."""

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every = every
        self.rows: list[tuple[int, float, int, bool]] = []
        self._next = 0
        self._proc = psutil.Process()
        self._start = time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every
            rss = self._proc.memory_info().rss / 2**20
            fds = self._proc.num_fds()
            full = bool(self.model.replay_buffer.full)
            self.rows.append((self.num_timesteps, rss, fds, full))
            elapsed = time.perf_counter() - self._start
            print(f"{self.num_timesteps:>9d} steps  RSS {rss:8.1f} MiB  open fds {fds:3d}  "
                  f"buffer full {full!s:5}  {elapsed:6.0f} s", flush=True)  # fmt: skip
        return True


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=1_000_000, help="agent-steps of training")
    parser.add_argument("--every", type=int, default=25_000, help="agent-steps between samples")
    parser.add_argument("--checkpoint-freq", type=int, default=100_000)
    parser.add_argument("--buffer-size", type=int, default=20_000, help="joint transitions")
    parser.add_argument("--run-dir", type=Path, default=None, help="default: a temporary directory")
    args = parser.parse_args()
    th.set_num_threads(1)
    overrides = [
        f"train.total_timesteps={args.steps}",
        f"train.checkpoint_freq={args.checkpoint_freq}",
        f"algo.buffer_size={args.buffer_size}",
        "train.n_envs=8",
        "algo.train_freq=4",
        "algo.learning_starts=2000",
        "algo.device=cpu",
        "train.progress_bar=false",
        "train.verbose=0",
        "train.loggers=[csv]",
        "train.log_interval=1000",
        # the setting of the figures in docs/RELIABILITY.md, whatever the quickstart grows into
        "env.n_agents=2",
        "env.map_name=env1",
        "env.max_steps=30",
        "env.guide=astar",
        "algo.kwargs={}",
        "algo.batch_size=256",
        "algo.actor_net=[64, 64]",
        "algo.critic_net=[128, 128]",
        "curriculum.stages=[{map_name: env1, episodes: 2000, range_begin: [1, 2], range_end: [1, 3]}]",
    ]
    config = load_config(ROOT / "configs" / "quickstart.yaml", overrides)
    probe = MemoryProbe(args.every)
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = args.run_dir or Path(tmp) / "soak"
        start = time.perf_counter()
        train(config, run_dir, callbacks=[probe])
        wall = time.perf_counter() - start
        n_ckpt = len(list((run_dir / "checkpoints").glob("step_*")))
    steps = np.array([r[0] for r in probe.rows], dtype=float)
    rss = np.array([r[1] for r in probe.rows])
    full = np.array([r[3] for r in probe.rows])
    print(f"\n{args.steps} agent-steps in {wall:.0f} s ({args.steps / wall:.0f} agent-steps/s), "
          f"checkpoint every {args.checkpoint_freq}, {n_ckpt} kept on disk")  # fmt: skip
    after = full.copy()
    if after.any():
        first = int(np.argmax(after))
        after[first] = False  # the sample at the fill itself still includes the last allocations
    if after.sum() >= 3:
        slope = np.polyfit(steps[after], rss[after], 1)[0] * 1e5
        print(f"RSS after the buffer is full: {rss[after].min():.1f} .. {rss[after].max():.1f} MiB, "
              f"slope {slope:+.2f} MiB per 10^5 agent-steps over {int(after.sum())} samples")  # fmt: skip
    else:
        print("not enough samples after the buffer filled for a slope; run longer or sample more often")
    print(f"open file descriptors: first sample {probe.rows[0][2]}, last sample {probe.rows[-1][2]}")


if __name__ == "__main__":
    main()
