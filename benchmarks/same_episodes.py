"""Count the episodes two evaluations played identically (e.g. a learned actor and the guide it imitates).

Usage::

    python benchmarks/same_episodes.py runs/rlshield/imitation/s0 runs/rlshield/yield

Both arguments are ``eval.json`` files or folders holding one, written by ``sb3-mapf evaluate`` on the
same episodes (same ``--maps``, ``--agents``, ``--episodes``, ``--seed``, ``--scen``). Two episodes are
identical when their whole record is: steps, every agent's time to target, arrival, collisions and
path length. Equal records mean the two controllers executed the same moves (up to moves that change
none of these), so an actor whose episodes are all identical to the guide's adds nothing to it.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path


def load_episodes(location: str) -> list[dict]:
    """The episode records of an ``eval.json`` (or of the one in folder ``location``)."""
    path = Path(location)
    path = path / "eval.json" if path.is_dir() else path
    if not path.is_file():
        raise SystemExit(f"same_episodes: no eval.json at {path} (run sb3-mapf evaluate there first)")
    return json.loads(path.read_text())["episodes"]


def identical_counts(a: list[dict], b: list[dict]) -> dict[tuple[str, int], tuple[int, int]]:
    """Per (map, team size): (identical episodes, episodes), pairing the episodes by map, size and seed.

    :raise SystemExit: when the two evaluations did not play the same episodes
    """
    key = lambda e: (e["map_name"], len(e["on_target"]), e["seed"])  # noqa: E731
    by_key = {key(e): e for e in b}
    if sorted(by_key) != sorted(key(e) for e in a):
        raise SystemExit("same_episodes: the two evaluations did not play the same (map, K, seed) episodes")
    counts: dict[tuple[str, int], list[int]] = defaultdict(lambda: [0, 0])
    for episode in a:
        cell = counts[key(episode)[:2]]
        cell[0] += episode == by_key[key(episode)]
        cell[1] += 1
    return {k: (v[0], v[1]) for k, v in counts.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("a", help="eval.json (or its folder) of the first evaluation")
    parser.add_argument("b", help="eval.json (or its folder) of the second, on the same episodes")
    args = parser.parse_args()
    print("| map | K | identical episodes |\n|---|---|---|")
    for (map_name, k), (same, total) in identical_counts(
        load_episodes(args.a), load_episodes(args.b)
    ).items():
        print(f"| `{map_name}` | {k} | {same} / {total} |")


if __name__ == "__main__":
    main()
