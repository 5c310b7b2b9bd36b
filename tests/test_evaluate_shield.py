"""`sb3-mapf evaluate ... --set env.shield=yield` evaluates behind the shield (the decentralized
controller with its safety rule), not the bare policy."""

from __future__ import annotations

import csv
from pathlib import Path

from sb3_mapf.cli import main

QUICKSTART = str(Path(__file__).resolve().parents[1] / "configs" / "quickstart.yaml")


def test_evaluate_applies_the_shield(tmp_path):
    args = ["--maps", "env2", "--agents", "6", "--episodes", "10", "--config", QUICKSTART]
    args += ["--set", "env.max_steps=100", "--set", "eval.start_target_range=[4, 14]"]
    summary = {}
    for label, extra in (("bare", []), ("shielded", ["--set", "env.shield=yield"])):
        assert main(["evaluate", "astar", *args, *extra, "--out", str(tmp_path / label)]) == 0
        with (tmp_path / label / "eval_summary.csv").open() as fh:
            summary[label] = next(csv.DictReader(fh))
    # same episodes: the blind A* direction collides on its own; behind the yield rule no robot does
    assert float(summary["bare"]["agent_collision_rate"]) > 0.1
    assert float(summary["shielded"]["agent_collision_rate"]) == 0.0
