"""Aggregate ``eval.json`` files of several runs (seeds) into mean ± std tables, for docs/journal/.

Usage::

    python benchmarks/learning_table.py --agents 4 \
        --group "A* expert=runs/learn/eval/astar" --group "recipe=runs/learn/guided_s0,runs/learn/guided_s1"

Each ``--group LABEL=DIR[,DIR...]`` names run directories (or evaluation output folders) holding an
``eval.json`` written by ``sb3-mapf evaluate`` / ``sb3-mapf train``; the numbers are the mean ± standard
deviation over the directories of a group (one directory: the value alone).

``--compare A B`` (two group labels) adds, per team size and metric, a one-sided permutation test of
"group A is ahead of group B": each run is summarised by its mean over the maps, and p is the share
of the ways to split the pooled runs into two groups of the same sizes whose difference of means is
at least the observed one (exact when there are at most 200 000 splits, else 200 000 random ones).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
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


def permutation_p(
    a: list[float], b: list[float], higher_is_better: bool = True, limit: int = 200_000
) -> float:
    """One-sided permutation p-value of ``mean(a) - mean(b)`` (sign flipped when lower is better)."""
    sign = 1.0 if higher_is_better else -1.0
    pooled = np.asarray(a + b, dtype=float) * sign
    k, total = len(a), pooled.sum()
    observed = pooled[:k].sum() / k - (total - pooled[:k].sum()) / len(b)
    if math.comb(len(pooled), k) <= limit:
        splits = (list(c) for c in itertools.combinations(range(len(pooled)), k))
    else:
        rng = np.random.default_rng(0)
        splits = (rng.choice(len(pooled), k, replace=False) for _ in range(limit))
    hits = count = 0
    for idx in splits:
        s = pooled[idx].sum()
        hits += s / k - (total - s) / len(b) >= observed - 1e-12
        count += 1
    return hits / count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--group", action="append", required=True, help="LABEL=DIR[,DIR...]")
    parser.add_argument("--agents", type=int, nargs="+", default=[4])
    parser.add_argument("--metrics", nargs="+", default=list(METRICS), choices=list(METRICS))
    parser.add_argument(
        "--compare", nargs=2, metavar=("A", "B"), help="permutation test: is group A ahead of B?"
    )
    args = parser.parse_args()
    groups = []
    for text in args.group:
        label, _, dirs = text.partition("=")
        runs = [_load(d) for d in dirs.split(",") if d]
        if not label or not runs:
            raise SystemExit(
                f"learning_table: --group {text!r} must be LABEL=DIR[,DIR...] with at least one DIR"
            )
        groups.append((label, runs))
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
            if args.compare:
                by_label = dict(groups)
                missing = [g for g in args.compare if g not in by_label]
                if missing:
                    raise SystemExit(
                        f"learning_table: --compare names unknown groups {missing}; groups: {list(by_label)}"
                    )
                a, b = (
                    [float(np.mean([r[(m, n)][key] for m in maps if (m, n) in r])) for r in by_label[g]]
                    for g in args.compare
                )
                p = permutation_p(a, b, higher_is_better=name not in ("collision / agent", "time / A* bound"))
                print(
                    f"\n{args.compare[0]} ahead of {args.compare[1]} (mean over maps, "
                    f"{len(a)} vs {len(b)} runs): one-sided permutation p = {p:.4f}"
                )


if __name__ == "__main__":
    main()
