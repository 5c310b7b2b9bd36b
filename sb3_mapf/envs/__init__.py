"""The MAPF particle world (PettingZoo ParallelEnv ``mapf_v0``) and its parts."""

from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.actions import ACTION_DIRECTIONS, ACTION_NAMES, ACTION_OFFSETS, N_ACTIONS
from sb3_mapf.envs.expert import distance_field, target_field
from sb3_mapf.envs.mapf_v0 import MAPFParallelEnv
from sb3_mapf.envs.maps import (
    BUILTIN_MAPS,
    MAP_FAMILIES,
    MOVINGAI_MAPS,
    GridMap,
    MapFormatError,
    generated_map,
    get_map,
    load_map,
    maze_map,
    parse_map,
    random_map,
    room_map,
    save_map,
    warehouse_map,
)
from sb3_mapf.envs.observation import OBS_LAYOUT, OBS_SIZE, ObsLayout
from sb3_mapf.envs.options import (
    EnvOptions,
    EpisodeOptions,
    GuidanceOptions,
    ObservationOptions,
    PhysicsOptions,
    RewardOptions,
    TeamOptions,
)
from sb3_mapf.envs.physics.mpe import MPEWorld
from sb3_mapf.envs.rendering import Trajectory, save_trajectory_png
from sb3_mapf.envs.rewards import REWARD_TERMS, EpisodeCounters, RewardWeights
from sb3_mapf.envs.scenario import (
    SHIPPED_SCENARIOS,
    Scenario,
    ScenarioError,
    generate_scenario,
    load_scenario,
    parse_scenario,
    save_scenario,
)
from sb3_mapf.envs.world import World

#: The classes whose instances an env's saved state (a checkpoint's ``state.npz``) may rebuild, by
#: their names in the file (:mod:`sb3_mapf.plain_data`): an explicit table, matched by identity, so a
#: crafted file can name no other class. A class that moves keeps its name here.
STATE_CLASSES: dict[str, type] = {
    "sb3_mapf.envs.world:World": World,
    "sb3_mapf.envs.physics.mpe:MPEWorld": MPEWorld,
    "sb3_mapf.envs.maps:GridMap": GridMap,
    "sb3_mapf.envs.rewards:RewardWeights": RewardWeights,
    "sb3_mapf.envs.rewards:EpisodeCounters": EpisodeCounters,
    "sb3_mapf.envs.layout:ObsLayout": ObsLayout,
    "sb3_mapf.envs.options:EnvOptions": EnvOptions,
    "sb3_mapf.envs.options:EpisodeOptions": EpisodeOptions,
    "sb3_mapf.envs.options:TeamOptions": TeamOptions,
    "sb3_mapf.envs.options:PhysicsOptions": PhysicsOptions,
    "sb3_mapf.envs.options:ObservationOptions": ObservationOptions,
    "sb3_mapf.envs.options:RewardOptions": RewardOptions,
    "sb3_mapf.envs.options:GuidanceOptions": GuidanceOptions,
}

__all__ = [
    "ACTION_DIRECTIONS",
    "ACTION_NAMES",
    "ACTION_OFFSETS",
    "BUILTIN_MAPS",
    "MAP_FAMILIES",
    "MOVINGAI_MAPS",
    "N_ACTIONS",
    "OBS_LAYOUT",
    "OBS_SIZE",
    "REWARD_TERMS",
    "SHIPPED_SCENARIOS",
    "STATE_CLASSES",
    "GridMap",
    "MAPFParallelEnv",
    "MapFormatError",
    "ObsLayout",
    "RewardWeights",
    "Scenario",
    "ScenarioError",
    "Trajectory",
    "distance_field",
    "generate_scenario",
    "generated_map",
    "get_map",
    "load_map",
    "load_scenario",
    "mapf_v0",
    "maze_map",
    "parse_map",
    "parse_scenario",
    "random_map",
    "room_map",
    "save_map",
    "save_scenario",
    "save_trajectory_png",
    "target_field",
    "warehouse_map",
]
