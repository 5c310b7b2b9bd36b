"""docs/results/PAPER.md's tables: the paper's Tables 3-4 beside ours, read from finished run directories."""

from __future__ import annotations

import csv
import json

import pytest

from sb3_mapf.benchmark.paper_page import main, paper_figure, paper_tables, read_run

MAPS = ["env1", "env2", "env3", "env4", "env5"]


def _write_run(path, time_of_agent_1, collided_of_agent_1, success=0.5):
    """A run dir as `sb3-mapf train` leaves it, with 4-agent evaluations on env1-env5."""
    path.mkdir()
    with (path / "eval_per_agent.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "method",
                "n_agents",
                "map",
                "agent",
                "time_to_target",
                "collision_rate",
                "on_target_rate",
                "lower_bound",
            ]
        )
        for m in MAPS:
            for i in range(4):
                t, c = (time_of_agent_1, collided_of_agent_1) if i == 0 else (0.5, 0.0)
                w.writerow(["maddpg", 4, m, f"agent_{i}", t, c, 1.0, 0.2])
    with (path / "eval_summary.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "method",
                "n_agents",
                "map",
                "episodes",
                "success_rate",
                "on_target_share",
                "ratio_to_lower_bound",
            ]
        )
        for m in MAPS:
            w.writerow(["maddpg", 4, m, 100, success, 0.75, 1.5])
    (path / "train_info.json").write_text(
        json.dumps({"num_timesteps": 3000, "wall_time_s": 120.0, "curriculum": {"episodes": 50}})
    )
    (path / "progress.csv").write_text(
        "curriculum/episodes,train/n_updates,train/critic_loss_agent_0,rollout/ep_rew_mean\n"
        "10,5,2.0,-10\n50,9,1.0,-5\n"
    )


def test_tables_put_the_paper_beside_the_mean_and_sd_over_seeds(tmp_path):
    _write_run(tmp_path / "s0", 0.2, 0.10, success=0.4)
    _write_run(tmp_path / "s1", 0.4, 0.30, success=0.6)
    text = paper_tables([read_run(tmp_path / "s0"), read_run(tmp_path / "s1")])
    lines = text.splitlines()
    # agent 1 on env1: times 0.2 and 0.4 -> 0.300 ± 0.141 (sd with ddof 1 = 0.2 / sqrt 2); the mean
    # over the 4 agents: (0.2 + 1.5) / 4 = 0.425 and (0.4 + 1.5) / 4 = 0.475 -> 0.450 ± 0.035
    assert "| env1 | paper | 0.203 | 0.233 | 0.217 | 0.205 | 0.214 |" in lines
    assert (
        "| env1 | ours | 0.300 ± 0.141 | 0.500 ± 0.000 | 0.500 ± 0.000 | 0.500 ± 0.000 | 0.450 ± 0.035 |"
        in lines
    )
    # collisions of agent 1: 10 % and 30 % per map -> 20 % ± 14 %; the total sums the 5 maps: 50 %, 150 %
    assert "| env5 | ours | 20 % ± 14 % | 0 % ± 0 % | 0 % ± 0 % | 0 % ± 0 % | 5.0 % ± 3.5 % |" in lines
    assert "| total | ours | 100 % ± 71 % | 0 % ± 0 % | 0 % ± 0 % | 0 % ± 0 % | 25.0 % ± 17.7 % |" in lines
    assert "| total | paper | 34 % | 35 % | 35 % | 38 % | 35.5 % |" in lines
    assert "| 4 | success | 50 % ± 14 % | 50 % ± 14 % | 50 % ± 14 % | 50 % ± 14 % | 50 % ± 14 % |" in lines


def test_bad_runs_are_named(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="empty is not a finished training run: eval_per_agent.csv"):
        read_run(tmp_path / "empty")
    with pytest.raises(SystemExit) as exc:
        main([str(tmp_path / "empty")])
    assert exc.value.code == 2 and "not a finished training run" in capsys.readouterr().err
    with pytest.raises(ValueError, match="at least one run"):
        paper_tables([])


def test_main_writes_the_page_and_figure(tmp_path):
    _write_run(tmp_path / "s0", 0.2, 0.1)
    main([str(tmp_path / "s0"), "--out", str(tmp_path / "p.md"), "--figure", str(tmp_path / "f.png")])
    page = (tmp_path / "p.md").read_text()
    assert "| s0 | 3,000 | 50 | 9 | 2 |" in page and "| env1 | ours | 0.200 |" in page
    assert (tmp_path / "f.png").stat().st_size > 1000
    assert paper_figure([read_run(tmp_path / "s0")], tmp_path / "g.png").is_file()


def test_the_page_names_its_command_links_its_figure_and_keeps_the_notes(tmp_path, capsys):
    from sb3_mapf.benchmark.hand_written import MARKER

    _write_run(tmp_path / "s0", 0.2, 0.1)
    page = tmp_path / "docs" / "results" / "PAPER.md"
    page.parent.mkdir(parents=True)
    notes = f"{MARKER}\n## The claim\n\nWritten by hand.\n"
    page.write_text("# an old run\n\n| stale | table |\n\n" + notes)
    figure = tmp_path / "docs" / "results" / "curves.png"
    main([str(tmp_path / "s0"), "--out", str(page), "--figure", str(figure)])
    text = page.read_text()
    assert text.startswith("# The paper's claim, at the paper's budget\n")
    command = f"python -m sb3_mapf.benchmark.paper_page {tmp_path / 's0'} --out {page} --figure {figure}"
    assert f"- Command: `{command}`" in text
    assert "](curves.png)" in text and figure.is_file()  # linked relative to the page
    assert text.endswith("\n\n" + notes) and "stale" not in text
    assert f"page: {page}" in capsys.readouterr().out


def test_page_names_the_world_and_the_curriculum_of_the_runs(tmp_path):
    _write_run(tmp_path / "s0", 0.5, 0.0)
    (tmp_path / "s0" / "config.yaml").write_text(
        "env: {physics: mpe, guide: local-astar, arrival: acting}\n"
        "curriculum: {stages: [{episodes: 200}, {episodes: 200}, {episodes: 300}]}\n"
    )
    run = read_run(tmp_path / "s0")
    assert run.stage_ends == [200, 400]
    assert run.world == "physics `mpe`, guide `local-astar`, arrival `acting`"
    page = tmp_path / "p.md"
    main([str(tmp_path / "s0"), "--out", str(page), "--figure", str(tmp_path / "f.png"), "--title", "A test"])
    text = page.read_text()
    assert text.startswith("# A test\n") and "--title 'A test'" in text
    assert "- World: physics `mpe`, guide `local-astar`, arrival `acting`" in text
    assert "after 200, 400 episodes" in text
    # a run dir without a config: the kinematic world's defaults, no stage lines
    _write_run(tmp_path / "old", 0.5, 0.0)
    assert read_run(tmp_path / "old").world == "physics `rigid`, guide `astar`, arrival `team`"
    assert read_run(tmp_path / "old").stage_ends == []
