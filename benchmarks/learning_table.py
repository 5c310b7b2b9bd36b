"""Aggregate ``eval.json`` files of several runs (seeds) into mean ± std tables, for docs/LEARNING.md.

Usage::

    python benchmarks/learning_table.py --agents 4 \
        --group "A* expert=runs/learn/eval/astar" --group "recipe=runs/learn/guided_s0,runs/learn/guided_s1"

Each ``--group LABEL=DIR[,DIR...]`` names run directories (or evaluation output folders) holding an
``eval.json`` written by ``sb3-mapf evaluate`` / ``sb3-mapf train``; the numbers are the mean ± standard
deviation over the directories of a group (one directory: the value alone).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

METRICS = {
    "success": ("success_rate", "%"),
    "collision / agent": ("agent_collision_rate", "%"),
    "on target": ("on_target_share", "%"),
    "time / A* bound": ("ratio_to_lower_bound", "x"),
}


def _load(directory: str) -> dict[tuple[str, int], dict]:
    path = Path(directory)
    path = path / "eval.json" if path.is_dir() else path
    if not path.is_file():
        raise SystemExit(f"learning_table: no eval.json at {path} (run sb3-mapf train/evaluate there first)")
    data = json.loads(path.read_text())
    return {(m["map_name"], int(m["n_agents"])): m for m in data["metrics"]}


def _cell(values: list[float], unit: str) -> str:
    if not values:
        return "–"
    scale, fmt = (100.0, "{:.0f}") if unit == "%" else (1.0, "{:.2f}")
    mean = fmt.format(scale * float(np.mean(values)))
    if len(values) == 1:
        return mean + (" %" if unit == "%" else "")
    spread = fmt.format(scale * float(np.std(values)))
    return f"{mean} ± {spread}" + (" %" if unit == "%" else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--group", action="append", required=True, help="LABEL=DIR[,DIR...]")
    parser.add_argument("--agents", type=int, nargs="+", default=[4])
    parser.add_argument("--metrics", nargs="+", default=list(METRICS), choices=list(METRICS))
    args = parser.parse_args()
    groups = []
    for text in args.group:
        label, _, dirs = text.partition("=")
        groups.append((label, [_load(d) for d in dirs.split(",") if d]))
    maps = list(dict.fromkeys(k[0] for _, runs in groups for run in runs for k in run))
    for n in args.agents:
        for name in args.metrics:
            key, unit = METRICS[name]
            print(f"\n{n} agents, {name}:\n")
            print("| method | " + " | ".join(maps) + " |")
            print("|---" * (len(maps) + 1) + "|")
            for label, runs in groups:
                cells = [_cell([r[(m, n)][key] for r in runs if (m, n) in r], unit) for m in maps]
                print(f"| {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
