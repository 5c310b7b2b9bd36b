"""``sb3-mapf benchmark``: every method with the same budget, seeds and evaluation episodes, side by side."""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_mapf.commands._common import add_config_arguments, config_from_args, fail
from sb3_mapf.config import ConfigError

NAME = "benchmark"
HELP = "Train and evaluate the baselines and MADDPG/MATD3 with equal budgets and seeds; write a results page."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_arguments(parser)
    parser.add_argument(
        "--out-dir", type=Path, default=Path("runs/benchmark"), help="runs and tables go here"
    )
    parser.add_argument(
        "--results", type=Path, default=None, help="also write the results page here (docs/RESULTS.md)"
    )


def run(args: argparse.Namespace) -> int:
    try:
        config = config_from_args(args)
    except ConfigError as exc:
        return fail(str(exc))
    from sb3_mapf.benchmark.runner import run_benchmark

    command = "sb3-mapf benchmark " + " ".join(
        ([f"--config {args.config}"] if args.config else [])
        + [f"--set {o}" for o in args.overrides]
        + [f"--out-dir {args.out_dir}"]
        + ([f"--results {args.results}"] if args.results else [])
    )
    report = run_benchmark(config, args.out_dir, command=command)
    print(report.markdown)
    page = args.out_dir / "RESULTS.md"
    page.write_text(report.markdown)
    print(f"results: {page}")
    if args.results is not None:
        args.results.parent.mkdir(parents=True, exist_ok=True)
        args.results.write_text(report.markdown)
        print(f"results: {args.results}")
    return 0
