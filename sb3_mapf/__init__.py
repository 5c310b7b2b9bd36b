"""sb3-mapf: multi-agent path finding with MADDPG/MATD3 on Stable-Baselines3.

Data flows one way: map -> world -> observation/reward -> ParallelEnv -> SuperSuit
-> vec env -> algorithm -> saved model -> predict.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("sb3-mapf")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
