"""RL through the ``pibt`` shield (:mod:`sb3_mapf.training.shield_rl`)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch as th

from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.actions import ACTION_NAMES
from sb3_mapf.envs.layout import obs_layout
from sb3_mapf.envs.maps import GridMap
from sb3_mapf.training.shield_imitation import EXTRAS, plackett_luce_log_prob
from sb3_mapf.training.shield_rl import (
    GREEDY_INIT,
    fit_value,
    reinforce_loss,
    rl_rollout,
    sample_orderings,
    settled_steps,
    train_shield_rl,
)
from sb3_mapf.training.train import method_env

E = ACTION_NAMES.index("E")


def test_sampled_orderings_follow_plackett_luce():
    # 3 moves: the frequency of each of the 3! orderings is its Plackett-Luce probability
    scores = np.array([[1.5, 0.0, -0.7]])
    rng = np.random.default_rng(0)
    draws = 60_000
    perturbed, orders = sample_orderings(np.repeat(scores, draws, axis=0), rng)
    assert (np.argsort(-perturbed, axis=1, kind="stable") == orders).all()  # the shield ranks the same
    for perm in itertools.permutations(range(3)):
        freq = (orders == perm).all(axis=1).mean()
        p = math.exp(plackett_luce_log_prob(th.tensor(scores), th.tensor([perm])).item())
        assert freq == pytest.approx(p, abs=0.01), perm
    # a low temperature keeps the scores' own order
    _, cold = sample_orderings(np.repeat(scores, 1000, axis=0), rng, temperature=1e-3)
    assert (cold == [0, 1, 2]).all()


def test_settled_is_the_step_a_robot_reached_its_target_for_good():
    on = np.array([[False, False, True, False], [True, False, True, False], [False, True, True, False],
                   [True, True, True, True]])  # fmt: skip
    # robot 0 off at step index 2 -> settled after step 4; robot 1 after step 3; robot 2 from the start;
    # robot 3 arrives only at the last step
    assert settled_steps(on, limit=50).tolist() == [4, 3, 1, 4]
    assert settled_steps(on[:3], limit=50).tolist() == [50, 3, 1, 50]  # off target at the end: the limit


def test_a_positive_advantage_raises_the_likelihood_of_its_ordering():
    scores = th.zeros((1, 9), requires_grad=True)
    order = th.tensor([[3, 1, 0, 2, 4, 5, 6, 7, 8]])
    greedy = th.tensor([list(range(9))])
    for sign in (1.0, -1.0):
        loss = reinforce_loss(scores, order, th.tensor([sign]), greedy, imitation_coef=0.0)
        (grad,) = th.autograd.grad(loss, scores)
        stepped = (scores - 0.1 * grad).detach()
        before = plackett_luce_log_prob(scores.detach(), order).item()
        after = plackett_luce_log_prob(stepped, order).item()
        assert (after > before) if sign > 0 else (after < before)
    # the imitation term alone pulls toward the greedy ordering
    loss = reinforce_loss(scores, order, th.tensor([0.0]), greedy, imitation_coef=1.0)
    (grad,) = th.autograd.grad(loss, scores)
    assert (
        plackett_luce_log_prob((scores - 0.1 * grad).detach(), greedy).item()
        > plackett_luce_log_prob(scores.detach(), greedy).item()
    )


def test_the_policy_term_is_the_likelihood_of_the_tempered_distribution_the_orderings_came_from():
    scores = th.randn((4, 9), generator=th.Generator().manual_seed(0), requires_grad=True)
    order = th.argsort(-scores.detach(), dim=1)
    adv, greedy = th.tensor([1.0, -0.5, 0.3, 2.0]), order.clone()
    loss = reinforce_loss(scores, order, adv, greedy, imitation_coef=0.0, temperature=0.25)
    expected = -(adv * plackett_luce_log_prob(scores / 0.25, order)).mean()
    assert th.allclose(loss, expected)
    assert not th.allclose(loss, reinforce_loss(scores, order, adv, greedy, imitation_coef=0.0))


def test_the_value_fit_learns_what_a_state_predicts():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(2048, 3)).astype(np.float32)
    returns = -np.abs(obs[:, 0]) * 4.0  # a crowd's delay, read off the state
    value = th.nn.Sequential(th.nn.Linear(3, 32), th.nn.ReLU(), th.nn.Linear(32, 1))
    optimizer = th.optim.Adam(value.parameters(), lr=1e-2)
    first = fit_value(value, optimizer, obs, returns, 256, rng)
    for _ in range(30):
        last = fit_value(value, optimizer, obs, returns, 256, rng)
    assert last < 0.1 * first and not value.training


class _East(th.nn.Module):
    """Scores that put east first by a margin no Gumbel draw closes in practice."""

    def forward(self, obs: th.Tensor) -> th.Tensor:
        out = th.zeros((obs.shape[0], 9))
        out[:, E] = 60.0
        return out


def test_an_undelayed_robot_has_zero_advantage_at_every_decision():
    blocked = np.ones((3, 6), dtype=bool)
    blocked[1, :] = False
    env = mapf_v0.parallel_env(
        n_agents=1, map_name=GridMap(blocked), shield="pibt", obs_extras=list(EXTRAS), max_steps=40,
        scenario={"starts": [(0, 1)], "targets": [(3, 1)]},
    )  # fmt: skip
    out = rl_rollout(env, 0, _East(), np.random.default_rng(0))
    m = round(1 / env.unwrapped.max_speed)  # env steps per cell
    # decisions at steps 0, m, 2m (3 cells), arrival at 3m: the steps still needed are the path's own
    assert len(out["advantage"]) == 3
    assert out["advantage"] == pytest.approx([0.0, 0.0, 0.0])
    assert out["success"] and out["sum_of_costs"] == 3 * m
    assert (out["orderings"][:, 0] == E).all()


def test_a_tiny_rl_run_saves_a_model_that_evaluates_behind_the_shield(tmp_path):
    from sb3_mapf import load
    from sb3_mapf.cli import main

    lines: list[str] = []
    train_shield_rl(tmp_path / "run", maps=["random-16-16-10-s1"], team_sizes=[4], iterations=2,
                    episodes_per_iteration=1, log=lines.append)  # fmt: skip
    assert len(lines) == 2 and lines[1].startswith("iteration 1: 2 episodes")
    model = load(tmp_path / "run")
    assert "shield: pibt" in (tmp_path / "run" / "config.yaml").read_text()
    args = ["evaluate", str(tmp_path / "run"), "--maps", "random-16-16-10-s2", "--agents", "4"]
    assert main([*args, "--episodes", "1", "--out", str(tmp_path / "eval")]) == 0
    assert model.observation_space.shape == load("pretrained:movingai-pibt").observation_space.shape


def test_rl_from_the_greedy_rule_starts_where_cs_pibt_is(tmp_path):
    from sb3_mapf import load

    lines: list[str] = []
    train_shield_rl(tmp_path / "run", init=GREEDY_INIT, maps=["random-16-16-10-s1"], team_sizes=[4],
                    iterations=1, episodes_per_iteration=1, baseline="value", log=lines.append)  # fmt: skip
    fresh, trained = load(tmp_path / "run" / "init"), load(tmp_path / "run")
    assert (
        trained.policy.actor_arch == "greedy_prior"
        and "actor_arch: greedy_prior" in (tmp_path / "run" / "config.yaml").read_text()
    )
    obs = th.zeros((2, fresh.observation_space.shape[0]))
    obs[:, obs_layout(list(EXTRAS)).cost_to_go] = th.rand(2, 81)
    with th.no_grad():
        assert th.equal(fresh.actor(obs), fresh.actor.prior(obs))  # the greedy rule itself
        assert not th.equal(trained.actor(obs), fresh.actor(obs))  # one policy-gradient step moved it


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="random-32-32-10"):
        train_shield_rl("unused", maps=["random-32-32-10"])  # a benchmark map, not a generated one
    with pytest.raises(ValueError, match="iterations must be >= 1, got 0"):
        train_shield_rl("unused", iterations=0)
    with pytest.raises(ValueError, match="validate_every must be >= 0 iterations, got -1"):
        train_shield_rl("unused", validate_every=-1)
    with pytest.raises(ValueError, match="temperature must be > 0"):
        train_shield_rl("unused", temperature=0.0)
    with pytest.raises(ValueError, match=r"baseline must be one of \['path', 'value'\], got 'critic'"):
        train_shield_rl("unused", baseline="critic")
    with pytest.raises(ValueError, match=r"'pretrained:movingai' was trained with env.shield = None"):
        train_shield_rl("unused", init="pretrained:movingai")


def test_validation_keeps_the_best_actor_and_can_keep_the_first(tmp_path):
    from sb3_mapf import load

    init = load("pretrained:movingai-pibt")
    lines: list[str] = []
    # a learning rate that wrecks the actor: validation must hand back one no worse than the start
    train_shield_rl(tmp_path / "run", maps=["random-16-16-10-s1"], team_sizes=[4], iterations=2,
                    episodes_per_iteration=1, learning_rate=1.0, validation_maps=["random-16-16-10-s2"],
                    validate_every=1, validation_episodes=2, log=lines.append)  # fmt: skip
    validations = [line for line in lines if line.startswith("validation before iteration")]
    assert [v.split(":")[0] for v in validations] == [f"validation before iteration {i}" for i in range(3)]
    assert lines[-1].startswith("kept the actor of validation success")
    kept = load(tmp_path / "run")
    wins = [int(v.split("success ")[1].split("/")[0]) for v in validations]
    costs = [v.split("sum of costs ")[1] for v in validations]
    # the kept actor, validated again on the same episodes, is the best of the three validations
    env = mapf_v0.parallel_env(n_agents=4, map_name="random-16-16-10-s2", max_steps="auto",
                               **method_env("pretrained:movingai-pibt"))  # fmt: skip
    again = [rl_rollout(env, 777_000 + e, kept.actor, np.random.default_rng(0), sample=False) for e in (0, 1)]
    best = max(range(3), key=lambda i: (wins[i], -float(costs[i].split()[0])))
    assert sum(r["success"] for r in again) == wins[best] == max(wins)
    assert f"{np.mean([r['sum_of_costs'] for r in again]):.0f} steps" == costs[best]
    assert lines[-1] == f"kept the actor of validation success {wins[best]}, mean sum of costs {costs[best]}"
    if best == 0:  # nothing beat the start: the actor handed back is the initial one, bit for bit
        for a, b in zip(kept.actor.state_dict().values(), init.actor.state_dict().values(), strict=True):
            assert th.equal(a, b)


class _Greedy(th.nn.Module):
    """Scores by the cost-to-go channel: the way down the distance field first, stay on the target."""

    def forward(self, obs: th.Tensor) -> th.Tensor:
        from sb3_mapf.envs.layout import REACHED_CELL, obs_layout

        ctg = obs[:, obs_layout(list(EXTRAS)).cost_to_go][:, REACHED_CELL]
        return -60.0 * ctg


@pytest.mark.parametrize("credit", ["own", "local"])
def test_a_robot_settled_on_its_target_has_no_delay_left(credit):
    # two corridors two cells apart (neighbours for the local credit): robot 0 arrives after one cell
    # and keeps deciding while robot 1 walks four; neither is ever delayed, so every advantage is 0
    blocked = np.ones((5, 6), dtype=bool)
    blocked[1, :] = blocked[3, :] = False
    env = mapf_v0.parallel_env(
        n_agents=2, map_name=GridMap(blocked), shield="pibt", obs_extras=list(EXTRAS), max_steps=60,
        scenario={"starts": [(0, 1), (0, 3)], "targets": [(1, 1), (4, 3)]},
    )  # fmt: skip
    out = rl_rollout(env, 0, _Greedy(), np.random.default_rng(0), credit=credit)
    m = round(1 / env.unwrapped.max_speed)
    assert out["success"] and out["sum_of_costs"] == m + 4 * m
    assert len(out["advantage"]) > 4 + 1 + 2  # robot 0 decided again on its target
    assert out["advantage"] == pytest.approx(np.zeros(len(out["advantage"])))
    with pytest.raises(ValueError, match=r"credit must be one of \['own', 'local'\], got 'team'"):
        rl_rollout(env, 0, _Greedy(), np.random.default_rng(0), credit="team")


def test_local_credit_charges_a_decision_with_its_neighbours_delay():
    # a head-on meeting in one corridor: one robot must wait or step back, so someone is delayed; with
    # local credit the two robots (always within 2 cells at the meeting) share the charge
    blocked = np.ones((4, 7), dtype=bool)
    blocked[1, :] = False
    blocked[2, 3] = False  # a pocket to step aside into
    env = mapf_v0.parallel_env(
        n_agents=2, map_name=GridMap(blocked), shield="pibt", obs_extras=list(EXTRAS), max_steps=80,
        scenario={"starts": [(1, 1), (5, 1)], "targets": [(5, 1), (1, 1)]},
    )  # fmt: skip
    own = rl_rollout(env, 0, _Greedy(), np.random.default_rng(0), credit="own")
    local = rl_rollout(env, 0, _Greedy(), np.random.default_rng(0), credit="local")
    assert own["success"] and own["sum_of_costs"] == local["sum_of_costs"]
    assert (own["orderings"] == local["orderings"]).all()  # the same episode, charged differently
    assert own["advantage"].min() < 0  # someone was delayed
    # at the first decision both robots are 4 cells apart: no neighbour, the same charge as their own
    assert local["advantage"][:2] == pytest.approx(own["advantage"][:2])
    assert not np.allclose(local["advantage"], own["advantage"])
