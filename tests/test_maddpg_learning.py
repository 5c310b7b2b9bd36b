"""Learning test: on an open map MADDPG reaches targets that random and untrained policies miss."""

from __future__ import annotations

import pytest
import torch as th
from bench_scripts import load

from sb3_mapf import MADDPG, make_vec_env

# the benchmark's setting and measurement (benchmarks/discrete_relaxation.py), not a copy of them
_relaxation = load("discrete_relaxation")
ENV, on_target_rate = _relaxation.ENV, _relaxation.on_target_rate


@pytest.mark.slow
def test_maddpg_reaches_targets_on_open_map():
    threads = th.get_num_threads()
    th.set_num_threads(1)
    try:
        venv = make_vec_env("mapf_v0", n_envs=4, seed=0, **ENV)
        model = MADDPG(
            "MlpPolicy",
            venv,
            batch_size=256,
            learning_starts=1000,
            policy_kwargs=dict(net_arch=dict(pi=[64, 64], qf=[128, 128])),
            seed=0,
            device="cpu",
        )
        untrained = on_target_rate(model)
        random_rate = on_target_rate(None, random_policy=True)
        model.learn(15_000)  # ~1.5 CPU minutes on 2 shared cores
        trained = on_target_rate(model)
        venv.close()
    finally:
        th.set_num_threads(threads)
    assert trained >= 0.2, (trained, untrained, random_rate)
    assert trained >= max(untrained, random_rate) + 0.15, (trained, untrained, random_rate)
