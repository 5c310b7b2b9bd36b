"""The ``greedy_prior`` actor: the greedy rule as scores, exactly, behind the pibt shield.

Exact expectations: its fresh scores rank the moves as the greedy ordering (the guide's move, then the
rest by cost-to-go) on real observations; behind the shield it moves every robot exactly as ``cs-pibt``
does, step by step; the residual stays within its bound; the arch and channels survive save/load; bad
settings are named.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from sb3_mapf import MADDPG, load, make_vec_env
from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.guides.pibt_kernels import SCORE_TIES
from sb3_mapf.envs.layout import obs_layout
from sb3_mapf.maddpg.greedy_prior import FIRST_BONUS, RESIDUAL_BOUND, GreedyPrior
from sb3_mapf.maddpg.policies import SharedActor
from sb3_mapf.training.shield_imitation import move_orderings

EXTRAS = ["cost_to_go"]
LAYOUT = obs_layout(EXTRAS)


def _env(n_agents: int, map_name: str = "random-32-32-20") -> object:
    return mapf_v0.parallel_env(n_agents=n_agents, map_name=map_name, shield="pibt", obs_extras=EXTRAS,
                                max_steps="auto")  # fmt: skip


def _fresh_actor() -> SharedActor:
    return SharedActor(LAYOUT.size, 9, [16, 16], squash=False, arch="greedy_prior", obs_extras=EXTRAS)


def test_bonus_puts_the_guide_move_first_and_changes_nothing_else():
    # a shortest path's first move reaches a cell at most sqrt 2 - 1 farther than another move's cell
    assert np.sqrt(2) - 1 < FIRST_BONUS < 1


def test_fresh_scores_rank_the_allowed_moves_as_the_greedy_ordering():
    # among the moves the map allows: a diagonal that would cut a wall's corner may reach a cell 2 nearer
    # (its distance runs round the corner); the shield leaves such a move out of every ranking
    env = _env(24)
    world, state = env.unwrapped.world, env.unwrapped.shield_state
    actor = _fresh_actor()
    rows, masks = [], []
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(15):
            batch = np.stack([obs[a] for a in env.possible_agents])
            deciding = state.left == 0  # the robots at a centre, who rank their moves now
            rows.append(batch[deciding])
            cells = state.nxt[deciding]  # the cell a robot at a centre stands on
            masks.append(world.tables.move_mask[cells // state.width, cells % state.width])
            obs, *_ = env.step({a: int(np.argmax(batch[i, LAYOUT.expert])) for i, a in
                                enumerate(env.possible_agents)})  # fmt: skip
    obs, mask = np.concatenate(rows), np.concatenate(masks)
    with th.no_grad():
        scores = actor(th.as_tensor(obs)).numpy()
    got = np.argsort(-scores, axis=1, kind="stable")
    expected = move_orderings(obs[:, LAYOUT.cost_to_go], np.argmax(obs[:, LAYOUT.expert], axis=1))
    for ranked, greedy, allowed in zip(got, expected, mask.astype(np.int64), strict=True):
        assert [a for a in ranked if (allowed >> a) & 1] == [a for a in greedy if (allowed >> a) & 1]


def test_behind_the_shield_it_moves_every_robot_as_cs_pibt():
    # the shield breaks ties of scores by the same hash as the greedy rule's ties, so a residual of zero
    # gives the same moves: every position equal at every step, on a crowded map
    actor = _fresh_actor()
    greedy_env, prior_env = _env(32), _env(32)
    agents = greedy_env.possible_agents
    for seed in (20000, 20001):
        obs_g, _ = greedy_env.reset(seed=seed)
        obs_p, _ = prior_env.reset(seed=seed)
        steps = 0
        while greedy_env.agents:
            batch = np.stack([obs_g[a] for a in agents])
            obs_g, *_ = greedy_env.step({a: int(np.argmax(batch[i, LAYOUT.expert])) for i, a in
                                         enumerate(agents)})  # fmt: skip
            with th.no_grad():
                scores = actor(th.as_tensor(np.stack([obs_p[a] for a in agents]))).numpy()
            obs_p, *_ = prior_env.step({a: scores[i].astype(np.float64) for i, a in enumerate(agents)})
            assert np.array_equal(greedy_env.unwrapped.world.pos, prior_env.unwrapped.world.pos), steps
            steps += 1
        assert not prior_env.agents and steps > 10


def test_a_trained_residual_changes_the_scores_and_survives_save_load(tmp_path):
    venv = make_vec_env("mapf_v0", n_envs=1, seed=0, n_agents=3, map_name="random-16-16-10-s1",
                        shield="pibt", obs_extras=EXTRAS)  # fmt: skip
    kwargs = dict(net_arch=dict(pi=[16], qf=[16]), actor_arch="greedy_prior", obs_extras=EXTRAS)
    model = MADDPG("MlpPolicy", venv, buffer_size=1, device="cpu", seed=0, policy_kwargs=kwargs)
    obs = th.as_tensor(venv.reset())
    with th.no_grad():
        fresh = model.actor(obs).clone()
        assert th.equal(fresh, model.actor.prior(obs))  # the residual starts at zero
        model.actor.mu[-1].bias.add_(th.arange(9.0))
        trained = model.actor(obs)
    assert not th.equal(trained, fresh)
    model.save(tmp_path / "model.zip")
    again = load(tmp_path / "model.zip", device="cpu")
    assert again.policy.actor_arch == "greedy_prior" and again.policy.obs_extras == EXTRAS
    with th.no_grad():
        assert th.equal(again.actor(obs), trained)
    venv.close()


def test_the_residual_is_bounded_so_it_only_breaks_the_greedy_rule_s_ties():
    actor = _fresh_actor()
    obs = th.rand((256, LAYOUT.size)) * 2 - 1
    with th.no_grad():
        for layer in actor.mu:
            if isinstance(layer, th.nn.Linear):
                layer.weight.normal_(std=30.0)  # a residual as large as it can get
        gap = actor(obs) - actor.prior(obs)
    top = float(gap.abs().max())
    assert 0.9 * RESIDUAL_BOUND < top <= RESIDUAL_BOUND + 1e-5  # float32 rounding of scores near 10
    # two moves swap only if their prior scores differ by less than the tie width and both bounds
    assert SCORE_TIES + 2 * RESIDUAL_BOUND == pytest.approx(0.1)


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match=r"reads the cost_to_go channel: obs_extras must hold it, got \[\]"):
        SharedActor(obs_layout().size, 9, [8], squash=False, arch="greedy_prior")
    with pytest.raises(ValueError, match=rf"needs observations of {LAYOUT.size} values, got 279"):
        GreedyPrior(279, EXTRAS)
    with pytest.raises(ValueError, match="scores the 9 moves of a Discrete action"):
        SharedActor(LAYOUT.size, 9, [8], squash=True, arch="greedy_prior", obs_extras=EXTRAS)
