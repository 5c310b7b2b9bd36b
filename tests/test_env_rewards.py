"""Eq. 19 terms against hand-computed values, and RewardWeights validation."""

from __future__ import annotations

import math

import pytest

from sb3_mapf.envs import REWARD_TERMS, RewardWeights, mapf_v0


def test_weights_defaults_and_validation():
    w = RewardWeights()
    assert w.as_tuple() == (10.0, 0.2, 0.2, 0.4, 0.8, 5.0, -0.2)
    assert RewardWeights(k1=3).k1 == 3.0 and isinstance(RewardWeights(k1=3).k1, float)
    with pytest.raises(ValueError, match="k2 must be finite"):
        RewardWeights(k2=math.inf)
    with pytest.raises(TypeError, match="s1 must be a real number"):
        RewardWeights(s1="5")
    with pytest.raises(TypeError, match="k5"):
        RewardWeights(k5=True)


def _env(weights=None):
    env = mapf_v0.parallel_env(
        n_agents=2,
        map_name="env1",
        scenario={"starts": [(0, 0), (10, 10)], "targets": [(5, 0), (11, 10)]},
        reward_weights=weights,
    )
    env.reset(seed=0)
    return env


def test_terms_hand_computed():
    env = _env()
    assert env._expert[0] == 1  # east along the bottom row
    _, rew, _, _, info = env.step({"agent_0": 1, "agent_1": 0})
    t = info["agent_0"]["reward_terms"]
    assert tuple(t) == REWARD_TERMS
    # at (1.0, 0.5); target centre (5.5, 0.5): 4.5 cells = 0.45 m
    assert t["goal"] == pytest.approx(5 * math.exp(-10 * 0.45))
    assert t["collision"] == 0.0
    # nearest: the bottom border, gap 0.5 - 0.3 = 0.2 cells = 2 cm
    assert t["collision_force"] == pytest.approx(-math.exp(-0.2 * 2.0))
    assert t["dir"] == pytest.approx(-0.2)  # followed the expert
    assert t["stop"] == 0.0
    assert rew["agent_0"] == pytest.approx(sum(t.values()))
    # agent_1 stopped off target at (10.5, 10.5): expert was east -> -k4 and -k5
    t1 = info["agent_1"]["reward_terms"]
    assert t1["dir"] == pytest.approx(-0.4) and t1["stop"] == pytest.approx(-0.8)
    assert t1["collision_force"] == pytest.approx(
        -math.exp(-0.2 * (math.dist((1.0, 0.5), (10.5, 10.5)) - 0.6) * 10)
    )

    # south into the border: one wall collision, touching -> force -1, collision term s2 * 1
    _, rew, _, _, info = env.step({"agent_0": 7, "agent_1": 0})
    t = info["agent_0"]["reward_terms"]
    assert t["collision"] == pytest.approx(-0.2)
    assert t["collision_force"] == pytest.approx(-1.0)
    assert t["dir"] == pytest.approx(-0.4)
    # again: cumulative count 2 -> -0.4
    _, _, _, _, info = env.step({"agent_0": 7, "agent_1": 0})
    assert info["agent_0"]["reward_terms"]["collision"] == pytest.approx(-0.4)


def test_no_stop_penalty_on_target_and_custom_weights():
    w = RewardWeights(k1=1.0, k3=0.5, k5=2.0, s1=1.0)
    env = mapf_v0.parallel_env(
        n_agents=2,
        map_name="env1",
        scenario={"starts": [(0, 0), (10, 10)], "targets": [(1, 0), (14, 14)]},
        reward_weights=w,
    )
    env.reset(seed=0)
    env.step({"agent_0": 1, "agent_1": 0})
    _, _, _, _, info = env.step({"agent_0": 1, "agent_1": 0})
    assert info["agent_0"]["on_target"] and info["agent_0"]["time_to_target"] == pytest.approx(0.02)
    assert env._expert[0] == 0
    _, _, _, _, info = env.step({"agent_0": 0, "agent_1": 0})
    t = info["agent_0"]["reward_terms"]
    assert t["stop"] == 0.0 and t["dir"] == pytest.approx(-0.5)
    assert t["goal"] == pytest.approx(1.0)
    assert info["agent_1"]["reward_terms"]["stop"] == pytest.approx(-2.0)
    # weights can be swapped between episodes (the tuner does this)
    env.reward_weights = RewardWeights()
    with pytest.raises(TypeError):
        env.reward_weights = (1, 2)


@pytest.mark.parametrize("discount", [0.95, 0.5, None])
def test_terminal_completion_at_success(discount):
    """Arriving pays the final reward's discounted repetition, so ending is never worse than waiting."""
    env = mapf_v0.parallel_env(
        n_agents=1,
        map_name="env1",
        scenario={"starts": [(3, 3)], "targets": [(4, 3)]},
        success_discount=discount,
    )
    env.reset(seed=0)
    _, rew, term, _, info = env.step({"agent_0": 1})  # half a cell east: not there yet
    assert not term["agent_0"] and info["agent_0"]["reward_terms"]["terminal"] == 0.0
    _, rew, term, _, info = env.step({"agent_0": 1})  # on the target centre: all on target
    t = info["agent_0"]["reward_terms"]
    assert term["agent_0"]
    eq19 = sum(v for k, v in t.items() if k != "terminal")
    # on target: goal s1 * exp(0) = 5; followed the expert -> -0.2; free of walls within 2.5 cells
    assert t["goal"] == pytest.approx(5.0) and t["dir"] == pytest.approx(-0.2)
    expected = 0.0 if discount is None else eq19 * discount / (1 - discount)
    assert t["terminal"] == pytest.approx(expected)
    assert rew["agent_0"] == pytest.approx(eq19 + expected)


@pytest.mark.parametrize("bad", [1.0, -0.1, "0.9", True])
def test_success_discount_validated(bad):
    with pytest.raises(ValueError, match="success_discount must be None or a number in"):
        mapf_v0.parallel_env(n_agents=1, success_discount=bad)
