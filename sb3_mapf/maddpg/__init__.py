"""MADDPG and MATD3 with a shared local actor and a central critic."""

from sb3_mapf.maddpg.action_schemes import (
    ACTION_SCHEMES,
    ActionScheme,
    BoxActions,
    GaussianArgmax,
    GumbelSoftmax,
)
from sb3_mapf.maddpg.buffers import JointReplayBuffer, JointReplaySamples, ObsSegment
from sb3_mapf.maddpg.maddpg import MADDPG
from sb3_mapf.maddpg.matd3 import MATD3
from sb3_mapf.maddpg.policies import (
    CentralCritic,
    IndependentCritic,
    IndependentPolicy,
    MATD3Policy,
    MlpPolicy,
    SharedActor,
)
from sb3_mapf.maddpg.predict import predict_actions, predict_scores

__all__ = [
    "ACTION_SCHEMES",
    "MADDPG",
    "MATD3",
    "ActionScheme",
    "BoxActions",
    "CentralCritic",
    "GaussianArgmax",
    "GumbelSoftmax",
    "IndependentCritic",
    "IndependentPolicy",
    "JointReplayBuffer",
    "JointReplaySamples",
    "MATD3Policy",
    "MlpPolicy",
    "ObsSegment",
    "SharedActor",
    "predict_actions",
    "predict_scores",
]
