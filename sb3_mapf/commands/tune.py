"""``sb3-mapf tune``: Optuna study of the reward weights (embedded storage, or PostgreSQL to share).

Runs ``--trials`` trials (split over ``--workers`` processes) of the study ``--study``,
creating it or resuming it, then writes the tuned config, the trials CSV and the plots.
``--trials 0`` only rewrites the outputs of an existing study. See tune/README.md.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections import Counter
from dataclasses import replace
from pathlib import Path

from sb3_mapf.commands._common import add_config_arguments, fail
from sb3_mapf.config import ConfigError

NAME = "tune"
HELP = "Tune the reward weights with Optuna (embedded journal storage; --storage postgresql://... to share)."
DEFAULT_SPACE = Path("tune") / "reward_weights.yaml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_arguments(parser, required=True)
    parser.add_argument("--study", required=True, help="study name (running the same name again resumes it)")
    parser.add_argument("--trials", type=int, default=20, help="trials this command runs (default 20)")
    parser.add_argument(
        "--space", type=Path, default=DEFAULT_SPACE, help=f"search-space YAML (default {DEFAULT_SPACE})"
    )
    parser.add_argument(
        "--storage",
        default=None,
        help="journal file path or database URL, e.g. postgresql://user:pw@host:5432/db "
        "(default: embedded journal <studies-dir>/<study>/journal.log)",
    )
    parser.add_argument(
        "--workers", type=int, default=1, help="worker processes sharing the study (default 1)"
    )
    parser.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    parser.add_argument(
        "--mode",
        choices=("single", "multi"),
        default="single",
        help="single: maximise success - 1e-3 collision - 1e-6 time; multi: Pareto front of success and time",
    )
    parser.add_argument("--pruner", choices=("median", "halving", "none"), default="median")
    parser.add_argument(
        "--evaluations",
        type=int,
        default=3,
        help="intermediate evaluations per trial for pruning (default 3)",
    )
    parser.add_argument("--eval-episodes", type=int, default=None, help="final evaluation episodes per map")
    parser.add_argument("--eval-seed", type=int, default=None, help="evaluation seed (default: eval.seed)")
    parser.add_argument(
        "--startup-trials", type=int, default=10, help="random trials before TPE (default 10)"
    )
    parser.add_argument(
        "--torch-threads", type=int, default=1, help="torch threads per worker (default 1: small nets)"
    )
    parser.add_argument(
        "--studies-dir", type=Path, default=Path("runs") / "tune", help="studies' folders (default runs/tune)"
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="tuned config path (default configs/tuned/<study>.yaml)"
    )


def _check(args: argparse.Namespace) -> str | None:
    if args.torch_threads < 1:
        return f"--torch-threads must be >= 1, got {args.torch_threads}"
    for name in ("trials", "evaluations", "startup_trials"):
        if getattr(args, name) < 0:
            return f"--{name.replace('_', '-')} must be >= 0, got {getattr(args, name)}"
    if args.workers < 1:
        return f"--workers must be >= 1, got {args.workers}"
    if args.eval_episodes is not None and args.eval_episodes < 1:
        return f"--eval-episodes must be >= 1, got {args.eval_episodes}"
    return None


def run(args: argparse.Namespace) -> int:
    from sb3_mapf.config import load_config
    from sb3_mapf.tuning import SearchSpaceError, StorageError, StudySettings, TuningError, load_search_space
    from sb3_mapf.tuning.identity import (
        check_base_config,
        config_digest,
        snapshot_base_config,
        study_identity,
    )
    from sb3_mapf.tuning.objective import TrainingObjective
    from sb3_mapf.tuning.outputs import format_pareto_front, write_plots, write_trials_csv, write_tuned_config
    from sb3_mapf.tuning.study import run_study, study_folder

    problem = _check(args)
    if problem:
        return fail(problem)
    try:
        space = load_search_space(args.space)
        base_text = check_base_config(args.config, args.overrides, space, load=load_config)
        digest = config_digest(base_text, args.overrides)
        settings = StudySettings(
            study_name=args.study,
            n_trials=args.trials,
            storage=args.storage,
            studies_dir=str(args.studies_dir),
            workers=args.workers,
            seed=args.seed,
            mode=args.mode,
            pruner=args.pruner,
            startup_trials=args.startup_trials,
            enqueue=(space.default_trial(),) if space.enqueue_defaults else (),
            user_attrs={
                "command": shlex.join(["sb3-mapf", *sys.argv[1:]]) if sys.argv[1:] else "sb3-mapf tune",
                "base_config": str(args.config),
                "overrides": list(args.overrides),
            },
        )
        folder = study_folder(settings)
        snapshot = snapshot_base_config(folder, base_text, digest)
        objective = TrainingObjective(
            base_config=str(snapshot),
            space=space,
            overrides=tuple(args.overrides),
            trials_dir=str(folder / "trials"),
            mode=args.mode,
            evaluations=args.evaluations,
            eval_episodes=args.eval_episodes,
            eval_seed=args.eval_seed,
            torch_threads=args.torch_threads,
        )
        identity = study_identity(digest, space, objective.evaluation_settings())
        study = run_study(replace(settings, must_match=identity), objective)
    except (ConfigError, SearchSpaceError, StorageError, TuningError, ValueError) as error:
        return fail(str(error))

    states = Counter(t.state.name for t in study.trials)
    counts = ", ".join(f"{k} {v}" for k, v in states.items())
    print(f"study {study.study_name!r}: {len(study.trials)} trials ({counts})")
    print(f"trials: {write_trials_csv(study, folder / 'trials.csv')}")
    for name, where in write_plots(study, folder).items():
        print(f"{name}: {where}")
    if not states.get("COMPLETE"):
        return fail("no completed trial yet, so no tuned config was written")
    if args.mode == "multi":
        print("Pareto front (success up, time down):")
        print(format_pareto_front(study))
    out = args.out or Path("configs") / "tuned" / f"{args.study}.yaml"
    try:
        path = write_tuned_config(study, space, snapshot, out, validate=load_config, source=args.config)
    except ConfigError as error:
        return fail(f"the tuned config does not validate: {error}")
    from sb3_mapf.tuning.outputs import best_trial

    best = best_trial(study)
    params = ", ".join(f"{k}={v:.4g}" for k, v in sorted(best.params.items()))
    print(f"best trial {best.number}: value(s) {', '.join(f'{v:.6g}' for v in best.values)}; {params}")
    print(f"tuned config: {path}  (sb3-mapf train --config {path})")
    return 0
