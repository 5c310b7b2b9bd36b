"""The MAPF particle world (PettingZoo ParallelEnv ``mapf_v0``) and its parts."""

from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.actions import ACTION_DIRECTIONS, ACTION_NAMES, ACTION_OFFSETS, N_ACTIONS
from sb3_mapf.envs.expert import distance_field, target_field
from sb3_mapf.envs.mapf_v0 import MAPFParallelEnv
from sb3_mapf.envs.maps import (
    BUILTIN_MAPS,
    GridMap,
    MapFormatError,
    get_map,
    load_map,
    parse_map,
    random_map,
    save_map,
)
from sb3_mapf.envs.observation import OBS_LAYOUT, OBS_SIZE, ObsLayout
from sb3_mapf.envs.rendering import Trajectory, save_trajectory_png
from sb3_mapf.envs.rewards import REWARD_TERMS, RewardWeights

__all__ = [
    "ACTION_DIRECTIONS",
    "ACTION_NAMES",
    "ACTION_OFFSETS",
    "BUILTIN_MAPS",
    "N_ACTIONS",
    "OBS_LAYOUT",
    "OBS_SIZE",
    "REWARD_TERMS",
    "GridMap",
    "MAPFParallelEnv",
    "MapFormatError",
    "ObsLayout",
    "RewardWeights",
    "Trajectory",
    "distance_field",
    "get_map",
    "load_map",
    "mapf_v0",
    "parse_map",
    "random_map",
    "save_map",
    "save_trajectory_png",
    "target_field",
]
