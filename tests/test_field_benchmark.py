"""The MovingAI-style evaluation: scenario blocks as episodes, the CLI's --scen, the field page."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_mapf.config import ConfigError, load_config
from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.scenario import load_scenario
from sb3_mapf.evaluation.evaluation import episode_options, evaluate, run_episode
from sb3_mapf.methods import get_method

SCEN = "random-32-32-10-random-1"


def test_episode_options_walk_the_file_in_blocks_then_go_random():
    lines = len(load_scenario(SCEN))  # 461 agents in the genuine file
    assert lines == 461
    assert episode_options(SCEN, 64, 0) == {"scenario": SCEN, "scenario_offset": 0}
    assert episode_options(SCEN, 64, 6) == {"scenario": SCEN, "scenario_offset": 384}  # 6*64+64 <= 461
    assert episode_options(SCEN, 64, 7) == {"scenario": None}  # 7*64+64 = 512 > 461
    assert episode_options(None, 64, 0) is None


def test_scenario_episodes_start_where_the_file_says():
    env = mapf_v0.parallel_env(n_agents=8, map_name="random-32-32-10", max_steps=5)
    scen = load_scenario(SCEN)
    for e in (0, 1):
        run_episode(env, get_method("astar").make_policy(0), seed=e, options=episode_options(scen, 8, e))
        starts, _ = scen.cells(env.grid_map, 8, offset=8 * e)
        first = env.trajectory().positions[0]
        np.testing.assert_allclose(first, starts + 0.5)  # agents start at the cell centres
    env.close()


def test_evaluate_with_a_scenario_is_the_same_for_every_method_and_reproducible():
    kwargs = dict(maps=["random-32-32-10"], n_agents=[4], episodes=3, seed=7, max_steps=30)
    a = evaluate(get_method("yield").make_policy(0), scenarios={"random-32-32-10": SCEN}, **kwargs)
    b = evaluate(get_method("yield").make_policy(0), scenarios={"random-32-32-10": SCEN}, **kwargs)
    c = evaluate(get_method("yield").make_policy(0), **kwargs)
    rec_a = [r.to_dict() for r in a.episodes]
    assert len(rec_a) == 3 and rec_a == [r.to_dict() for r in b.episodes]
    # the scenario's first block is not what a random reset with the same seed draws
    assert rec_a[0]["lower_bound"] != c.episodes[0].to_dict()["lower_bound"]
    with pytest.raises(ValueError, match="not evaluated"):
        evaluate(get_method("yield").make_policy(0), scenarios={"env1": SCEN}, **kwargs)


def test_config_checks_maps_and_scenarios_when_it_loads():
    with pytest.raises(ConfigError, match="nope"):
        load_config(None, ["eval.maps=[env1, nope]"])
    with pytest.raises(ConfigError, match="curriculum.stages.0.map_name"):
        load_config(None, ["curriculum.stages=[{map_name: typo, episodes: 3}]"])
    with pytest.raises(ConfigError, match="not in maps"):
        load_config(None, [f"eval.scenarios={{random-32-32-10: {SCEN}}}"])
    cfg = load_config(None, ["eval.maps=[random-32-32-10]", f"eval.scenarios={{random-32-32-10: {SCEN}}}"])
    assert cfg.eval.scenarios == {"random-32-32-10": SCEN}


def test_field_benchmark_writes_the_page_and_the_plot(tmp_path, capsys):
    from sb3_mapf.benchmark.hand_written import MARKER
    from sb3_mapf.cli import main

    results = tmp_path / "docs" / "results" / "MOVINGAI.md"
    results.parent.mkdir(parents=True)
    notes = f"{MARKER}\n## Notes\n\nWritten by hand.\n"
    results.write_text("# an old run\n\n| stale | table |\n\n" + notes)
    code = main(
        [
            "benchmark",
            "--config",
            "configs/movingai.yaml",
            "--set",
            "eval.episodes=1",
            "--set",
            "benchmark.methods=[yield, pibt]",
            "--maps",
            "random-32-32-10",
            "empty-32-32",
            "--scen",
            SCEN,
            "-",
            "--agents",
            "4",
            "8",
            "--out-dir",
            str(tmp_path / "run"),
            "--results",
            str(results),
        ]
    )
    assert code == 0
    page = results.read_text()
    assert "## random-32-32-10" in page and "## empty-32-32" in page and "| method | K = 4 | K = 8 |" in page
    assert "PIBT (centralized planner) | 100.0 % | 100.0 %" in page  # the planner solves these tiny teams
    assert page.endswith("\n\n" + notes) and page.count(MARKER) == 1 and "stale" not in page  # notes kept
    assert (results.parent / "movingai-success-vs-agents.png").stat().st_size > 10_000
    code = main(["benchmark", "--config", "configs/movingai.yaml", "--scen", "nope.scen"])
    assert code == 2 and "--scen gives 1 scenario file(s) for 5 map(s)" in capsys.readouterr().err


def test_field_page_shows_the_shields_messages_per_decision():
    from sb3_mapf.benchmark.field_page import field_page
    from sb3_mapf.benchmark.runner import BenchmarkReport

    kwargs = dict(maps=["env2"], n_agents=[6], episodes=2, seed=0, max_steps=60)
    shielded = evaluate(get_method("astar").make_policy(0), shield="pibt", **kwargs)
    bare = evaluate(get_method("yield").make_policy(0), **kwargs)
    report = BenchmarkReport(results={"astar": {0: shielded}, "yield": {0: bare}}, wall_time_s={})
    config = load_config(None, ["eval.maps=[env2]", "eval.agents=[6]"])
    lines = field_page(config, report).splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("Messages per decision (pibt shield only"))
    assert "robots within 2 cells" in lines[at]
    assert lines[at + 2] == "| method | K = 6 |"
    mpd = shielded.get("env2", 6).aggregates["messages_per_decision"]
    assert lines[at + 4] == f"| {get_method('astar').label} | {mpd:.2f} |"
    assert lines[at + 5] == f"| {get_method('yield').label} | – |"  # no shield, no messages
