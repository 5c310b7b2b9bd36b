"""Baselines: the independent critic ignores the other agents; scripted policies do what they say."""

from __future__ import annotations

import numpy as np
import torch as th

from sb3_mapf.benchmark.scripted import ExpertPolicy, RandomPolicy
from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.guides.astar import expert_actions
from sb3_mapf.maddpg.policies import CentralCritic, IndependentCritic


def test_independent_critic_sees_only_own_obs_and_action():
    th.manual_seed(0)
    n, d, a = 3, 5, 4
    obs, act = th.randn(2, n, d), th.randn(2, n, a)
    ind = IndependentCritic(d, a, n, [16], n_critics=2)
    central = CentralCritic(d, a, n, [16], n_critics=2)
    assert ind.q_networks[0][0].in_features == d + a  # vs n * (d + a) for the central critic
    obs2, act2 = obs.clone(), act.clone()
    obs2[:, 1] += 1.0  # change agent 1 only
    act2[:, 1] -= 1.0
    for q, q2 in zip(ind(obs, act), ind(obs2, act2), strict=True):
        assert q.shape == (2, n)
        th.testing.assert_close(q[:, [0, 2]], q2[:, [0, 2]])  # others' Q unchanged
        assert not th.allclose(q[:, 1], q2[:, 1])
    # the central critic of agent 0 does react to agent 1
    assert not th.allclose(central(obs, act)[0][:, 0], central(obs2, act2)[0][:, 0])
    # the actor update path: own action replaced by ego_actions
    ego = th.randn(2, n, a)
    th.testing.assert_close(ind.q1_forward(obs, act, ego), ind.q1_forward(obs, th.zeros_like(act), ego))


def test_expert_policy_is_the_envs_expert_action():
    env = mapf_v0.parallel_env(n_agents=3, map_name="env3", max_steps=20)
    obs, _ = env.reset(seed=4)
    policy = ExpertPolicy()
    for _ in range(5):
        actions = policy(obs)
        assert [actions[a] for a in env.agents] == expert_actions(env.unwrapped.world).tolist()
        obs, *_ = env.step(actions)


def test_random_policy_is_reproducible_per_episode():
    p = RandomPolicy(seed=3)
    obs = {f"agent_{i}": np.zeros(279, dtype=np.float32) for i in range(4)}
    p.reset(None, 10)
    first = [p(obs) for _ in range(3)]
    p.reset(None, 10)
    assert [p(obs) for _ in range(3)] == first
    p.reset(None, 11)
    assert [p(obs) for _ in range(3)] != first
    assert all(0 <= v < 9 for step in first for v in step.values())
