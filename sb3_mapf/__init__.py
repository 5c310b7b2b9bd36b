"""sb3-mapf: multi-agent path finding with MADDPG/MATD3 on Stable-Baselines3.

Data flows one way: map -> world -> observation/reward -> ParallelEnv -> SuperSuit
-> vec env -> algorithm -> saved model -> predict.

The public names below are imported lazily (module ``__getattr__``), so ``import sb3_mapf`` and
``sb3-mapf --help`` do not pay for torch / Stable-Baselines3.
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("sb3-mapf")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

# public name -> module that defines it
_LAZY = {
    "MADDPG": "sb3_mapf.maddpg",
    "MATD3": "sb3_mapf.maddpg",
    "load": "sb3_mapf.models.loading",
    "predict_actions": "sb3_mapf.maddpg",
    "make_env": "sb3_mapf.vec_env",
    "make_vec_env": "sb3_mapf.vec_env",
    "RewardWeights": "sb3_mapf.envs",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value  # cache: later lookups skip __getattr__
        return value
    raise AttributeError(f"module 'sb3_mapf' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
