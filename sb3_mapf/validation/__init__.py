"""Validation of any policy on robots simulated by an independent physics engine (MuJoCo).

``sb3-mapf validate`` (:mod:`sb3_mapf.commands.validate`) runs a method on the same fixed-seed
episodes in the training world and on MuJoCo robots and tabulates both; docs/VALIDATION.md has the
figures. MuJoCo is an optional dependency (``pip install 'sb3-mapf[mujoco]'``), imported only when a
MuJoCo env is built.
"""

from sb3_mapf.validation.mujoco_world import MujocoDynamics
from sb3_mapf.validation.validate import ENGINES, comparison_markdown, evaluate_engine, save_episode_png

__all__ = ["ENGINES", "MujocoDynamics", "comparison_markdown", "evaluate_engine", "save_episode_png"]
