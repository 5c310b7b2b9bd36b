"""The paper's per-robot termination (``arrival="parked"`` / ``"acting"``) against the team's (``"team"``)."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.options import ARRIVALS
from sb3_mapf.maddpg.buffers import JointReplayBuffer

E, N, W = 1, 3, 5
# robot 0 is one cell west of its target (2 steps east at 0.5 cells/step); robot 1 is 3 cells south
SCENARIO = {"starts": [(0, 0), (5, 5)], "targets": [(1, 0), (5, 8)]}


def _env(arrival: str, **kwargs):
    return mapf_v0.parallel_env(n_agents=2, map_name="env1", scenario=SCENARIO, arrival=arrival, **kwargs)


def _run(env, moves: list[tuple[int, int]]):
    env.reset(seed=0)
    out = []
    for a0, a1 in moves:
        out.append(env.step({"agent_0": a0, "agent_1": a1}))
        if not env.agents:
            break
    return out


@pytest.mark.parametrize("arrival", ["parked", "acting"])
def test_a_robot_is_done_at_its_arrival_and_paid_nothing_after(arrival):
    team = _run(_env("team"), [(E, N)] * 2)
    steps = _run(_env(arrival), [(E, N), (E, N), (0, N), (0, N), (0, N), (0, N)])
    # the arrival step pays Eq. 19 exactly as the team rule does (no terminal completion before the end)
    assert steps[1][1]["agent_0"] == pytest.approx(team[1][1]["agent_0"])
    assert [s[4]["agent_0"]["agent_done"] for s in steps] == [False, True, False, False, False, False]
    for _, rew, _, _, infos in steps[2:]:
        assert rew["agent_0"] == 0.0
        assert all(v == 0.0 for v in infos["agent_0"]["reward_terms"].values())
    # robot 1 arrives at step 6, which ends the team's episode; no completion is added to its reward
    assert [s[4]["agent_1"]["agent_done"] for s in steps] == [False] * 5 + [True]
    assert steps[-1][2] == {"agent_0": True, "agent_1": True}
    assert steps[-1][4]["agent_1"]["reward_terms"]["terminal"] == 0.0
    assert steps[-1][1]["agent_1"] == pytest.approx(sum(steps[-1][4]["agent_1"]["reward_terms"].values()))


def test_parked_robot_holds_still_and_acting_robot_moves_on():
    moves = [(E, N), (E, N), (W, N), (W, N)]
    parked, acting = _env("parked"), _env("acting")
    p = _run(parked, moves)
    a = _run(acting, moves)
    assert parked.world.pos[0] == pytest.approx([1.5, 0.5])  # stop executed after arrival
    assert [s[4]["agent_0"]["executed_action"] for s in p] == [E, E, 0, 0]
    assert acting.world.pos[0] == pytest.approx([0.5, 0.5])  # it walked back off its target
    assert "executed_action" not in a[0][4]["agent_0"]
    assert not a[-1][4]["agent_0"]["on_target"] and a[-1][1]["agent_0"] == 0.0


def test_team_episode_ends_when_every_robot_has_arrived_once():
    # robot 0 arrives and leaves its target; the team ends at robot 1's arrival all the same
    steps = _run(_env("acting"), [(E, N), (E, N), (W, N), (W, N), (W, N), (W, N)])
    assert len(steps) == 6 and steps[-1][2]["agent_0"] and not steps[-1][4]["agent_0"]["on_target"]
    # under the team's rule the same moves do not end it
    team = _run(_env("team"), [(E, N), (E, N), (W, N), (W, N), (W, N), (W, N)])
    assert not any(team[-1][2].values())


def test_unknown_arrival_names_the_choices():
    with pytest.raises(
        ValueError, match=r"arrival must be one of \['team', 'parked', 'acting'\], got 'park'"
    ):
        mapf_v0.parallel_env(arrival="park")


@settings(max_examples=15, deadline=None)
@given(arrival=st.sampled_from(ARRIVALS), seed=st.integers(0, 10_000))
def test_reward_is_its_terms_and_done_comes_once_per_robot(arrival, seed):
    env = mapf_v0.parallel_env(n_agents=4, map_name="env2", arrival=arrival, max_steps=60)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    dones = dict.fromkeys(env.possible_agents, 0)
    while env.agents:
        _, rew, term, _, infos = env.step({a: int(rng.integers(9)) for a in env.agents})
        for a in rew:
            assert rew[a] == pytest.approx(sum(infos[a]["reward_terms"].values()))
            dones[a] += infos[a].get("agent_done", False)
    if arrival == "team":
        assert not any(dones.values())
    else:
        assert all(d <= 1 for d in dones.values())
        assert (all(d == 1 for d in dones.values())) == all(term.values())


def test_buffer_stores_a_robots_own_termination_and_keeps_team_time_outs():
    box = spaces.Box(0, 1, (3,), np.float32)
    buf = JointReplayBuffer(
        8, box, spaces.Discrete(9), device="cpu", n_envs=2, n_agents=2, optimize_memory_usage=True
    )
    obs = np.zeros((2, 3), np.float32)
    act = np.zeros((2, 9), np.float32)
    own = [{"agent_done": True}, {}]
    buf.add(obs, obs + 0.5, act, np.ones(2), np.zeros(2), own)
    assert buf.dones[0, 0].tolist() == [1.0, 0.0] and not buf.final_observations  # the team goes on
    # the team times out at the step robot 1 arrives: robot 1 terminated, robot 0 is bootstrapped
    ends = [{"TimeLimit.truncated": True}, {"TimeLimit.truncated": True, "agent_done": True}]
    buf.add(obs, obs + 1.0, act, np.ones(2), np.ones(2), ends)
    assert buf.timeouts[1, 0].tolist() == [1.0, 0.0]
    assert (1, 0) in buf.final_observations
    data = buf._get_samples(np.array([0, 1]))
    assert data.dones.tolist() == [[1.0, 0.0], [0.0, 1.0]]


def test_config_passes_arrival_and_names_the_choices():
    from sb3_mapf.config import ConfigError, load_config

    cfg = load_config(overrides=["env.arrival=acting"])
    assert cfg.env.env_kwargs()["arrival"] == "acting"
    assert "arrival" not in load_config().env.env_kwargs()  # the default builds the env it always built
    with pytest.raises(
        ConfigError, match=r"env\.arrival = 'park': Input should be 'team', 'parked' or 'acting'"
    ):
        load_config(overrides=["env.arrival=park"])
