"""``sb3-mapf evaluate``: Tables 3-4 and the MAPF summary for a model or a scripted policy."""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_mapf.commands._common import (
    acting_env_kwargs,
    add_eval_selection_arguments,
    add_model_arguments,
    add_scenario_argument,
    add_trust_pickle_argument,
    config_for_model,
    eval_selection,
    fail,
    file_stem,
    policy_or_model,
    scenarios_from_args,
)
from sb3_mapf.config import ConfigError

NAME = "evaluate"
HELP = "Evaluate a model (or a scripted policy by name) on fixed-seed episodes; write Markdown, CSV, JSON."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_eval_selection_arguments(parser)
    add_scenario_argument(parser)
    parser.add_argument(
        "--out", type=Path, default=None, help="directory for the tables (default: beside the model)"
    )
    add_trust_pickle_argument(parser)
    add_model_arguments(parser)


def free_stem(out_dir: Path, stem: str) -> str:
    """``stem``, or ``stem_2``, ``stem_3``, ... : the first whose tables do not exist yet in ``out_dir``,
    so that evaluating a run directory again never replaces the training's own evaluation. Only the
    tables count (:func:`~sb3_mapf.evaluation.tables.table_paths`): a user's ``eval.log`` is not one."""
    from sb3_mapf.evaluation.tables import table_paths  # here: the CLI's import stays free of torch

    candidate, k = stem, 1
    while any(path.exists() for path in table_paths(out_dir, candidate).values()):
        k += 1
        candidate = f"{stem}_{k}"
    return candidate


def run(args: argparse.Namespace) -> int:
    try:
        config = config_for_model(args)
    except ConfigError as exc:
        return fail(str(exc))
    try:
        episodes, agents, seed, maps = eval_selection(args, config)
    except ValueError as exc:
        return fail(str(exc))
    try:
        scenarios = scenarios_from_args(args, maps, config.eval.scenarios)
    except ValueError as exc:
        return fail(str(exc))
    try:
        policy, label = policy_or_model(args.model, seed=seed, trust_pickle=args.trust_pickle)
    except (FileNotFoundError, ValueError) as exc:
        return fail(str(exc))
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        return fail(f"--out {str(args.out)!r} is a file; give a directory for the tables")
    from sb3_mapf.evaluation.evaluation import evaluate

    try:
        result = evaluate(
            policy,
            maps=maps,
            scenarios=scenarios,
            n_agents=agents,
            episodes=episodes,
            seed=seed,
            deterministic=config.eval.deterministic,
            method=label,
            **acting_env_kwargs(args, config),
        )
    except ValueError as exc:  # a map, team size or scenario the env cannot use: it says which
        return fail(str(exc))
    print(result.to_markdown())
    if args.out is not None:
        out_dir = args.out
    elif Path(args.model).is_dir():
        out_dir = Path(args.model)
    elif Path(args.model).is_file():
        out_dir = Path(args.model).parent
    else:
        out_dir = Path("runs") / f"eval_{file_stem(label)}"
    for kind, path in result.write(out_dir, stem=free_stem(out_dir, "eval")).items():
        print(f"{kind}: {path}")
    return 0
