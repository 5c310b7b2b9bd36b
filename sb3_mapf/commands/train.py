"""``sb3-mapf train``: train from a YAML config, then evaluate and draw as the config asks."""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_mapf.commands._common import add_config_arguments, config_from_args, fail
from sb3_mapf.config import ConfigError

NAME = "train"
HELP = "Train MADDPG/MATD3 from a YAML config (curriculum, checkpoints, final evaluation and picture)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_arguments(parser)
    parser.add_argument(
        "--run-dir", type=Path, default=None, help="run directory (default: runs/<config name>)"
    )
    parser.add_argument("--no-eval", action="store_true", help="skip the final evaluation and picture")


def run(args: argparse.Namespace) -> int:
    try:
        config = config_from_args(args)
    except ConfigError as exc:
        return fail(str(exc))
    if args.no_eval:
        config.eval.enabled = False
        config.render.enabled = False
    run_dir = args.run_dir or Path("runs") / config.name
    from sb3_mapf.training.train import run_experiment

    out = run_experiment(config, run_dir)
    if "result" in out:
        print(out["result"].to_markdown())
    for kind, path in out.items():
        if kind != "result":
            print(f"{kind}: {path}")
    return 0
