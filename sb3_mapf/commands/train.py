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
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="continue the run in RUN_DIR from its newest good checkpoint, with its saved config.yaml; "
        "--set may change only train.total_timesteps, train.checkpoint_freq, logging, threads/device, "
        "algo.learning_rate and the eval/render sections (anything else is refused, naming the key); "
        "Ctrl-C/SIGTERM save a checkpoint",
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="train afresh into a run directory that holds a previous run, deleting that run's "
        "checkpoints, model and logs first (without it such a directory is refused)",
    )
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help="with --resume: also load a checkpoint of an older version, whose state.pkl and "
        "replay_buffer.pkl are pickles; unpickling runs whatever code the files hold, so only for "
        "checkpoints you wrote yourself (checkpoints of this version hold no code and need no flag)",
    )


def run(args: argparse.Namespace) -> int:
    resume = getattr(args, "resume", None)
    if resume is not None:
        if args.config is not None or args.run_dir is not None:
            return fail("--resume RUN_DIR uses the run's config.yaml and directory; drop --config/--run-dir")
        if not (resume / "config.yaml").is_file():
            return fail(f"cannot resume {str(resume)!r}: no config.yaml there (not a run directory)")
        args.config, args.run_dir = resume / "config.yaml", resume
    try:
        config = config_from_args(args)
    except ConfigError as exc:
        return fail(str(exc))
    if args.no_eval:
        config.eval.enabled = False
        config.render.enabled = False
    run_dir = args.run_dir or Path("runs") / config.name
    if args.overwrite and resume is not None:
        return fail("--overwrite starts a new run, --resume continues one: choose one")
    from sb3_mapf.training.checkpoints import CheckpointError, TrainingInterrupted
    from sb3_mapf.training.run_dir import RunDirError
    from sb3_mapf.training.train import run_experiment

    try:
        out = run_experiment(
            config,
            run_dir,
            resume=resume is not None,
            overwrite=args.overwrite,
            trust_pickle=args.trust_pickle,
        )
    except (CheckpointError, RunDirError, ConfigError) as exc:
        return fail(str(exc))
    except TrainingInterrupted as exc:
        where = f"checkpoint {exc.checkpoint.path} saved" if exc.checkpoint is not None else "stopped at once"
        print(f"sb3-mapf: interrupted by {exc.args[0]}: {where}; continue: sb3-mapf train --resume {run_dir}")
        return exc.exit_code
    if "result" in out:
        print(out["result"].to_markdown())
    for kind, path in out.items():
        if kind != "result":
            print(f"{kind}: {path}")
    return 0
