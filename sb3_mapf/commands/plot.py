"""``sb3-mapf plot``: training curves of a run (critic loss per agent, Fig. 8; episode reward, Fig. 9)."""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_mapf.commands._common import fail

NAME = "plot"
HELP = "Plot a run's critic loss per agent (Fig. 8) and mean episode reward (Fig. 9) as PNG."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=Path, help="run directory (holds progress.csv)")
    parser.add_argument(
        "--out", type=Path, default=None, help="output directory (default: the run directory)"
    )


def run(args: argparse.Namespace) -> int:
    from sb3_mapf.evaluation.plots import plot_training

    try:
        written = plot_training(args.run_dir, args.out)
    except (FileNotFoundError, ValueError) as exc:
        return fail(str(exc))
    for kind, path in written.items():
        print(f"{kind}: {path}")
    return 0
