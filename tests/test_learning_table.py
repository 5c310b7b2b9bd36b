"""benchmarks/learning_table.py: the permutation test behind "central critic measurably ahead"."""

from __future__ import annotations

import math

import pytest
from bench_scripts import load

learning_table = load("learning_table")


def test_permutation_p_by_hand():
    # 3 vs 3 runs: 20 splits; only the observed one has a difference >= 2 -> p = 1/20
    assert learning_table.permutation_p([1.0, 2.0, 3.0], [0.0, 0.0, 0.0]) == pytest.approx(1 / 20)
    # reversed: every split is at least as extreme as the worst one -> p = 1
    assert learning_table.permutation_p([0.0, 0.0, 0.0], [1.0, 2.0, 3.0]) == 1.0
    # lower is better (collisions): the same data counts the other way
    p = learning_table.permutation_p([0.0] * 3, [1.0, 2.0, 3.0], higher_is_better=False)
    assert p == pytest.approx(1 / 20)
    # identical groups (observed difference 0): of the 6 splits of [1, 0, 1, 0] only {0, 0} vs {1, 1}
    # is below it
    p = learning_table.permutation_p([1.0, 0.0], [1.0, 0.0])
    assert p == pytest.approx(5 / math.comb(4, 2))


def test_permutation_p_sampled_when_too_many_splits():
    a, b = [1.0] * 12, [0.0] * 12  # C(24, 12) = 2.7M splits > limit: sampled, seeded
    p = learning_table.permutation_p(a, b, limit=20_000)
    assert p < 1e-3 and p == learning_table.permutation_p(a, b, limit=20_000)


def test_paired_p_by_hand():
    # three episodes all ahead by 1: of the 8 sign vectors only (+, +, +) reaches 3 -> p = 1/8
    assert learning_table.paired_p([1.0, 1.0, 1.0]) == pytest.approx(1 / 8)
    # ties are dropped; one ahead, one behind: sums 0, 0, 2, -2 -> three of four reach 0
    assert learning_table.paired_p([1.0, -1.0, 0.0, 0.0]) == pytest.approx(3 / 4)
    assert learning_table.paired_p([0.0, 0.0]) == 1.0 and learning_table.paired_p([-1.0]) == 1.0


def test_paired_p_sampled_when_too_many_episodes():
    p = learning_table.paired_p([1.0] * 30 + [-1.0] * 5, limit=20_000)  # 2^35 sign vectors: sampled
    assert p < 1e-3 and p == learning_table.paired_p([1.0] * 30 + [-1.0] * 5, limit=20_000)
    assert learning_table.paired_p([1.0] * 15 + [-1.0] * 15, limit=20_000) > 0.4


def test_paired_cli_on_the_same_episodes(tmp_path, capsys, monkeypatch):
    import json
    import sys

    def write(name, successes):
        episodes = [
            {"map_name": "env1", "seed": s, "on_target": [ok, True], "collisions": [0, 0]}
            for s, ok in enumerate(successes)
        ]
        (tmp_path / name).mkdir()
        metrics = [
            {"map_name": "env1", "n_agents": 2, "success_rate": float(sum(successes)) / len(successes)}
        ]
        (tmp_path / name / "eval.json").write_text(json.dumps({"episodes": episodes, "metrics": metrics}))

    write("a", [True] * 6)
    write("b", [False] * 6)
    argv = ["learning_table", "--agents", "2", "--metrics", "success", "--paired", "A", "B"]
    argv += ["--group", f"A={tmp_path / 'a'}", "--group", f"B={tmp_path / 'b'}"]
    monkeypatch.setattr(sys, "argv", argv)
    learning_table.main()
    out = capsys.readouterr().out
    assert "| success | 100.0 % | 0.0 % | 6 / 0 | 0.0156 |" in out  # 1 / 2^6


def test_paired_sum_of_costs_and_per_map(tmp_path, capsys, monkeypatch):
    import json
    import sys

    def write(name, times):
        # two maps, 3 episodes each; agent times in s, None = never arrived (charged the 2.0 s limit)
        episodes = [
            {"map_name": m, "seed": s, "on_target": [True, True], "collisions": [0, 0], "time_limit": 2.0,
             "time_to_target": times[(m, s)]}
            for (m, s) in times
        ]  # fmt: skip
        (tmp_path / name).mkdir()
        metrics = [{"map_name": m, "n_agents": 2, "success_rate": 1.0} for m in ("env1", "env2")]
        (tmp_path / name / "eval.json").write_text(json.dumps({"episodes": episodes, "metrics": metrics}))

    fast = {(m, s): [0.5, 0.5] for m in ("env1", "env2") for s in range(3)}
    slow = {**fast, **{("env2", s): [0.5, None] for s in range(3)}}  # env2: one agent never arrives
    write("a", fast)
    write("b", slow)
    argv = ["learning_table", "--agents", "2", "--metrics", "success", "--paired", "A", "B", "--per-map"]
    argv += ["--group", f"A={tmp_path / 'a'}", "--group", f"B={tmp_path / 'b'}"]
    monkeypatch.setattr(sys, "argv", argv)
    learning_table.main()
    out = capsys.readouterr().out
    # pooled: mean sum of costs 1.0 s against (3 * 1.0 + 3 * 2.5) / 6 = 1.75 s; 3 episodes ahead: p = 1/8
    assert "2 agents, all maps, A against B on the same 6 episodes" in out
    assert "| sum of costs | 1.00 s | 1.75 s | 3 / 0 | 0.1250 |" in out
    assert "2 agents, env1, A against B on the same 3 episodes" in out
    assert "| sum of costs | 1.00 s | 1.00 s | 0 / 0 | 1.0000 |" in out  # env1: the same costs
    assert "| sum of costs | 1.00 s | 2.50 s | 3 / 0 | 0.1250 |" in out  # env2
