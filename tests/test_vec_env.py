"""The SuperSuit pipeline and our fixes (DESIGN.md §4): each test shows plain SuperSuit 3.11 failing."""

from __future__ import annotations

import numpy as np
import pytest
import supersuit as ss
from stable_baselines3.common.vec_env import VecMonitor
from toy_envs import HeterogeneousEnv, ToyParallelEnv

from sb3_mapf.vec_env import AgentSetChangedError, make_vec_env


def plain_supersuit(n_envs: int = 2, num_cpus: int = 0, **kwargs):
    venv = ss.pettingzoo_env_to_vec_env_v1(ToyParallelEnv(**kwargs))
    return ss.concat_vec_envs_v1(venv, n_envs, num_cpus=num_cpus, base_class="stable_baselines3")


def greedy_actions(obs: np.ndarray) -> np.ndarray:
    """Move every agent toward its target (obs[3] position, obs[4] target): episodes terminate."""
    return (np.sign(obs[:, 4] - obs[:, 3]) + 1).astype(np.int64)


def test_layout_and_n_agents():
    venv = make_vec_env(ToyParallelEnv, n_envs=3, n_agents=2, monitor=False)
    assert venv.n_agents == 2 and venv.n_copies == 3 and venv.num_envs == 6
    venv.set_attr("tag", 7.0, indices=[2, 3])  # both agents of copy 1
    obs = venv.reset()
    # slot = copy * N + agent: column 0 is the copy's tag, column 1 the agent index
    np.testing.assert_array_equal(obs[:, 0], [0, 0, 7, 7, 0, 0])
    np.testing.assert_array_equal(obs[:, 1], [0, 1, 0, 1, 0, 1])
    venv.close()


@pytest.mark.parametrize("num_cpus", [0, 2])
def test_seed_reproducible(num_cpus):
    with pytest.raises(AttributeError, match="seed"):
        plain_supersuit(num_cpus=0).seed(0)  # SuperSuit never calls VecEnvWrapper.__init__

    def rollout(seed):
        venv = make_vec_env(ToyParallelEnv, n_envs=4, seed=seed, num_cpus=num_cpus, n_agents=2, max_steps=3)
        frames = [venv.reset()]
        for _ in range(7):  # crosses auto-resets: those continue each copy's seeded RNG
            frames.append(venv.step(np.ones(venv.num_envs, dtype=np.int64))[0])
        venv.close()
        return np.stack(frames)

    a, b, c = rollout(3), rollout(3), rollout(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # copy c is seeded with seed + c: all copies differ (SuperSuit's worker seeds overlap, see below)
    starts = a[0, :, 3:5].reshape(4, -1)
    assert len({tuple(s) for s in starts}) == 4
    # copy 1 of seed 3 is copy 0 of seed 4
    np.testing.assert_array_equal(a[0, 2:4], c[0, 0:2])


def test_plain_supersuit_worker_seeds_overlap():
    """SuperSuit gives worker w seed + w and its copies seed + w + j: copies 1 and 2 start alike."""
    plain = plain_supersuit(n_envs=4, num_cpus=2, n_agents=2)
    obs, _ = plain.venv.reset(seed=3)
    np.testing.assert_array_equal(obs[2:4], obs[4:6])
    plain.close()
    ours = make_vec_env(ToyParallelEnv, n_envs=4, seed=3, num_cpus=2, n_agents=2)
    obs = ours.reset()
    assert not np.array_equal(obs[2:4, 3:5], obs[4:6, 3:5])
    ours.close()


@pytest.mark.parametrize("num_cpus", [0, 2])
def test_timeouts_are_reported(num_cpus):
    # terminate=False: the episode can only end by the time limit, whatever the (unseeded) starts
    plain = plain_supersuit(n_envs=1, n_agents=2, max_steps=2, terminate=False)
    plain.reset()
    plain.step(np.ones(2, dtype=np.int64))
    _, _, dones, infos = plain.step(np.ones(2, dtype=np.int64))
    assert dones.all() and "TimeLimit.truncated" not in infos[0]  # the SuperSuit fault

    venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=0, num_cpus=num_cpus, n_agents=2, max_steps=2)
    venv.reset()
    venv.step(np.ones(4, dtype=np.int64))  # "stay" twice: only agents starting on target arrive
    obs, _, dones, infos = venv.step(np.ones(4, dtype=np.int64))
    assert dones.dtype == bool and dones.all()
    assert all("terminal_observation" in info for info in infos)
    # a copy whose agents did not all arrive is truncated, not terminated
    for c in range(2):
        far = any(infos[c * 2 + i]["dist"] >= 0.5 for i in range(2))
        assert all(infos[c * 2 + i]["TimeLimit.truncated"] is far for i in range(2))
    venv.close()


def test_termination_is_not_a_timeout():
    venv = make_vec_env(ToyParallelEnv, n_envs=2, seed=1, n_agents=2, max_steps=50)
    obs = venv.reset()
    seen = 0
    for _ in range(20):
        obs, _, dones, infos = venv.step(greedy_actions(obs))
        for i in np.flatnonzero(dones):
            assert infos[i]["TimeLimit.truncated"] is False
            assert infos[i]["terminal_observation"][3] == infos[i]["terminal_observation"][4]
            seen += 1
    assert seen > 0
    venv.close()


@pytest.mark.parametrize("num_cpus", [0, 2])
def test_get_set_attr_env_method_set_options(num_cpus):
    plain = plain_supersuit(num_cpus=0)
    with pytest.raises(AttributeError):
        plain.env_method("configure", map_name="env2")
    venv = make_vec_env(ToyParallelEnv, n_envs=3, num_cpus=num_cpus, n_agents=2)
    # get_attr: one value per slot
    assert venv.get_attr("n_agents") == [2] * 6
    assert venv.get_attr("max_steps", indices=[5]) == [8]
    # set_attr reaches the env that produces observations (also inside worker processes)
    venv.set_attr("tag", 9.0, indices=[4])
    assert venv.get_attr("tag") == [0, 0, 0, 0, 9.0, 9.0]
    np.testing.assert_array_equal(venv.reset()[:, 0], [0, 0, 0, 0, 9, 9])
    # env_method runs once per copy covered by the slots, one result per slot
    res = venv.env_method("configure", map_name="env2", indices=[0, 1, 3])
    assert res == [{"map_name": "env2"}] * 3
    assert venv.get_attr("configured") == [{"map_name": "env2"}] * 4 + [{}] * 2
    res = venv.env_method("configure", start_target_range=(1, 2))
    assert res[0] == {"map_name": "env2", "start_target_range": (1, 2)}
    # set_options: given to each copy's next reset only
    venv.set_options({"level": 3})
    venv.reset()
    assert venv.get_attr("last_options") == [{"level": 3}] * 6
    venv.reset()
    assert venv.get_attr("last_options") == [None] * 6
    # errors from inside the env come back as themselves
    with pytest.raises(AttributeError, match="nonexistent"):
        venv.env_method("nonexistent")
    with pytest.raises(IndexError, match="out of range"):
        venv.get_attr("tag", indices=[6])
    venv.close()


def test_monitor_episode_reward_per_slot():
    venv = make_vec_env(ToyParallelEnv, n_envs=1, seed=0, n_agents=2, max_steps=3)
    assert isinstance(venv, VecMonitor) and venv.n_agents == 2
    venv.reset()
    totals = np.zeros(2)
    for _ in range(3):
        _, rewards, dones, infos = venv.step(np.array([2, 0]))
        totals += rewards
    assert dones.all()
    for i in range(2):
        assert infos[i]["episode"]["l"] == 3
        assert infos[i]["episode"]["r"] == pytest.approx(totals[i], abs=1e-5)
    venv.close()


def test_bad_envs():
    with pytest.raises(ValueError, match="observation space"):
        make_vec_env(HeterogeneousEnv, n_agents=3)
    with pytest.raises(ValueError, match="Unknown env name"):
        make_vec_env("nope_v0")
    with pytest.raises(ValueError, match="n_envs"):
        make_vec_env(ToyParallelEnv, n_envs=0)
    with pytest.raises(TypeError, match="ParallelEnv"):
        make_vec_env(lambda: object())
    # plain SuperSuit dies on an agent-dropping env with a bare AssertionError; we name the problem
    # terminate=False: an unseeded start with every agent on target would end the episode first
    plain = plain_supersuit(n_envs=1, drop_agent_at=2, terminate=False)
    plain.reset()
    plain.step(np.ones(3, dtype=np.int64))
    with pytest.raises(AssertionError):
        plain.step(np.ones(3, dtype=np.int64))
    venv = make_vec_env(ToyParallelEnv, drop_agent_at=2, terminate=False)
    venv.reset()
    venv.step(np.ones(3, dtype=np.int64))
    with pytest.raises(AgentSetChangedError, match="agent_0"):
        venv.step(np.ones(3, dtype=np.int64))
