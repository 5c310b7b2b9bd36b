"""JointReplayBuffer: joint transitions keep copies and agent order, next observations are right at
episode ends (also with optimize_memory_usage), compact storage is exact."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.maddpg.buffers import JointReplayBuffer, ObsSegment

N_COPIES, N_AGENTS, OBS_DIM = 2, 3, 5
OBS_SPACE = spaces.Box(-1e3, 1e3, (OBS_DIM,), np.float32)
SEGMENTS = [ObsSegment(0, 3, "float32"), ObsSegment(3, 5, "uint8", 0.5)]


def obs_at(t: int, terminal: bool = False) -> np.ndarray:
    """Observation of every slot before step t (or the terminal observation of step t)."""
    obs = np.zeros((N_COPIES, N_AGENTS, OBS_DIM), dtype=np.float32)
    obs[..., 0] = t
    obs[..., 1] = np.arange(N_COPIES)[:, None]
    obs[..., 2] = np.arange(N_AGENTS)[None, :]
    obs[..., 3] = 1.0 if terminal else 0.0
    obs[..., 4] = 0.5 * (t % 3)  # a multiple of 0.5: exact in uint8 with scale 0.5
    return obs.reshape(N_COPIES * N_AGENTS, OBS_DIM)


def fill(buffer: JointReplayBuffer, ends: list[list[bool]], timeouts: list[list[bool]]) -> None:
    for t, (end, timeout) in enumerate(zip(ends, timeouts, strict=True)):
        done = np.repeat(np.asarray(end), N_AGENTS)
        next_obs = obs_at(t + 1)
        terminal = obs_at(t, terminal=True)
        next_obs[done] = terminal[done]  # SB3 puts info["terminal_observation"] there
        infos = [{"TimeLimit.truncated": bool(d and timeout[s // N_AGENTS])} for s, d in enumerate(done)]
        action = np.full((N_COPIES * N_AGENTS, 4), t, dtype=np.float32)
        action[:, 1] = np.arange(N_COPIES * N_AGENTS)
        reward = t + 0.1 * np.tile(np.arange(N_AGENTS), N_COPIES)
        buffer.add(obs_at(t), next_obs, action, reward, done, infos)


def check_samples(buffer: JointReplayBuffer, ends, timeouts, n_steps: int, batch: int = 256) -> None:
    data = buffer.sample(batch)
    obs, nxt = data.observations.numpy(), data.next_observations.numpy()
    assert obs.shape == (batch, N_AGENTS, OBS_DIM) and data.rewards.shape == (batch, N_AGENTS)
    rows = buffer.buffer_size
    oldest = n_steps - rows + (1 if buffer.optimize_memory_usage else 0) if n_steps > rows else 0
    for b in range(batch):
        t, c = int(obs[b, 0, 0]), int(obs[b, 0, 1])
        assert oldest <= t < n_steps
        # one copy, one time step, agents in order
        np.testing.assert_array_equal(obs[b], obs_at(t).reshape(N_COPIES, N_AGENTS, OBS_DIM)[c])
        expected_next = obs_at(t, terminal=True) if ends[t][c] else obs_at(t + 1)
        np.testing.assert_array_equal(nxt[b], expected_next.reshape(N_COPIES, N_AGENTS, OBS_DIM)[c])
        np.testing.assert_allclose(data.rewards[b].numpy(), t + 0.1 * np.arange(N_AGENTS), rtol=1e-6)
        np.testing.assert_array_equal(data.actions[b, :, 1].numpy(), c * N_AGENTS + np.arange(N_AGENTS))
        true_done = float(ends[t][c] and not timeouts[t][c])
        np.testing.assert_array_equal(data.dones[b].numpy(), [true_done] * N_AGENTS)


episodes = st.integers(1, 30).flatmap(
    lambda n: st.tuples(
        st.lists(st.lists(st.booleans(), min_size=N_COPIES, max_size=N_COPIES), min_size=n, max_size=n),
        st.lists(st.lists(st.booleans(), min_size=N_COPIES, max_size=N_COPIES), min_size=n, max_size=n),
    )
)


@settings(max_examples=25, deadline=None)
@given(episodes, st.integers(2, 12), st.booleans(), st.booleans())
def test_joint_transitions_round_trip(data, rows, optimize, compact):
    ends, timeouts = data
    buffer = JointReplayBuffer(
        rows * N_COPIES,
        OBS_SPACE,
        spaces.Box(-1, 1, (4,), np.float32),
        device="cpu",
        n_envs=N_COPIES * N_AGENTS,
        optimize_memory_usage=optimize,
        n_agents=N_AGENTS,
        obs_segments=SEGMENTS if compact else None,
        strict=True,
    )
    fill(buffer, ends, timeouts)
    check_samples(buffer, ends, timeouts, len(ends))
    if compact:
        assert buffer.observations[1].dtype == np.uint8


def test_compact_storage_exact_or_promoted():
    kwargs = dict(device="cpu", n_envs=N_COPIES * N_AGENTS, n_agents=N_AGENTS, obs_segments=SEGMENTS)
    buffer = JointReplayBuffer(10, OBS_SPACE, spaces.Discrete(4), **kwargs)
    fill(buffer, [[False, False]] * 3, [[False, False]] * 3)
    assert buffer.observations[1].dtype == np.uint8
    bad = obs_at(3)
    bad[:, 4] = 0.3  # not a multiple of 0.5
    with pytest.warns(UserWarning, match="not exactly storable"):
        buffer.add(bad, obs_at(4), np.zeros((6, 4)), np.zeros(6), np.zeros(6), [{}] * 6)
    assert buffer.obs_segments[1].dtype == "float32" and buffer.observations[1].dtype == np.float32
    # earlier rows survive the promotion exactly, the new row is stored as given
    np.testing.assert_array_equal(
        buffer._decode([p[0] for p in buffer.observations]).reshape(6, 5), obs_at(0)
    )
    np.testing.assert_array_equal(buffer._decode([p[3] for p in buffer.observations]).reshape(6, 5), bad)
    strict = JointReplayBuffer(10, OBS_SPACE, spaces.Discrete(4), strict=True, **kwargs)
    with pytest.raises(ValueError, match="obs_segments=None"):
        strict.add(bad, obs_at(4), np.zeros((6, 4)), np.zeros(6), np.zeros(6), [{}] * 6)


def test_bytes_per_joint_transition_mapf_layout():
    """4 agents, 36 float32 + 243 uint8 values, 9-dim actions, next obs not stored:
    4 * (36 * 4 + 243) obs + 4 * 9 * 4 actions + 3 * 4 * 4 reward/done/timeout = 1740 bytes."""
    buffer = JointReplayBuffer(
        1000,
        spaces.Box(0, 1, (279,), np.float32),
        spaces.Discrete(9),
        device="cpu",
        n_envs=8,
        optimize_memory_usage=True,
        n_agents=4,
        obs_segments=[ObsSegment(0, 36, "float32"), ObsSegment(36, 279, "uint8", 0.5)],
    )
    assert buffer.bytes_per_transition() == 1740
    assert buffer.buffer_size == 500 and buffer.n_copies == 2


def test_bad_arguments():
    with pytest.raises(ValueError, match="multiple of n_agents"):
        JointReplayBuffer(10, OBS_SPACE, spaces.Discrete(3), n_envs=5, n_agents=3)
    with pytest.raises(ValueError, match="tile"):
        JointReplayBuffer(
            10, OBS_SPACE, spaces.Discrete(3), n_envs=3, n_agents=3, obs_segments=[(0, 2), (3, 5)]
        )
    with pytest.raises(ValueError, match="flat Box"):
        JointReplayBuffer(10, spaces.Discrete(4), spaces.Discrete(3), n_envs=3, n_agents=3)
    with pytest.raises(ValueError, match="empty"):
        JointReplayBuffer(10, OBS_SPACE, spaces.Discrete(3), n_envs=3, n_agents=3).sample(4)
