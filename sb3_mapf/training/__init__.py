"""Training pipeline: train from a config, the curriculum, evaluation tables, baselines, pictures."""

from sb3_mapf.training.curriculum import CurriculumCallback, CurriculumSchedule
from sb3_mapf.training.evaluation import as_policy, evaluate, run_episode
from sb3_mapf.training.metrics import EpisodeRecord, MapMetrics, compute_map_metrics
from sb3_mapf.training.tables import EvalResult
from sb3_mapf.training.train import build_model, make_training_env, run_experiment, train

__all__ = [
    "CurriculumCallback",
    "CurriculumSchedule",
    "EpisodeRecord",
    "EvalResult",
    "MapMetrics",
    "as_policy",
    "build_model",
    "compute_map_metrics",
    "evaluate",
    "make_training_env",
    "run_episode",
    "run_experiment",
    "train",
]
