"""Helpers shared by the subcommands: config options, a named policy or a model (:func:`sb3_mapf.load`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sb3_mapf import methods
from sb3_mapf.config import ExperimentConfig, load_config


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
    """The positional ``model`` and the config options (a model is evaluated with its run's config
    unless ``--config`` says otherwise; its algorithm is the one its file records)."""
    policies = methods.method_names(methods.POLICY_KINDS)
    parser.add_argument(
        "model",
        help=f"model .zip, run directory, a shipped model ({shipped_models_help()}), or a policy method: "
        f"{', '.join(policies)}",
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
    """The config the model ``spec`` was trained with (:func:`sb3_mapf.models.loading.trained_config`);
    ``None`` for a policy method or when there is none."""
    from sb3_mapf.models.loading import trained_config

    return None if spec in methods.method_names(methods.POLICY_KINDS) else trained_config(spec)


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


def acting_env_kwargs(args: argparse.Namespace, config: ExperimentConfig) -> dict[str, Any]:
    """The env arguments ``args.model`` acts with (:func:`sb3_mapf.training.train.method_env_kwargs`:
    its own guide, observation channels and shield), except where ``--set`` names one of those: what the
    user asks for on the command line wins (``--set env.shield=pibt`` puts any model behind the shield).
    """
    from sb3_mapf.training.train import method_env_kwargs

    kwargs = method_env_kwargs(config, args.model)
    named = {text.partition("=")[0].strip() for text in args.overrides or []}
    for key in methods.METHOD_ENV_KEYS:
        if f"env.{key}" in named:
            kwargs[key] = getattr(config.env, key)
    return kwargs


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


def policy_or_model(spec: str, seed: int = 0, trust_pickle: bool = False) -> tuple[Any, str]:
    """A policy from the command line: a scripted or planner method by name, else the model of a file,
    run directory or shipped model (``pretrained:NAME``), loaded by :func:`sb3_mapf.load` on the CPU
    (evaluation acts on small batches, where the CPU is the fast device).

    :param seed: the seed of a stochastic policy method
    :param trust_pickle: see :func:`sb3_mapf.load`
    :return: the policy (or model) and a label for tables: the method's name, the ``pretrained:NAME``,
        or the model's algorithm (``maddpg``, ``matd3``)
    :raises FileNotFoundError: neither a policy method nor a model, naming both kinds of choices
    :raises ValueError: a model file that does not load (:func:`sb3_mapf.load` says why)
    """
    policies = methods.method_names(methods.POLICY_KINDS)
    if spec in policies:
        return methods.get_method(spec).make_policy(seed), spec
    from sb3_mapf import models
    from sb3_mapf.models.loading import load

    try:
        model = load(spec, device="cpu", trust_pickle=trust_pickle, acting_only=True)
    except FileNotFoundError as exc:
        raise FileNotFoundError(f"{exc}; or a policy method: {', '.join(policies)}") from None
    return model, spec if models.is_pretrained(spec) else type(model).__name__.lower()
