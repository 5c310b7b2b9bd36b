"""Imitation of move orderings behind the ``pibt`` shield (:mod:`sb3_mapf.training.shield_imitation`)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch as th

from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.actions import ACTION_NAMES, ACTION_OFFSETS
from sb3_mapf.envs.layout import obs_layout
from sb3_mapf.envs.maps import GridMap
from sb3_mapf.training.shield_imitation import (
    EXTRAS,
    LacamLabeller,
    move_orderings,
    plackett_luce_loss,
    rollout,
    train_shield_imitation,
)

E, N, W, S, STOP = (ACTION_NAMES.index(n) for n in ("E", "N", "W", "S", "stop"))


def test_orderings_put_the_teacher_first_then_cost_to_go():
    ctg = np.ones((1, 81))
    for a, (dx, dy) in enumerate(ACTION_OFFSETS):
        ctg[0, (dy + 4) * 9 + dx + 4] = 0.1 * a  # cost grows with the action index
    ctg[0, (0 + 4) * 9 + (-1) + 4] = -0.5  # west is the cheapest
    order = move_orderings(ctg, np.array([N]))[0]
    assert order[0] == N and order[1] == W
    assert order[2:].tolist() == [a for a in range(9) if a not in (N, W)]


def test_plackett_luce_is_the_exact_likelihood():
    scores = th.tensor([[2.0, 0.5, -1.0]])
    # the probability of each of the 3! orderings sums to 1, and the loss is minus its log
    total = 0.0
    for perm in itertools.permutations(range(3)):
        loss = plackett_luce_loss(scores, th.tensor([perm]))
        total += math.exp(-loss.item())
    assert total == pytest.approx(1.0)
    s = scores[0].tolist()
    first = s[0] - math.log(sum(math.exp(v) for v in s))
    second = s[1] - math.log(math.exp(s[1]) + math.exp(s[2]))
    assert plackett_luce_loss(scores, th.tensor([[0, 1, 2]])).item() == pytest.approx(-(first + second))


def _corridor_env():
    blocked = np.ones((3, 6), dtype=bool)
    blocked[1, :] = False  # one free row: robots must move along it
    return mapf_v0.parallel_env(
        n_agents=2, map_name=GridMap(blocked), shield="pibt", obs_extras=list(EXTRAS), max_steps=40,
        scenario={"starts": [(0, 1), (5, 1)], "targets": [(2, 1), (4, 1)]},
    )  # fmt: skip


def test_the_labeller_follows_the_plan_and_the_teacher_rollout_arrives():
    env = _corridor_env()
    env.reset(seed=0)
    labeller = LacamLabeller()
    labels = labeller.labels(env)
    assert labels.tolist() == [E, W]
    obs, teacher, won = rollout(env, 0, labeller, None)
    assert won
    assert obs.shape == (len(teacher), obs_layout(list(EXTRAS)).size)
    assert set(teacher.tolist()) <= {E, W, STOP}
    assert labeller.plans >= 1


def test_the_labeller_needs_the_pibt_shield():
    env = mapf_v0.parallel_env(n_agents=2, map_name="random-32-32-10-s1")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shield='pibt'"):
        LacamLabeller().labels(env)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="time_limit must be a positive"):
        LacamLabeller(time_limit=0)
    with pytest.raises(ValueError, match="random-32-32-10"):
        train_shield_imitation("unused", maps=["random-32-32-10"])  # a benchmark map, not a generated one
    with pytest.raises(ValueError, match="rounds must be >= 1, got 0"):
        train_shield_imitation("unused", rounds=0)


def test_a_tiny_training_saves_a_model_that_evaluates_behind_the_shield(tmp_path):
    from sb3_mapf import load
    from sb3_mapf.cli import main

    lines = []
    train_shield_imitation(
        tmp_path / "run", maps=["random-16-16-10-s1"], team_sizes=[4], rounds=2, episodes_per_round=1,
        steps_per_round=30, batch_size=64, actor_net=[16], log=lines.append,
    )  # fmt: skip
    assert len(lines) == 2 and lines[1].startswith("round 1: 2 episodes")
    model = load(tmp_path / "run")
    assert model.observation_space.shape == (obs_layout(list(EXTRAS)).size,)
    args = ["evaluate", str(tmp_path / "run"), "--maps", "random-16-16-10-s2", "--agents", "4"]
    assert main([*args, "--episodes", "2", "--out", str(tmp_path / "eval")]) == 0
    assert "shield: pibt" in (tmp_path / "run" / "config.yaml").read_text()
