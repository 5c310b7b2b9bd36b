"""Helpers shared by the subcommands: config options, loading models or named policies."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sb3_mapf import methods
from sb3_mapf.config import ConfigError, ExperimentConfig, load_config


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


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """The positional ``model``, ``--algo`` with the choices the method registry allows, and the config
    options (a model is evaluated with its run's config unless ``--config`` says otherwise)."""
    policies = methods.method_names(methods.POLICY_KINDS)
    parser.add_argument(
        "model",
        help=f"model .zip, run directory, a shipped model ({shipped_models_help()}), or a policy method: "
        f"{', '.join(policies)}",
    )
    parser.add_argument(
        "--algo",
        choices=methods.method_names(["learned"]),
        default=None,
        help="learned method of the model file (default: the run's config.yaml, else maddpg)",
    )
    add_config_arguments(parser)


def add_scenario_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scen",
        nargs="+",
        default=None,
        metavar="SCEN",
        help="MovingAI .scen file (or shipped name) per map of --maps, in the same order ('-': none for "
        "that map): episode e of K agents is the file's agents e*K ... e*K+K-1, further episodes seeded "
        "random instances",
    )


def scenarios_from_args(
    args: argparse.Namespace, maps: list[str], default: dict[str, str] | None = None
) -> dict[str, str]:
    """The map → scenario mapping of ``--scen`` (paired with the maps by position), else ``default``.

    :raises ValueError: when the counts differ or a file does not load (naming it)
    """
    scen = getattr(args, "scen", None)
    if scen is None:
        return {m: s for m, s in (default or {}).items() if m in maps}
    if len(scen) != len(maps):
        raise ValueError(
            f"--scen gives {len(scen)} scenario file(s) for {len(maps)} map(s) {list(maps)}: give one per map"
        )
    from sb3_mapf.envs.scenario import load_scenario

    pairs = {m: s for m, s in zip(maps, scen, strict=True) if s != "-"}
    for s in pairs.values():
        try:
            load_scenario(s)
        except FileNotFoundError as exc:
            raise ValueError(f"--scen: {exc}") from None
    return pairs


def add_eval_selection_arguments(parser: argparse.ArgumentParser) -> None:
    """``--maps``, ``--agents``, ``--episodes``, ``--seed``: what :func:`eval_selection` reads."""
    parser.add_argument("--maps", nargs="+", default=None, help="maps (default: the config's eval.maps)")
    parser.add_argument(
        "--agents", nargs="+", type=int, default=None, help="team sizes (default: eval.agents)"
    )
    parser.add_argument(
        "--episodes", type=int, default=None, help="episodes per map (default: eval.episodes)"
    )
    parser.add_argument("--seed", type=int, default=None, help="episode e uses seed+e (default: eval.seed)")


def eval_selection(
    args: argparse.Namespace, config: ExperimentConfig
) -> tuple[int, list[int], int, list[str]]:
    """``--episodes``, ``--agents``, ``--seed`` and ``--maps``, each defaulting to the config's ``eval``.

    :raises ValueError: for a count below 1 (the message names the option and the value)
    """
    episodes = args.episodes if args.episodes is not None else config.eval.episodes
    if episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    agents = args.agents or config.eval.agents
    if any(n < 1 for n in agents):
        raise ValueError(f"--agents must be positive team sizes, got {agents}")
    seed = args.seed if args.seed is not None else config.eval.seed
    return episodes, agents, seed, args.maps or config.eval.maps


def config_from_args(args: argparse.Namespace) -> ExperimentConfig:
    return load_config(args.config, args.overrides)


def shipped_models_help() -> str:
    """``pretrained:NAME`` choices for help texts (:mod:`sb3_mapf.models`)."""
    from sb3_mapf import models

    return ", ".join(models.PREFIX + name for name in models.names())


def model_config_file(spec: str) -> Path | None:
    """The config a model was trained with: the shipped model's for ``pretrained:NAME``, else the
    ``config.yaml`` of the model's run directory; ``None`` for a policy method or when there is none
    (an unknown ``pretrained:NAME`` included: loading it reports the names there are).
    """
    from sb3_mapf import models

    if models.is_pretrained(spec):
        name = spec[len(models.PREFIX) :]
        return models.config_path(name) if name in models.names() else None
    if spec in methods.method_names(methods.POLICY_KINDS):
        return None
    model = Path(spec)
    resolved = (model if model.is_dir() else model.parent) / "config.yaml"
    return resolved if resolved.is_file() else None


def config_for_model(args: argparse.Namespace) -> ExperimentConfig:
    """``--config`` if given, else the config the model was trained with (:func:`model_config_file`),
    else the defaults.

    Evaluating a model with its own env settings (max_steps, reward weights, guide, ...) is the safe
    default.
    """
    if args.config is None:
        resolved = model_config_file(args.model)
        if resolved is not None:
            return load_config(resolved, args.overrides)
    return config_from_args(args)


def add_trust_pickle_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help="also load files that need unpickling (model files of older versions or other code); "
        "unpickling runs whatever code the file holds: only for files you trust",
    )


def file_stem(label: str) -> str:
    """``label`` as part of a file name (``pretrained:movingai`` -> ``pretrained-movingai``: no ':' in
    paths, which Windows refuses)."""
    return label.replace(":", "-")


def fail(message: str, code: int = 2) -> int:
    print(f"sb3-mapf: error: {message}", file=sys.stderr)
    return code


def load_policy(spec: str, seed: int = 0, algo: str | None = None, **load_kwargs: Any) -> tuple[Any, str]:
    """A policy from the command line: a scripted or planner method by name, or a model file
    (``.zip``) / run directory / shipped model (``pretrained:NAME``) loaded through
    :func:`sb3_mapf.training.model_io.load_model`.

    The algorithm class of a model comes from ``algo`` (a learned method's name), else from the run's
    ``config.yaml`` beside the model (the registry's for a shipped model), else MADDPG.

    :param load_kwargs: passed on to the loader
    :return: the policy (or model) and a label for tables
    """
    from sb3_mapf import models

    policies = methods.method_names(methods.POLICY_KINDS)
    if spec in policies:
        return methods.get_method(spec).make_policy(seed), spec
    if models.is_pretrained(spec):
        from sb3_mapf.training.model_io import load_model

        cls = methods.algorithm_class(algo) if algo is not None else None
        return load_model(spec, algo=cls, **load_kwargs), spec
    path = Path(spec)
    if path.is_dir():
        path = path / "model.zip"
    if not path.is_file() and path.with_suffix(".zip").is_file():
        path = path.with_suffix(".zip")
    if not path.is_file():
        raise FileNotFoundError(
            f"model {spec!r} not found; give a .zip, a run directory, or one of {', '.join(policies)}, "
            f"or a shipped model: {shipped_models_help()}"
        )
    from sb3_mapf.training.model_io import load_model

    if algo is None:
        config_file = path.parent / "config.yaml"
        if config_file.is_file():
            try:
                algo = load_config(config_file).algo.name
            except ConfigError:
                algo = None
    cls = methods.algorithm_class(algo) if algo is not None else None
    model = load_model(path, algo=cls, **load_kwargs)
    return model, algo or type(model).__name__.lower()
