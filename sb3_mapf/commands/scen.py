"""``sb3-mapf scen``: a MovingAI scenario file for any map (random distinct starts and goals)."""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_mapf.commands._common import fail

NAME = "scen"
HELP = (
    "Write a MovingAI .scen scenario for a map: random distinct starts and goals in its largest "
    "connected region, with buckets and octile optimal lengths."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("map", help="map name (env1, random-32-32-10, room-32-32-4-s0, ...) or .map file")
    parser.add_argument("--agents", type=int, required=True, help="number of agent lines")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--out", type=Path, required=True, help="output .scen file")


def run(args: argparse.Namespace) -> int:
    from sb3_mapf.envs.maps import get_map
    from sb3_mapf.envs.scenario import generate_scenario, save_scenario

    if args.out.suffix.lower() != ".scen":
        return fail(f"--out must end in .scen, got {str(args.out)!r}")
    if args.agents < 1:
        return fail(f"--agents must be >= 1, got {args.agents}")
    if args.seed < 0:
        return fail(f"--seed must be >= 0, got {args.seed}")
    if not args.out.parent.is_dir():
        return fail(f"--out: directory {str(args.out.parent)!r} does not exist")
    try:
        grid_map = get_map(args.map)
        # the map column names the file the scenario belongs to, as in the benchmark's files
        map_file = Path(args.map).name if Path(args.map).suffix == ".map" else f"{grid_map.name}.map"
        scenario = generate_scenario(grid_map, args.agents, seed=args.seed, map_file=map_file)
    except (FileNotFoundError, ValueError, TypeError) as exc:
        return fail(str(exc))
    path = save_scenario(scenario, args.out)
    longest = max(a.optimal_length for a in scenario.agents)
    print(
        f"scenario: {path} ({len(scenario)} agents on {grid_map.name!r}, "
        f"longest optimal length {longest:.2f})"
    )
    return 0
