"""The comparison: every method with the same budget, seeds and evaluation episodes; the scripted policies."""

from sb3_mapf.benchmark.runner import BenchmarkReport, method_config, run_benchmark, train_method
from sb3_mapf.benchmark.scripted import ExpertPolicy, RandomPolicy

__all__ = [
    "BenchmarkReport",
    "ExpertPolicy",
    "RandomPolicy",
    "method_config",
    "run_benchmark",
    "train_method",
]
