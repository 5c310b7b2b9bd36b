"""Training: train from a config, the curriculum, crash-safe checkpoints, checked model loading."""

# Registers MATD3's "IndependentPolicy" alias where that class lives (the benchmark's ddpg / td3).
from sb3_mapf.training import baselines as _independent  # noqa: F401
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
