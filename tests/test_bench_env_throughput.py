"""Smoke run of benchmarks/env_throughput.py at tiny size, so a broken benchmark fails the suite."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_env_throughput_quick_prints_its_table() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "env_throughput.py"), "--quick", "--agents", "8", "16"],
        capture_output=True, text=True, timeout=120, env=env, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.strip().splitlines()
    assert "random-64-64-10" in lines[0]
    assert lines[1].split()[:6] == ["N", "copies", "raw", "vec", "ceiling", "mpe2"]
    rows = [line.split() for line in lines[2:]]
    assert [r[0] for r in rows] == ["8", "16"]
    for row in rows:  # every rate is a positive number: the mapf env, the pipeline and the mpe2 peer all ran
        assert all(float(v) > 0 for v in row[2:6]), row
