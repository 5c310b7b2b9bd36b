"""``sb3-mapf benchmark``: every method with the same budget, seeds and evaluation episodes, side by side."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from sb3_mapf.commands._common import (
    add_config_arguments,
    add_scenario_argument,
    config_from_args,
    fail,
    scenarios_from_args,
)
from sb3_mapf.config import ConfigError

NAME = "benchmark"
HELP = "Train and evaluate the baselines and MADDPG/MATD3 with equal budgets and seeds; write a results page."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_arguments(parser)
    parser.add_argument(
        "--out-dir", type=Path, default=Path("runs/benchmark"), help="runs and tables go here"
    )
    parser.add_argument(
        "--results",
        type=Path,
        default=None,
        help="also write the results page here (docs/results/RESULTS.md; its hand-written part is kept)",
    )
    parser.add_argument("--maps", nargs="+", default=None, help="evaluation maps (default: eval.maps)")
    parser.add_argument(
        "--agents", nargs="+", type=int, default=None, help="team sizes (default: eval.agents)"
    )
    add_scenario_argument(parser)


def run(args: argparse.Namespace) -> int:
    try:
        config = config_from_args(args)
        if args.maps is not None:
            config.eval.maps = args.maps
        if args.agents is not None:
            config.eval.agents = args.agents
        config.eval.scenarios = scenarios_from_args(args, config.eval.maps, config.eval.scenarios)
    except (ConfigError, ValueError) as exc:
        return fail(str(exc))
    from sb3_mapf.benchmark.runner import run_benchmark

    command = "sb3-mapf benchmark " + " ".join(
        ([f"--config {args.config}"] if args.config else [])
        + [f"--set {o}" for o in args.overrides]
        + ([f"--maps {' '.join(args.maps)}"] if args.maps else [])
        + ([f"--agents {' '.join(map(str, args.agents))}"] if args.agents else [])
        + ([f"--scen {' '.join(args.scen)}"] if args.scen else [])
        + [f"--out-dir {args.out_dir}"]
        + ([f"--results {args.results}"] if args.results else [])
    )
    report = run_benchmark(config, args.out_dir, command=command)
    print(report.markdown)
    page = args.out_dir / "RESULTS.md"
    page.write_text(report.markdown)
    print(f"results: {page}")
    if args.results is not None:
        from sb3_mapf.benchmark.hand_written import keep_hand_written

        args.results.parent.mkdir(parents=True, exist_ok=True)
        old = args.results.read_text() if args.results.is_file() else None
        args.results.write_text(keep_hand_written(report.markdown, old))  # the notes below the marker stay
        print(f"results: {args.results}")
        for name, figure in report.figures.items():  # the page links its pictures relative to itself
            target = args.results.parent / name
            shutil.copyfile(figure, target)
            print(f"figure: {target}")
    return 0
