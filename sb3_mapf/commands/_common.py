"""Helpers shared by the subcommands: config options, loading models or named policies."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sb3_mapf.config import ConfigError, ExperimentConfig, load_config

SCRIPTED = ("astar", "yield", "random")


def add_config_arguments(parser: argparse.ArgumentParser, required: bool = False) -> None:
    parser.add_argument(
        "--config",
        type=Path,
        required=required,
        default=None,
        help="experiment YAML (e.g. configs/quickstart.yaml)",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, YAML-typed, e.g. --set train.total_timesteps=2000 (repeatable)",
    )


def config_from_args(args: argparse.Namespace) -> ExperimentConfig:
    return load_config(args.config, args.overrides)


def config_for_model(args: argparse.Namespace) -> ExperimentConfig:
    """``--config`` if given, else the ``config.yaml`` of the model's run directory, else the defaults.

    Evaluating a model with its own env settings (max_steps, reward weights, ...) is the safe default.
    """
    if args.config is None and args.model not in SCRIPTED:
        model = Path(args.model)
        resolved = (model if model.is_dir() else model.parent) / "config.yaml"
        if resolved.is_file():
            return load_config(resolved, args.overrides)
    return config_from_args(args)


def add_trust_pickle_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help="also load files that need unpickling (model files of older versions or other code); "
        "unpickling runs whatever code the file holds: only for files you trust",
    )


def fail(message: str, code: int = 2) -> int:
    print(f"sb3-mapf: error: {message}", file=sys.stderr)
    return code


def load_policy(
    spec: str, seed: int = 0, algo: str | None = None, trust_pickle: bool = False
) -> tuple[Any, str]:
    """A policy from the command line: ``astar``, ``random``, or a model file (``.zip``) / run directory.

    The algorithm class of a model comes from ``algo``, else from the run's ``config.yaml``
    beside the model, else from the file. ``trust_pickle``: see :func:`sb3_mapf.training.model_io.load_model`.

    :return: the policy (or model) and a label for tables
    """
    from sb3_mapf.training.baselines import make_scripted_policy

    if spec in SCRIPTED:
        return make_scripted_policy(spec, seed=seed), spec
    path = Path(spec)
    if path.is_dir():
        path = path / "model.zip"
    if not path.is_file() and path.with_suffix(".zip").is_file():
        path = path.with_suffix(".zip")
    if not path.is_file():
        raise FileNotFoundError(
            f"model {spec!r} not found; give a .zip, a run directory, or one of {SCRIPTED}"
        )
    from sb3_mapf.training.model_io import load_model

    if algo is None:
        config_file = path.parent / "config.yaml"
        if config_file.is_file():
            try:
                algo = load_config(config_file).algo.name
            except ConfigError:
                algo = None
    model = load_model(path, algo=algo, trust_pickle=trust_pickle)
    return model, algo or type(model).__name__.lower()
