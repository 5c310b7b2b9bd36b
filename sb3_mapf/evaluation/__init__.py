"""Evaluation: fixed-seed episodes for every method, the paper's metrics, tables and pictures."""

from sb3_mapf.evaluation.evaluation import as_policy, evaluate, make_eval_env, run_episode
from sb3_mapf.evaluation.metrics import EpisodeRecord, MapMetrics, compute_map_metrics
from sb3_mapf.evaluation.tables import EvalResult

__all__ = [
    "EpisodeRecord",
    "EvalResult",
    "MapMetrics",
    "as_policy",
    "compute_map_metrics",
    "evaluate",
    "make_eval_env",
    "run_episode",
]
