"""A learned model behind the ``pibt`` shield gives its 9 scores, so the shield takes its next choice
(not the cost-to-go's) when its first is blocked (:class:`sb3_mapf.evaluation.evaluation.ModelPolicy`,
:func:`sb3_mapf.maddpg.predict.predict_scores`)."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.actions import ACTION_NAMES, N_ACTIONS
from sb3_mapf.envs.maps import GridMap
from sb3_mapf.evaluation.evaluation import as_policy, run_episode
from sb3_mapf.maddpg.predict import predict_actions, predict_scores

WEST, SOUTH, NORTH = (ACTION_NAMES.index(n) for n in ("W", "S", "N"))


class _Actor(th.nn.Module):
    """The same scores for every observation: west best, south second."""

    def forward(self, obs: th.Tensor) -> th.Tensor:
        row = th.zeros(N_ACTIONS)
        row[WEST], row[SOUTH] = 3.0, 2.0
        return row.expand(*obs.shape[:-1], N_ACTIONS)


class _Policy:
    device = th.device("cpu")
    scheme_class = object  # marks the MADDPG family's policy

    def __init__(self) -> None:
        self.actor = _Actor()


class FakeModel:
    """What ModelPolicy and predict_scores read of a MADDPG model."""

    def __init__(self, obs_size: int) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_size,), np.float32)
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.policy = _Policy()

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return self.policy.actor(th.as_tensor(obs)).argmax(-1).numpy(), None


def _walled_env(shield: str | None) -> mapf_v0.MAPFParallelEnv:
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[2, 1] = True  # the cell west of the robot
    return mapf_v0.parallel_env(
        n_agents=1, map_name=GridMap(blocked), shield=shield, max_steps=6,
        scenario={"starts": [(2, 2)], "targets": [(2, 4)]},
    )  # fmt: skip


def _first_move(shield: str | None) -> int:
    env = _walled_env(shield)
    obs, _ = env.reset(seed=0)
    policy = as_policy(FakeModel(env.observation_space("agent_0").shape[0]))
    policy.reset(env, 0)
    _, _, _, _, infos = env.step(policy(obs))
    return int(infos["agent_0"]["executed_action"])


def test_the_shield_takes_the_models_second_choice_when_its_first_is_blocked():
    # the scores reach the shield: west is a wall, so the model's second choice, south
    assert _first_move("pibt") == SOUTH


def test_an_argmax_alone_would_fall_back_on_cost_to_go():
    # what the shield does with the int action west: west first, then greedy towards the target (north)
    env = _walled_env("pibt")
    env.reset(seed=0)
    _, _, _, _, infos = env.step({"agent_0": WEST})
    assert infos["agent_0"]["executed_action"] == NORTH


def test_without_a_scoring_shield_the_model_gives_actions():
    env = _walled_env("yield")
    obs, _ = env.reset(seed=0)
    policy = as_policy(FakeModel(env.observation_space("agent_0").shape[0]))
    policy.reset(env, 0)
    assert policy(obs) == {"agent_0": WEST}
    # and an episode of evaluation runs through the same path
    record = run_episode(_walled_env("pibt"), policy, seed=0)
    assert record.collisions == [0]


def test_scores_of_the_shipped_model_rank_its_action_first():
    from sb3_mapf import load

    model = load("pretrained:movingai")
    env = mapf_v0.parallel_env(n_agents=6, map_name="random-32-32-10", guide="yield")
    obs, _ = env.reset(seed=3)
    scores = predict_scores(model, obs)
    actions = predict_actions(model, obs)
    assert set(scores) == set(obs)
    for agent, row in scores.items():
        assert row.shape == (N_ACTIONS,) and np.isfinite(row).all()
        assert int(np.argmax(row)) == actions[agent]


def test_scores_refused_for_box_actions():
    model = FakeModel(4)
    model.action_space = spaces.Box(-1, 1, (2,))
    with pytest.raises(ValueError, match="Discrete action space, got Box"):
        predict_scores(model, {"agent_0": np.zeros(4, dtype=np.float32)})
