"""The k-nearest central critic: which agents it selects (by hand), its input layout, invariances,
learn runs on the toy env and mapf_v0, save/load, bad input and the update-cost benchmark's smoke run."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
import torch as th
from hypothesis import given, settings
from hypothesis import strategies as st
from toy_envs import ToyParallelEnv

from sb3_mapf import MADDPG, MATD3, make_vec_env, predict_actions
from sb3_mapf.maddpg.neighbours import nearest_agents
from sb3_mapf.maddpg.policies import CentralCritic, KNearestCritic, KNearestPolicy

ROOT = Path(__file__).resolve().parents[1]
TOY_POSITION = (3, 4)  # ToyParallelEnv: [tag, agent_index, step, position, target, ...]
TINY = dict(
    batch_size=16,
    learning_starts=30,
    buffer_size=500,
    seed=0,
    device="cpu",
)


def _knn_kwargs(**extra) -> dict:
    return dict(net_arch=dict(pi=[16], qf=[16]), critic_k=2, critic_position_slice=TOY_POSITION, **extra)


# -- selection ----------------------------------------------------------------------------------------
ROW_DISTINCT = [(0, 0), (1, 0), (3, 0), (0, 2)]
ROW_TIES = [(0, 0), (1, 0), (-1, 0), (-1, 1)]


def test_nearest_agents_by_hand():
    pos = th.tensor([ROW_DISTINCT, ROW_TIES], dtype=th.float32)
    index, present = nearest_agents(pos, k=3)
    assert index.tolist() == [
        # distances row 0: agent 0 -> 1: 1, 2: 3, 3: 2; agent 1 -> 0: 1, 2: 2, 3: 2.24; agent 2 -> 0: 3,
        # 1: 2, 3: 3.61; agent 3 -> 0: 2, 1: 2.24, 2: 3.61
        [[1, 3, 2], [0, 2, 3], [1, 0, 3], [0, 1, 2]],
        # row 1 has ties; they keep the ego-relative order (j - i) mod 4: agent 0: 1 and 2 at 1 -> 1, 2;
        # agent 2: 3 (m = 1) and 0 (m = 2) both at 1 -> 3 before 0, although 0 has the lower index
        [[1, 2, 3], [0, 2, 3], [3, 0, 1], [2, 0, 1]],
    ]
    assert present.all()


def test_nearest_agents_radius_marks_nobody():
    pos = th.tensor([ROW_DISTINCT], dtype=th.float32)
    index, present = nearest_agents(pos, k=2, radius=2.1)
    # agent 2's second nearest (0 at 3) and agent 3's (1 at 2.24) are beyond 2.1: nobody, index 0
    assert present.tolist() == [[[True, True], [True, True], [True, False], [True, False]]]
    assert index.tolist() == [[[1, 3], [0, 2], [1, 0], [0, 0]]]


@pytest.mark.parametrize("n_agents", [1, 2, 3])
def test_nearest_agents_pads_small_teams(n_agents):
    pos = th.arange(n_agents, dtype=th.float32).reshape(1, n_agents, 1)  # on a line, 1 apart
    index, present = nearest_agents(pos, k=4)
    assert index.shape == present.shape == (1, n_agents, 4)
    assert present.sum(-1).tolist() == [[n_agents - 1] * n_agents]
    assert not present[..., n_agents - 1 :].any() and not index[..., n_agents - 1 :].any()
    if n_agents == 3:  # the middle agent: 0 and 2 tie at 1, ego-relative order 2 (m = 1) before 0
        assert index[0, :, :2].tolist() == [[1, 2], [2, 0], [1, 0]]


def _reference(pos: np.ndarray, k: int, radius: float | None) -> tuple[list, list]:
    """Brute force: sort the others by (squared distance, (j - i) mod N)."""
    batch, n, _ = pos.shape
    index = np.zeros((batch, n, k), dtype=np.int64)
    present = np.zeros((batch, n, k), dtype=bool)
    for b, i in itertools.product(range(batch), range(n)):
        others = sorted(
            (j for j in range(n) if j != i),
            key=lambda j: (int(((pos[b, j] - pos[b, i]) ** 2).sum()), (j - i) % n),
        )
        for slot, j in enumerate(others[:k]):
            if radius is None or ((pos[b, j] - pos[b, i]) ** 2).sum() <= radius**2:
                index[b, i, slot], present[b, i, slot] = j, True
    return index.tolist(), present.tolist()


@settings(max_examples=40, deadline=None)
@given(
    batch=st.integers(1, 3),
    n=st.integers(1, 9),
    k=st.integers(1, 5),
    radius=st.none() | st.floats(0.5, 4.0),
    seed=st.integers(0, 2**16),
    max_pairs=st.sampled_from([1, 7, 1 << 20]),
)
def test_nearest_agents_matches_brute_force(batch, n, k, radius, seed, max_pairs):
    # integer positions on a small grid: many exact ties, and float32 distances are exact
    pos = np.random.default_rng(seed).integers(-3, 4, size=(batch, n, 2))
    index, present = nearest_agents(th.as_tensor(pos, dtype=th.float32), k, radius, max_pairs=max_pairs)
    assert (index.tolist(), present.tolist()) == _reference(pos, k, radius)


# -- critic input ---------------------------------------------------------------------------------------
def test_joint_input_by_hand():
    """[o_i, a_i] then [1, o_j, a_j] per neighbour, nearest first, [0, 0...] for nobody."""
    critic = KNearestCritic(3, 1, 3, net_arch=[4], n_critics=1, k=3, position_slice=(0, 1))
    # agents on a line at 0, 5, 1; feature 1 = 10 * agent, feature 2 = 1; action = -(agent + 1)
    obs = th.tensor([[[0.0, 0.0, 1.0], [5.0, 10.0, 1.0], [1.0, 20.0, 1.0]]])
    actions = th.tensor([[[-1.0], [-2.0], [-3.0]]])
    x = critic.joint_input(obs, actions)
    assert x.shape == (1, 3, critic.input_dim()) == (1, 3, 4 + 3 * 5)
    nobody = [0.0] * 5
    assert x[0].tolist() == [
        [0, 0, 1, -1] + [1, 1, 20, 1, -3] + [1, 5, 10, 1, -2] + nobody,  # agent 0: 2 (at 1), 1 (at 5)
        [5, 10, 1, -2] + [1, 1, 20, 1, -3] + [1, 0, 0, 1, -1] + nobody,  # agent 1: 2 (at 4), 0 (at 5)
        [1, 20, 1, -3] + [1, 0, 0, 1, -1] + [1, 5, 10, 1, -2] + nobody,  # agent 2: 0 (at 1), 1 (at 4)
    ]
    # the actor update: only each agent's own action (block 0) is replaced
    ego = th.tensor([[[7.0], [8.0], [9.0]]])
    y = critic.joint_input(obs, actions, ego_actions=ego)
    assert y[0, :, 3].tolist() == [7, 8, 9]
    assert th.equal(y[..., :3], x[..., :3]) and th.equal(y[..., 4:], x[..., 4:])


def test_radius_hides_far_agents():
    """An agent beyond the radius is "nobody": its observation and action do not change Q_i."""
    th.manual_seed(0)
    critic = KNearestCritic(3, 2, 3, net_arch=[8], n_critics=2, k=2, radius=1.5, position_slice=(0, 1))
    obs = th.tensor([[[0.0, 1.0, 2.0], [1.0, 3.0, 4.0], [9.0, 5.0, 6.0]]])
    actions = th.randn(1, 3, 2)
    q = critic(obs, actions)
    obs2, actions2 = obs.clone(), actions.clone()
    obs2[0, 2, 1:] = th.tensor([-7.0, 40.0])
    actions2[0, 2] = th.tensor([3.0, -3.0])
    q2 = critic(obs2, actions2)
    for a, b in zip(q, q2, strict=True):
        assert th.equal(a[:, :2], b[:, :2])  # agents 0 and 1 do not see agent 2 (8 and 9 away)
        assert not th.equal(a[:, 2], b[:, 2])  # agent 2 sees itself


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 7), k=st.integers(1, 4), seed=st.integers(0, 2**16))
def test_q_does_not_depend_on_agent_numbering(n, k, seed):
    """Renumbering the agents renumbers Q (continuous positions: distinct distances almost surely)."""
    gen = th.Generator().manual_seed(seed)
    critic = KNearestCritic(4, 3, n, net_arch=[8], n_critics=1, k=k, position_slice=(0, 2))
    obs, actions = th.rand(2, n, 4, generator=gen), th.randn(2, n, 3, generator=gen)
    perm = th.randperm(n, generator=gen)
    (q,), (q_perm,) = critic(obs, actions), critic(obs[:, perm], actions[:, perm])
    th.testing.assert_close(q_perm, q[:, perm], rtol=0, atol=1e-6)


def test_full_critic_would_fail_the_numbering_test():
    """The check above can fail: the full-stack critic's Q_i depends on the order of the others."""
    th.manual_seed(0)
    critic = CentralCritic(4, 3, 4, net_arch=[8], n_critics=1)
    obs, actions = th.rand(2, 4, 4), th.randn(2, 4, 3)
    perm = th.tensor([0, 2, 1, 3])
    (q,), (q_perm,) = critic(obs, actions), critic(obs[:, perm], actions[:, perm])
    assert not th.allclose(q_perm, q[:, perm], atol=1e-6)


def test_any_team_size_one_network():
    """The input size does not depend on N: the same weights evaluate teams of 1, 3 and 40."""
    critic = KNearestCritic(4, 3, 3, net_arch=[8], n_critics=2, k=4)
    for n in (1, 3, 40):
        q = critic(th.rand(5, n, 4), th.rand(5, n, 3))
        assert len(q) == 2 and all(v.shape == (5, n) and th.isfinite(v).all() for v in q)


# -- learning, saving, loading ------------------------------------------------------------------------
@pytest.mark.parametrize("algo", [MADDPG, MATD3])
@pytest.mark.parametrize("n_agents", [1, 3])
def test_learn_on_toy_env(algo, n_agents):
    venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=0, n_agents=n_agents)
    model = algo("KNearestPolicy", venv, policy_kwargs=_knn_kwargs(), **TINY)
    assert type(model.policy) is KNearestPolicy and isinstance(model.critic, KNearestCritic)
    assert model.critic.position_slice == TOY_POSITION and model.critic.k == 2
    before = th.cat([p.detach().flatten() for p in model.critic.parameters()])
    model.learn(60 * n_agents)  # 30 vec steps, learning from agent-step 30
    assert model._n_updates == 30 - 30 // (2 * n_agents)
    after = th.cat([p.detach().flatten() for p in model.critic.parameters()])
    assert not th.equal(before, after)


def test_learn_on_mapf_v0_six_agents_k2():
    venv = make_vec_env("mapf_v0", n_envs=1, seed=0, n_agents=6, map_name="env1", max_steps=20)
    kwargs = dict(net_arch=dict(pi=[32], qf=[32]), critic_k=2, critic_radius=0.5)
    model = MATD3("KNearestPolicy", venv, policy_kwargs=kwargs, **TINY)
    # the position slice comes from the env's obs_layout (or mapf_v0's personal[0:2])
    assert model.critic.position_slice == (0, 2) and model.critic.radius == 0.5
    assert model.critic.input_dim() == (279 + 9) + 2 * (1 + 279 + 9)
    model.learn(180)
    assert model._n_updates == 30 - 5
    data = model.replay_buffer.sample(8)
    index, present = model.critic.neighbours(data.observations)
    assert index.shape == (8, 6, 2) and present.any()
    assert th.isfinite(th.stack(model.critic(data.observations, data.actions))).all()


class PositionLayout(NamedTuple):
    position: slice


class LaidOutToyEnv(ToyParallelEnv):
    """The toy env publishing where its position is, as mapf_v0's ObsLayout will."""

    obs_layout = PositionLayout(position=slice(*TOY_POSITION))


def test_position_slice_comes_from_obs_layout_without_touching_the_callers_dict():
    kwargs = dict(net_arch=[8], critic_k=2)
    model = MATD3("KNearestPolicy", make_vec_env(LaidOutToyEnv, n_agents=3), policy_kwargs=kwargs, **TINY)
    assert model.critic.position_slice == TOY_POSITION
    assert "critic_position_slice" not in kwargs  # so the second model below reads its own env
    other = MATD3("KNearestPolicy", make_vec_env(ToyParallelEnv, n_agents=3), policy_kwargs=kwargs, **TINY)
    assert other.critic.position_slice == (0, 2)  # no obs_layout: mapf_v0's personal[0:2]


def test_save_load_round_trip_and_acting_with_other_team_sizes(tmp_path):
    venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=0, n_agents=3)
    model = MATD3("KNearestPolicy", venv, policy_kwargs=_knn_kwargs(critic_radius=2.5), **TINY)
    model.learn(150)
    model.save(tmp_path / "knn.zip")
    loaded = MATD3.load(tmp_path / "knn.zip", device="cpu")
    assert type(loaded.policy) is KNearestPolicy
    critic = loaded.critic
    assert (critic.k, critic.radius, critic.position_slice) == (2, 2.5, TOY_POSITION)
    for name, tensor in model.policy.state_dict().items():
        assert th.equal(tensor, loaded.policy.state_dict()[name]), name
    data = model.replay_buffer.sample(8)
    q, q_loaded = model.critic(data.observations, data.actions), critic(data.observations, data.actions)
    for a, b in zip(q, q_loaded, strict=True):
        assert th.equal(a, b)
    for n in (1, 4, 7):  # the shared actor acts for any team size
        obs, _ = ToyParallelEnv(n_agents=n).reset(seed=n)
        actions = predict_actions(loaded, obs)
        expected, _ = model.predict(np.stack(list(obs.values())))
        assert list(actions.values()) == list(expected)
    loaded.set_env(make_vec_env(ToyParallelEnv, n_envs=2, n_agents=3))
    loaded.learn(60, reset_num_timesteps=False)
    assert loaded.num_timesteps == 150 + 60


# -- bad input -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(critic_k=0), "critic_k must be a positive integer, got 0"),
        (dict(critic_k=2.5), "critic_k must be a positive integer, got 2.5"),
        (dict(critic_radius=-1.0), r"critic_radius must be a positive number or None .*got -1.0"),
        (dict(critic_radius="far"), "critic_radius must be a positive number or None .*got 'far'"),
        (dict(critic_position_slice=(4, 2)), r"critic_position_slice \(4, 2\) must satisfy 0 <= start"),
        (dict(critic_position_slice=(0, 7)), r"stop <= 6 \(the observation size\)"),
        (dict(critic_position_slice="xy"), "critic_position_slice must be \\(start, stop\\), got 'xy'"),
    ],
)
def test_bad_critic_options_are_clear_errors(kwargs, match):
    venv = make_vec_env(ToyParallelEnv, n_envs=1, n_agents=3)
    with pytest.raises(ValueError, match=match):
        MATD3("KNearestPolicy", venv, policy_kwargs=dict(net_arch=[8], **kwargs), **TINY)


# -- benchmark --------------------------------------------------------------------------------------------
def test_update_cost_benchmark_quick_runs():
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "critic_update_cost.py"), "--quick"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
        check=True,
    ).stdout
    assert "MlpPolicy" in out and "KNearestPolicy" in out and "ratio" in out
    rows = [line.split("|") for line in out.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [int(r[1]) for r in rows] == [3, 8]
    for r in rows:  # ms for both critics and their ratio are numbers
        full, knn, ratio = (float(v.strip().rstrip("×")) for v in r[2:5])
        assert full > 0 and knn > 0 and ratio == pytest.approx(full / knn, rel=0.02)


@pytest.mark.skipif(th.cuda.is_available(), reason="checks the refusal on a machine without CUDA")
def test_update_cost_benchmark_refuses_cuda_without_a_device():
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "critic_update_cost.py"), "--quick", "--device", "cuda"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert done.returncode == 2 and "--device cuda: torch sees no CUDA device" in done.stderr
