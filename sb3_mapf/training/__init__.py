"""Training: train from a config, the curriculum, crash-safe checkpoints, checked model loading."""

from sb3_mapf.training.curriculum import CurriculumCallback, CurriculumSchedule
from sb3_mapf.training.train import build_model, make_training_env, run_experiment, train

__all__ = [
    "CurriculumCallback",
    "CurriculumSchedule",
    "build_model",
    "make_training_env",
    "run_experiment",
    "train",
]
