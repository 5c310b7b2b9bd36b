"""The options of ``mapf_v0``, in typed groups: episodes (the map and its episodes), team, physics,
observation, reward and guidance.

Each group is a frozen dataclass that checks its own values (errors name the bad value and what is
allowed) and holds them normalised (``action_delay`` as ``(lo, hi)``, ``obs_extras`` in layout
order, ...). ``mapf_v0`` takes the groups (``physics=PhysicsOptions(max_speed=0.4)``) or the flat
keyword arguments of :data:`FLAT_ARGUMENTS` (``max_speed=0.4``), which map into them; not both for one
group. The choice lists live in their rooms and are imported here: :data:`~sb3_mapf.envs.guides.GUIDES`,
:data:`~sb3_mapf.envs.guides.SHIELDS`, :data:`~sb3_mapf.envs.layout.OBS_EXTRAS`,
:data:`~sb3_mapf.envs.physics.PHYSICS`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from sb3_mapf.defaults import GAMMA
from sb3_mapf.envs.dynamics import check_action_delay, check_max_accel, check_obs_noise
from sb3_mapf.envs.guides import GUIDES, SHIELDS
from sb3_mapf.envs.layout import check_extras
from sb3_mapf.envs.maps import GridMap
from sb3_mapf.envs.physics import PHYSICS
from sb3_mapf.envs.rewards import RewardWeights
from sb3_mapf.envs.scenario import Scenario

__all__ = [
    "ARRIVALS",
    "AUTO_MIN_STEPS",
    "AUTO_STEPS_PER_PATH",
    "FLAT_ARGUMENTS",
    "EnvOptions",
    "GuidanceOptions",
    "ObservationOptions",
    "PhysicsOptions",
    "RewardOptions",
    "EpisodeOptions",
    "TeamOptions",
    "auto_max_steps",
    "check_range",
]

Scenarios = Mapping[str, Sequence] | str | os.PathLike | Scenario
#: ``max_steps="auto"``: the step limit is ``max(AUTO_MIN_STEPS, ceil(AUTO_STEPS_PER_PATH * L / max_speed))``
#: for the longest start-target shortest path ``L`` (cells) of the episode. ``L / max_speed`` steps is
#: the straight run at full speed; 2.5 times that leaves room to wait and detour. The floor is the
#: paper's 200 steps, and on the built-in maps (longest shortest path 37.8 cells, env5) with the
#: default ``max_speed=0.5`` the limit is exactly 200 for every episode.
AUTO_MIN_STEPS = 200
AUTO_STEPS_PER_PATH = 2.5


def auto_max_steps(path_lengths: Sequence[float] | np.ndarray, max_speed: float) -> int:
    """The ``max_steps="auto"`` limit of an episode whose shortest paths are ``path_lengths`` cells."""
    longest = float(np.max(path_lengths)) if len(path_lengths) else 0.0
    return max(AUTO_MIN_STEPS, math.ceil(AUTO_STEPS_PER_PATH * longest / max_speed))


def _set(obj: object, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)  # normalise a frozen dataclass's field in __post_init__


def check_range(value: Any) -> tuple[float, float] | None:
    """``start_target_range``: ``None``, or ``(lo, hi)`` path lengths in cells with ``0 <= lo <= hi``."""
    if value is None:
        return None
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(
            f"start_target_range must be None or a pair (lo, hi) of path lengths in cells, got {value!r}"
        ) from None
    if not (lo >= 0 and hi >= lo) or math.isnan(lo) or math.isnan(hi):
        raise ValueError(f"start_target_range must satisfy 0 <= lo <= hi, got {value!r}")
    return lo, hi


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float, np.floating, np.integer))


#: Values of ``mapf_v0``'s ``arrival`` argument: when a robot's own episode ends.
#:
#: * ``"team"``: with the team's, when every robot is on its target at once (or at the step limit);
#:   Eq. 19 is paid every step, on target too, plus the terminal completion
#:   (:mod:`sb3_mapf.envs.rewards`). The field's benchmark and the shipped models use it.
#: * ``"parked"`` and ``"acting"``: the paper's termination (§3, "the agent will not calculate the
#:   reward value after reaching the termination state"). At the step a robot first comes within
#:   ``goal_tolerance`` of its target it is done for learning: that step's Eq. 19 reward is its last
#:   (``infos[agent]["agent_done"]`` is true at that step only, and the replay buffer stores ``d = 1``
#:   for it); every later reward and reward term is 0 and no terminal completion is paid. It stays in
#:   the world. ``"parked"`` executes ``stop`` for it from then on (an obstacle that other robots'
#:   contacts may still push); ``"acting"`` keeps executing its own actions, so it can step aside.
#:   The team's episode ends when every robot has arrived once (or at the step limit).
ARRIVALS: tuple[str, ...] = ("team", "parked", "acting")


@dataclass(frozen=True)
class EpisodeOptions:
    """The map and the episodes on it.

    :param map_name: built-in map name (``env1`` ... ``env5``, ``unknown``), a shipped MovingAI map
        (``random-32-32-10``, ...), a generated map name (``room-32-32-4-s0``, see
        :func:`~sb3_mapf.envs.maps.get_map`), a path to a MovingAI ``.map`` file, or a
        :class:`~sb3_mapf.envs.maps.GridMap`
    :param max_steps: steps before truncation: an integer >= 1, or ``"auto"`` (``None`` means the same)
        for a limit that follows each episode (:func:`auto_max_steps`)
    :param start_target_range: ``(lo, hi)`` shortest-path length in cells between each agent's
        start and target for random episodes, ``None`` for any
    :param scenario: fixed episode: ``{"starts": [(col, row), ...], "targets": [(col, row), ...]}`` in
        the env's frame (row 0 at the bottom), or a MovingAI ``.scen`` file (a path, a shipped name,
        or a :class:`~sb3_mapf.envs.scenario.Scenario`) whose agents ``scenario_offset`` ...
        ``scenario_offset + n_agents - 1`` are used; ``None`` for random episodes
    :param scenario_offset: first agent line used of a scenario file (checked with the map)
    :param arrival: when a robot's own episode ends, one of :data:`ARRIVALS` (the docstring there)
    """

    map_name: str | os.PathLike | GridMap = "env1"
    max_steps: int | str | None = "auto"
    start_target_range: tuple[float, float] | None = None
    scenario: Scenarios | None = None
    scenario_offset: int = 0
    arrival: str = "team"

    def __post_init__(self) -> None:
        steps = "auto" if self.max_steps is None else self.max_steps
        if steps != "auto" and (
            isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1
        ):
            raise ValueError(f"max_steps must be an integer >= 1, 'auto' or None, got {steps!r}")
        _set(self, "max_steps", steps if steps == "auto" else int(steps))
        _set(self, "start_target_range", check_range(self.start_target_range))
        if self.arrival not in ARRIVALS:
            raise ValueError(f"arrival must be one of {list(ARRIVALS)}, got {self.arrival!r}")


@dataclass(frozen=True)
class TeamOptions:
    """The team.

    :param n_agents: number of agents (>= 1)
    """

    n_agents: int = 3

    def __post_init__(self) -> None:
        n = self.n_agents
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
            raise TypeError(f"n_agents must be an integer >= 1, got {n!r}")
        if n < 1:
            raise ValueError(f"n_agents must be >= 1, got {n}")
        _set(self, "n_agents", int(n))


@dataclass(frozen=True)
class PhysicsOptions:
    """The world's physics and units.

    :param model: the physics, one of :data:`~sb3_mapf.envs.physics.PHYSICS` (``"rigid"``: walls per
        axis, overlapping moves undone)
    :param max_speed: cells per step, in (0, 1)
    :param agent_radius: disc radius, cells, in (0, 0.5)
    :param goal_tolerance: on target = centre within this many cells of the target centre, in (0, 0.5]
    :param dt: simulated seconds per step (only scales reported times)
    :param cell_size: metres per cell (reward units and reporting)
    :param max_accel: robot dynamics (:mod:`sb3_mapf.envs.dynamics`): acceleration limit per axis,
        cells/step^2; ``None`` or ``inf``: none (the kinematic world)
    :param action_delay: actuation delay, steps: an integer >= 0, or ``(lo, hi)`` to draw each
        agent's delay per episode from ``lo ... hi``
    :param obs_noise: std (cells) of Gaussian noise on the positions the observations and the guide see
    """

    model: str = "rigid"
    max_speed: float = 0.5
    agent_radius: float = 0.3
    goal_tolerance: float = 0.3
    dt: float = 0.01
    cell_size: float = 0.1
    max_accel: float | None = None
    action_delay: int | tuple[int, int] = 0
    obs_noise: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.model, str) or self.model not in PHYSICS:
            raise ValueError(f"physics model must be one of {list(PHYSICS)}, got {self.model!r}")
        for name, lo, hi, hi_ok in (
            ("max_speed", 0.0, 1.0, False),
            ("agent_radius", 0.0, 0.5, False),
            ("goal_tolerance", 0.0, 0.5, True),
        ):
            value = getattr(self, name)
            if not _is_real(value) or not (lo < value < hi or (hi_ok and value == hi)):
                raise ValueError(f"{name} must be in (0, {hi}{']' if hi_ok else ')'} cells, got {value!r}")
            _set(self, name, float(value))
        for name in ("dt", "cell_size"):
            value = getattr(self, name)
            if not _is_real(value) or not (0 < value < math.inf):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
            _set(self, name, float(value))
        _set(self, "max_accel", check_max_accel(self.max_accel))
        _set(self, "action_delay", check_action_delay(self.action_delay))
        _set(self, "obs_noise", check_obs_noise(self.obs_noise))


@dataclass(frozen=True)
class ObservationOptions:
    """What an observation holds besides the paper's 279 values.

    :param extras: optional 9x9 channels appended after them, names from
        :data:`~sb3_mapf.envs.layout.OBS_EXTRAS` (:mod:`sb3_mapf.envs.observation.extras`); ``()``:
        the paper's observation
    """

    extras: Sequence[str] = ()

    def __post_init__(self) -> None:
        _set(self, "extras", check_extras(self.extras))


@dataclass(frozen=True)
class RewardOptions:
    """The reward (:mod:`sb3_mapf.envs.rewards`).

    :param weights: the Eq. 19 weights (``None``: the paper's)
    :param success_discount: discount gamma of the learner, in [0, 1): when all agents reach their
        targets each also gets ``r * gamma / (1 - gamma)``; ``None``: plain Eq. 19
    """

    weights: RewardWeights | None = None
    success_discount: float | None = GAMMA

    def __post_init__(self) -> None:
        weights = RewardWeights() if self.weights is None else self.weights
        if not isinstance(weights, RewardWeights):
            raise TypeError(f"reward_weights must be a RewardWeights, got {type(weights).__name__}")
        _set(self, "weights", weights)
        gamma = self.success_discount
        if gamma is not None and (isinstance(gamma, bool) or not _is_real(gamma) or not 0.0 <= gamma < 1.0):
            raise ValueError(f"success_discount must be None or a number in [0, 1), got {gamma!r}")
        _set(self, "success_discount", None if gamma is None else float(gamma))


@dataclass(frozen=True)
class GuidanceOptions:
    """What guides the agents (:mod:`sb3_mapf.envs.guides`).

    :param guide: what the observation's expert one-hot and the reward's expert-direction term refer
        to, one of :data:`~sb3_mapf.envs.guides.GUIDES`
    :param shield: ``None``, or one of :data:`~sb3_mapf.envs.guides.SHIELDS`: the env executes the given
        actions made safe by it
    """

    guide: str = "astar"
    shield: str | None = None

    def __post_init__(self) -> None:
        if self.guide not in GUIDES:
            raise ValueError(f"guide must be one of {list(GUIDES)}, got {self.guide!r}")
        if self.shield is not None and self.shield not in SHIELDS:
            raise ValueError(f"shield must be None or one of {list(SHIELDS)}, got {self.shield!r}")


#: Flat keyword argument of ``mapf_v0`` -> (its group, the group's field).
FLAT_ARGUMENTS: dict[str, tuple[str, str]] = {
    "map_name": ("episodes", "map_name"),
    "max_steps": ("episodes", "max_steps"),
    "start_target_range": ("episodes", "start_target_range"),
    "scenario": ("episodes", "scenario"),
    "scenario_offset": ("episodes", "scenario_offset"),
    "arrival": ("episodes", "arrival"),
    "n_agents": ("team", "n_agents"),
    "max_speed": ("physics", "max_speed"),
    "agent_radius": ("physics", "agent_radius"),
    "goal_tolerance": ("physics", "goal_tolerance"),
    "dt": ("physics", "dt"),
    "cell_size": ("physics", "cell_size"),
    "max_accel": ("physics", "max_accel"),
    "action_delay": ("physics", "action_delay"),
    "obs_noise": ("physics", "obs_noise"),
    "obs_extras": ("observation", "extras"),
    "reward_weights": ("reward", "weights"),
    "success_discount": ("reward", "success_discount"),
    "guide": ("guidance", "guide"),
    "shield": ("guidance", "shield"),
}


@dataclass(frozen=True)
class EnvOptions:
    """All of ``mapf_v0``'s options, one group each."""

    episodes: EpisodeOptions = field(default_factory=EpisodeOptions)
    team: TeamOptions = field(default_factory=TeamOptions)
    physics: PhysicsOptions = field(default_factory=PhysicsOptions)
    observation: ObservationOptions = field(default_factory=ObservationOptions)
    reward: RewardOptions = field(default_factory=RewardOptions)
    guidance: GuidanceOptions = field(default_factory=GuidanceOptions)

    @classmethod
    def build(cls, groups: Mapping[str, Any], flat: Mapping[str, Any]) -> EnvOptions:
        """The options from groups given (``None``: defaults) and flat keyword arguments.

        :param groups: group name -> the group or ``None``
        :param flat: flat keyword arguments (:data:`FLAT_ARGUMENTS`)
        :raises TypeError: for an unknown argument, a group of the wrong type, or a group given both
            whole and by its flat arguments
        """
        unknown = sorted(set(flat) - set(FLAT_ARGUMENTS))
        if unknown:
            hint = (
                " (the centralized teacher is a wrapper: pass teacher= to make_vec_env or make_env)"
                if "teacher" in unknown
                else ""
            )
            raise TypeError(
                f"mapf_v0 got unknown arguments {unknown}{hint}; arguments: the groups "
                f"{[f.name for f in fields(cls)]} or {list(FLAT_ARGUMENTS)}"
            )
        built = {}
        for f in fields(cls):
            group_cls = f.default_factory  # type: ignore[misc]
            given = groups.get(f.name)
            mine = {
                field_name: flat[k]
                for k, (g, field_name) in FLAT_ARGUMENTS.items()
                if g == f.name and k in flat
            }
            if given is None:
                built[f.name] = group_cls(**mine)
                continue
            if not isinstance(given, group_cls):
                raise TypeError(f"{f.name} must be a {group_cls.__name__}, got {type(given).__name__}")
            if mine:
                flat_names = [k for k, (g, _) in FLAT_ARGUMENTS.items() if g == f.name and k in flat]
                raise TypeError(
                    f"pass {flat_names} inside {f.name}={group_cls.__name__}(...) or as keywords, not both"
                )
            built[f.name] = given
        return cls(**built)
