"""Learning test: on an open map MADDPG reaches targets that random and untrained policies miss."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from sb3_mapf import MADDPG, make_vec_env, predict_actions
from sb3_mapf.envs import mapf_v0

ENV = dict(n_agents=2, map_name="env1", start_target_range=(1, 3), max_steps=30)


def on_target_rate(model, episodes: int = 30, random_policy: bool = False) -> float:
    """Share of agents on their target at the end of 30 fixed episodes (greedy policy)."""
    env = mapf_v0.parallel_env(**ENV)
    rng = np.random.default_rng(123)
    hits = []
    for e in range(episodes):
        obs, _ = env.reset(seed=1000 + e)
        infos = {}
        while env.agents:
            actions = {a: int(rng.integers(9)) for a in obs} if random_policy else predict_actions(model, obs)
            obs, _, _, _, infos = env.step(actions)
        hits += [infos[a]["on_target"] for a in infos]
    return float(np.mean(hits))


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
