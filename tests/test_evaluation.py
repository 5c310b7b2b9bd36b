"""Evaluation metrics and tables against hand-made episodes with known times and collisions."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from sb3_mapf.evaluation.metrics import EpisodeRecord, compute_map_metrics
from sb3_mapf.evaluation.tables import EvalResult

NAN = float("nan")


def _ep(map_name, seed, ttt, on, coll, lb, time_limit=1.0, steps=100):
    return EpisodeRecord(
        map_name=map_name,
        seed=seed,
        steps=steps,
        time_limit=time_limit,
        time_to_target=ttt,
        on_target=on,
        collisions=coll,
        lower_bound=lb,
    )


@pytest.fixture
def env1_episodes():
    # ep 0: both arrive, no collision (success). ep 1: agent_0 collides once, agent_1 never arrives.
    return [
        _ep("env1", 0, [0.2, 0.4], [True, True], [0, 0], [0.1, 0.2]),
        _ep("env1", 1, [0.3, NAN], [True, False], [1, 0], [0.1, 0.3]),
    ]


def test_map_metrics_exact(env1_episodes):
    m = compute_map_metrics(env1_episodes)
    assert m.map_name == "env1" and m.n_agents == 2 and m.episodes == 2
    # never-arrived agent_1 (nan here; the env reports inf) is charged the time limit 1.0
    np.testing.assert_allclose(m.time, [0.25, 0.7])
    np.testing.assert_allclose(m.collision_rate, [0.5, 0.0])
    np.testing.assert_allclose(m.on_target_rate, [1.0, 0.5])
    np.testing.assert_allclose(m.agent_lower_bound, [0.1, 0.25])
    a = m.aggregates
    assert a["success_rate"] == pytest.approx(0.5)
    assert a["on_target_share"] == pytest.approx(0.75)
    assert a["collision_rate"] == pytest.approx(0.5)
    assert a["agent_collision_rate"] == pytest.approx(0.25)
    assert a["mean_time"] == pytest.approx(0.475)
    assert a["lower_bound"] == pytest.approx(0.175)
    assert a["ratio_to_lower_bound"] == pytest.approx(0.475 / 0.175)
    assert a["sum_of_costs"] == pytest.approx((0.6 + 1.3) / 2)
    assert a["makespan"] == pytest.approx((0.4 + 1.0) / 2)


def test_on_target_at_end_without_collision_is_success_even_if_late():
    # an agent that arrives at the very end still counts; a collision anywhere spoils success
    ok = _ep("m", 0, [0.99, 0.5], [True, True], [0, 0], [0.1, 0.1])
    bumped = _ep("m", 1, [0.2, 0.5], [True, True], [0, 2], [0.1, 0.1])
    left = _ep("m", 2, [0.2, 0.5], [True, False], [0, 0], [0.1, 0.1])  # arrived once, then left
    assert ok.success and not bumped.success and not left.success
    m = compute_map_metrics([ok, bumped, left])
    assert m.aggregates["success_rate"] == pytest.approx(1 / 3)
    # time to target is the first arrival, even for the agent that left again
    np.testing.assert_allclose(m.time, [(0.99 + 0.2 + 0.2) / 3, 0.5])


def test_grouping_errors():
    with pytest.raises(ValueError, match="at least one"):
        compute_map_metrics([])
    with pytest.raises(ValueError, match="mix maps"):
        compute_map_metrics([_ep("a", 0, [0.1], [1], [0], [0.1]), _ep("b", 0, [0.1], [1], [0], [0.1])])
    with pytest.raises(ValueError, match="collisions has 1 entries, expected 2"):
        _ep("a", 0, [0.1, 0.2], [1, 1], [0], [0.1, 0.1])


def test_zero_lower_bound_gives_nan_ratio():
    m = compute_map_metrics([_ep("m", 0, [0.0], [True], [0], [0.0])])
    assert math.isnan(m.aggregates["ratio_to_lower_bound"])


def _result(env1_episodes):
    env2 = [_ep("env2", 0, [0.5, 0.6], [True, True], [3, 1], [0.2, 0.2])]
    return EvalResult.from_episodes({(2, "env1"): env1_episodes, (2, "env2"): env2}, method="test")


def test_tables_markdown(env1_episodes):
    res = _result(env1_episodes)
    np.testing.assert_allclose(res.collision_totals(2), [1.5, 1.0])
    md = res.to_markdown()
    assert "| map | agent_0 | agent_1 |" in md
    assert "| env1 | 0.250 | 0.700 |" in md  # Table 3
    assert "| env1 | 50.0 % | 0.0 % |" in md  # Table 4
    assert "| env2 | 100.0 % | 100.0 % |" in md
    assert "| total (sum over maps) | 150.0 % | 100.0 % |" in md
    # env1 summary: success, on target, any collision, collision per agent, time, bound, ratio, SoC, makespan,
    # and no shield: no messages per decision, no chain
    assert "| env1 | 50.0 % | 75.0 % | 50.0 % | 25.0 % | 0.475 | 0.175 | 2.71 | 0.950 | 0.700 | – | – |" in md


def test_tables_files_round_trip(env1_episodes, tmp_path):
    res = _result(env1_episodes)
    paths = res.write(tmp_path, stem="eval")
    assert all(p.is_file() for p in paths.values())
    with paths["per_agent_csv"].open() as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["map"], r["agent"]) for r in rows] == [
        ("env1", "agent_0"),
        ("env1", "agent_1"),
        ("env2", "agent_0"),
        ("env2", "agent_1"),
    ]
    assert float(rows[1]["time_to_target"]) == pytest.approx(0.7)
    with paths["summary_csv"].open() as fh:
        summary = list(csv.DictReader(fh))
    assert float(summary[0]["sum_of_costs"]) == pytest.approx(0.95)
    data = json.loads(paths["json"].read_text())  # strict JSON: nan became null
    assert data["episodes"][1]["time_to_target"] == [0.3, None]
    assert data["collision_totals"]["2"] == pytest.approx([1.5, 1.0])
    assert data["metrics"][0]["per_agent"]["time_to_target"] == pytest.approx([0.25, 0.7])


def _shielded(ep, messages, decisions, max_chain):
    ep.messages, ep.decisions, ep.max_chain = np.asarray(messages), np.asarray(decisions), max_chain
    return ep


def test_shield_communication_aggregates(env1_episodes):
    # ep 0: 3 + 2 messages over 2 + 2 decisions, chain 1; ep 1: 0 + 4 over 3 + 1, chain 2
    _shielded(env1_episodes[0], [3, 2], [2, 2], 1)
    _shielded(env1_episodes[1], [0, 4], [3, 1], 2)
    a = compute_map_metrics(env1_episodes).aggregates
    assert a["messages_per_decision"] == pytest.approx(9 / 8)  # over all episodes, not a mean of ratios
    assert a["max_chain"] == 2
    bare = compute_map_metrics([_ep("m", 0, [0.1], [True], [0], [0.1])]).aggregates
    assert math.isnan(bare["messages_per_decision"]) and math.isnan(bare["max_chain"])


def test_shield_communication_is_optional_but_whole():
    ep = _ep("m", 0, [0.1, 0.2], [True, True], [0, 0], [0.1, 0.1])
    assert not ep.shielded and ep.messages.shape == ep.decisions.shape == (0,) and ep.max_chain == 0
    with pytest.raises(ValueError, match="messages has 1 entries, expected 0 or 2"):
        EpisodeRecord("m", 0, 1, 1.0, [0.1, 0.2], [1, 1], [0, 0], [0.1, 0.1], messages=[1], decisions=[1])
    with pytest.raises(ValueError, match="both given or both empty, got 2 and 0"):
        EpisodeRecord("m", 0, 1, 1.0, [0.1, 0.2], [1, 1], [0, 0], [0.1, 0.1], messages=[1, 2])


def test_episode_record_round_trips_through_its_dict():
    ep = _shielded(_ep("m", 3, [0.1, NAN], [True, False], [0, 1], [0.1, 0.2]), [5, 0], [4, 1], 3)
    d = ep.to_dict()
    assert d["messages"] == [5, 0] and d["decisions"] == [4, 1] and d["max_chain"] == 3
    assert EpisodeRecord(**json.loads(json.dumps(d))).to_dict() == d
    bare = _ep("m", 3, [0.1], [True], [0], [0.1]).to_dict()
    assert bare["messages"] == bare["decisions"] == [] and bare["max_chain"] == 0
    assert EpisodeRecord(**bare).to_dict() == bare


def test_tables_show_the_shield_columns(env1_episodes, tmp_path):
    _shielded(env1_episodes[0], [3, 2], [2, 2], 1)
    _shielded(env1_episodes[1], [0, 4], [3, 1], 2)
    res = _result(env1_episodes)  # env2 ran without the shield
    md = res.to_markdown()
    assert "| msgs / decision (pibt shield) | longest chain (pibt shield) |" in md
    assert "| 0.950 | 0.700 | 1.12 | 2 |" in md  # env1: 9 / 8 messages per decision
    assert "| 1.100 | 0.600 | – | – |" in md  # env2: no shield
    paths = res.write(tmp_path)
    with paths["summary_csv"].open() as fh:
        summary = list(csv.DictReader(fh))
    assert float(summary[0]["messages_per_decision"]) == pytest.approx(9 / 8)
    assert math.isnan(float(summary[1]["max_chain"]))
    data = json.loads(paths["json"].read_text())
    assert data["metrics"][0]["max_chain"] == 2 and data["metrics"][1]["messages_per_decision"] is None
    assert data["episodes"][1]["messages"] == [0, 4] and data["episodes"][2]["decisions"] == []


def test_run_episode_adds_up_the_shields_infos():
    # the push of tests/test_pibt_shield.py twice in 4 steps: per push 3 + 2 messages, both decide
    from sb3_mapf.envs import mapf_v0
    from sb3_mapf.envs.maps import GridMap
    from sb3_mapf.evaluation.evaluation import run_episode

    env = mapf_v0.parallel_env(
        n_agents=2, map_name=GridMap(np.zeros((1, 5), dtype=bool)), shield="pibt", max_speed=0.5,
        max_steps=4, scenario={"starts": [(0, 0), (1, 0)], "targets": [(3, 0), (1, 0)]},
    )  # fmt: skip
    record = run_episode(env, lambda obs: {"agent_0": 1, "agent_1": 0}, seed=0)
    assert record.steps == 4
    assert record.messages.tolist() == [6, 4] and record.decisions.tolist() == [2, 2]
    assert record.max_chain == 1


def test_evaluate_records_the_shields_communication():
    from sb3_mapf.evaluation.evaluation import evaluate
    from sb3_mapf.methods import get_method

    kwargs = dict(maps=["env2"], n_agents=[6], episodes=2, seed=0, max_steps=60)
    shielded = evaluate(get_method("astar").make_policy(0), shield="pibt", **kwargs)
    a = shielded.metrics[0].aggregates
    # every robot decides at step 0 (all start at a centre), so there are decisions to divide by
    assert all(e.shielded and (e.decisions >= 1).all() for e in shielded.episodes)
    assert np.isfinite(a["messages_per_decision"]) and a["messages_per_decision"] >= 0
    assert a["max_chain"] >= 1  # at 6 robots in env2 some robot is asked to make room
    bare = evaluate(get_method("astar").make_policy(0), **kwargs)
    assert not any(e.shielded for e in bare.episodes)
    assert math.isnan(bare.metrics[0].aggregates["messages_per_decision"])
    assert math.isnan(bare.metrics[0].aggregates["max_chain"])
