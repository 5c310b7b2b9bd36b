"""benchmarks/same_episodes.py: counting the episodes two evaluations played alike."""

from __future__ import annotations

import json

import pytest
from bench_scripts import load

same_episodes = load("same_episodes")


def _episode(map_name: str, seed: int, times: list[float | None], collisions: list[int]) -> dict:
    return {
        "map_name": map_name,
        "seed": seed,
        "steps": 10,
        "time_limit": 20.0,
        "time_to_target": times,
        "on_target": [t is not None for t in times],
        "collisions": collisions,
        "lower_bound": [1.0] * len(times),
        "path_length": [1.0] * len(times),
    }


def test_identical_counts_by_hand(tmp_path):
    a = [
        _episode("m", 0, [1.0, 2.0], [0, 0]),
        _episode("m", 1, [1.0, None], [0, 0]),
        _episode("m", 0, [1.0, 2.0, 3.0], [0, 0, 0]),
    ]
    # seed 1 differs in one agent's collisions; the K = 3 episode is the same
    b = [
        _episode("m", 1, [1.0, None], [0, 1]),
        _episode("m", 0, [1.0, 2.0], [0, 0]),
        _episode("m", 0, [1.0, 2.0, 3.0], [0, 0, 0]),
    ]
    assert same_episodes.identical_counts(a, b) == {("m", 2): (1, 2), ("m", 3): (1, 1)}
    path = tmp_path / "eval.json"
    path.write_text(json.dumps({"episodes": a}))
    assert same_episodes.load_episodes(str(tmp_path)) == a


def test_different_episodes_refused():
    a = [_episode("m", 0, [1.0], [0])]
    with pytest.raises(SystemExit, match="same"):
        same_episodes.identical_counts(a, [_episode("m", 5, [1.0], [0])])
    with pytest.raises(SystemExit, match="no eval.json"):
        same_episodes.load_episodes("/nonexistent/dir")


def test_the_script_prints_the_counts(tmp_path):
    # the command line as docs/journal/2026-12-16-rl-after-imitation.md runs it, on two hand-made
    # evaluations of the same episodes
    import os
    import subprocess
    import sys
    from pathlib import Path

    a = [_episode("m", 0, [1.0, 2.0], [0, 0]), _episode("m", 1, [1.0, None], [0, 0])]
    b = [_episode("m", 0, [1.0, 2.0], [0, 0]), _episode("m", 1, [1.0, None], [1, 0])]
    for name, episodes in (("a", a), ("b", b)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "eval.json").write_text(json.dumps({"episodes": episodes}))
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run(
        [
            sys.executable,
            str(root / "benchmarks" / "same_episodes.py"),
            str(tmp_path / "a"),
            str(tmp_path / "b"),
        ],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONPATH": str(root)},
        timeout=60,
    ).stdout
    assert "| `m` | 2 | 1 / 2 |" in out.splitlines()
