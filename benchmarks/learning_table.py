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

``--paired A B`` tests the same claim on the *episodes*: the evaluations must have played the same
(map, team size, seed) episodes (``sb3-mapf evaluate`` with the same ``--maps``, ``--agents``,
``--episodes``, ``--seed``); each episode's outcome is averaged over a group's runs, and p is the
one-sided sign-flip permutation p of the mean per-episode difference, pooled over the maps (exact for
at most 17 differing episodes, else 200 000 random sign vectors, ``(hits + 1) / (draws + 1)``);
``--per-map`` adds the same test map by map. The outcomes are success, collided agents, on target and
the sum of costs (each agent's first arrival, the limit for one that never arrived). It
says whether these runs beat the other group on these episodes; with one run per group it says
nothing of how another training seed would do.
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


def _sum_of_costs(e: dict) -> float:
    # each agent's first arrival, the limit for one that never arrived (EpisodeRecord.charged_time)
    if "time_limit" not in e or "time_to_target" not in e:
        return float("nan")
    limit = float(e["time_limit"])
    return float(sum(limit if t is None or not np.isfinite(t) else float(t) for t in e["time_to_target"]))


#: Per-episode outcomes of ``--paired``: name -> (function of an episode record, higher is better,
#: unit); an outcome the records do not hold (NaN) is left out.
EPISODE_OUTCOMES = {
    "success": (lambda e: float(all(e["on_target"]) and not any(e["collisions"])), True, "%"),
    "collided agents": (lambda e: float(np.mean([c > 0 for c in e["collisions"]])), False, "%"),
    "on target": (lambda e: float(np.mean(e["on_target"])), True, "%"),
    "sum of costs": (_sum_of_costs, False, "s"),
}


def _episodes(directory: str) -> dict[tuple[str, int, int], dict]:
    path = Path(directory)
    path = path / "eval.json" if path.is_dir() else path
    if not path.is_file():
        raise SystemExit(f"learning_table: no eval.json at {path} (run sb3-mapf train/evaluate there first)")
    return {
        (e["map_name"], len(e["on_target"]), int(e["seed"])): e
        for e in json.loads(path.read_text())["episodes"]
    }


def paired_p(diffs: list[float] | np.ndarray, limit: int = 200_000) -> float:
    """One-sided sign-flip permutation p of ``mean(diffs) > 0`` (``diffs``: per-episode A - B)."""
    d = np.asarray(diffs, dtype=float)
    d = d[d != 0]  # a zero difference is the same under either sign
    if len(d) == 0:
        return 1.0
    observed = d.sum() - 1e-12
    if 2 ** len(d) <= limit:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=len(d))))
        return float(np.mean(signs @ d >= observed))
    rng, hits = np.random.default_rng(0), 0
    for start in range(0, limit, 10_000):
        signs = rng.choice((1.0, -1.0), size=(min(10_000, limit - start), len(d)))
        hits += int(np.sum(signs @ d >= observed))
    return (hits + 1) / (limit + 1)


def _paired(groups: dict[str, list[str]], a: str, b: str, n: int, per_map: bool = False) -> None:
    runs = {g: [_episodes(d) for d in groups[g]] for g in (a, b)}
    keys = sorted(k for k in runs[a][0] if k[1] == n)
    if not keys or any(sorted(k for k in r if k[1] == n) != keys for g in (a, b) for r in runs[g]):
        raise SystemExit(f"learning_table: --paired {a} {b}: the evaluations did not play the same episodes")
    maps = list(dict.fromkeys(k[0] for k in keys))
    for where, sel in [("all maps", keys)] + (
        [(m, [k for k in keys if k[0] == m]) for m in maps] if per_map else []
    ):
        print(
            f"\n{n} agents, {where}, {a} against {b} on the same {len(sel)} episodes "
            "(one-sided sign-flip test):\n"
        )
        print(f"| outcome | {a} | {b} | episodes {a} ahead / behind | p ({a} ahead) |")
        print("|---|---|---|---|---|")
        for name, (outcome, higher, unit) in EPISODE_OUTCOMES.items():
            va, vb = (
                np.array([float(np.mean([outcome(r[k]) for r in runs[g]])) for k in sel]) for g in (a, b)
            )
            if np.isnan(va).any() or np.isnan(vb).any():
                continue
            diff = (va - vb) * (1.0 if higher else -1.0)
            scale, fmt, shown = (100.0, "{:.1f}", " %") if unit == "%" else (1.0, "{:.2f}", " s")
            mean_a, mean_b = (fmt.format(scale * v.mean()) + shown for v in (va, vb))
            print(
                f"| {name} | {mean_a} | {mean_b} | "
                f"{int(np.sum(diff > 0))} / {int(np.sum(diff < 0))} | {paired_p(diff):.4f} |"
            )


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
    parser.add_argument(
        "--paired",
        nargs=2,
        metavar=("A", "B"),
        help="episode-level test: is group A ahead of B on the same episodes?",
    )
    parser.add_argument("--per-map", action="store_true", help="--paired also map by map")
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
    if args.paired:
        dirs = {t.partition("=")[0]: [d for d in t.partition("=")[2].split(",") if d] for t in args.group}
        missing = [g for g in args.paired if g not in dirs]
        if missing:
            raise SystemExit(f"learning_table: --paired names unknown groups {missing}; groups: {list(dirs)}")
        for n in args.agents:
            _paired(dirs, *args.paired, n, per_map=args.per_map)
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
