"""Reusable Optuna pieces for tuning the reward weights (and a few hyperparameters).

``sb3-mapf tune`` (:mod:`sb3_mapf.commands.tune`) wires them together; each piece also
works on its own:

- :mod:`~sb3_mapf.tuning.search_space`: search-space YAML files, validated up front
- :mod:`~sb3_mapf.tuning.storage`: embedded journal file or PostgreSQL with heartbeats
- :mod:`~sb3_mapf.tuning.scoring`: weight-independent trial scores (single / multi-objective)
- :mod:`~sb3_mapf.tuning.pruning`: the SB3 callback that reports to the pruner
- :mod:`~sb3_mapf.tuning.identity`: what a resumed study must share (config, space, evaluation)
- :mod:`~sb3_mapf.tuning.study`: create/resume a study, run it in worker processes
- :mod:`~sb3_mapf.tuning.objective`: train with a trial's values and evaluate
- :mod:`~sb3_mapf.tuning.outputs`: tuned config, trials CSV, plots, Pareto front
"""

from sb3_mapf.tuning.outputs import best_trial, write_plots, write_trials_csv, write_tuned_config
from sb3_mapf.tuning.scoring import TaskMetrics, objective_values, scalar_score
from sb3_mapf.tuning.search_space import (
    PAPER_REWARD_WEIGHTS,
    ParamSpec,
    SearchSpace,
    SearchSpaceError,
    load_search_space,
    parse_search_space,
)
from sb3_mapf.tuning.storage import StorageError, resolve_storage
from sb3_mapf.tuning.study import StudySettings, TuningError, open_study, run_study, run_worker

__all__ = [
    "PAPER_REWARD_WEIGHTS",
    "ParamSpec",
    "SearchSpace",
    "SearchSpaceError",
    "StorageError",
    "StudySettings",
    "TaskMetrics",
    "TuningError",
    "best_trial",
    "load_search_space",
    "objective_values",
    "open_study",
    "parse_search_space",
    "resolve_storage",
    "run_study",
    "run_worker",
    "scalar_score",
    "write_plots",
    "write_trials_csv",
    "write_tuned_config",
]
