"""``mapf_v0``: the multi-agent path-finding particle world as a PettingZoo ParallelEnv.

``parallel_env(**kwargs)`` is the environment; ``raw_env``/``env`` are its AEC forms
(PettingZoo's converter, ``env`` with the order-enforcing wrapper). See the README's
Environment section for the observation table, reward units and maps.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec, parallel_to_aec_wrapper

from sb3_mapf.envs.action_input import parse_actions, parse_scored_actions
from sb3_mapf.envs.actions import N_ACTIONS
from sb3_mapf.envs.guides import GUIDES, SHIELDS, guide_actions, shield_actions, shield_state
from sb3_mapf.envs.layout import OBS_LAYOUT, PERSONAL_SIZE, obs_layout, observation_bounds
from sb3_mapf.envs.maps import GridMap, get_map
from sb3_mapf.envs.observation import build_observations
from sb3_mapf.envs.observation.extras import extend_observations
from sb3_mapf.envs.options import (
    AUTO_MIN_STEPS,
    AUTO_STEPS_PER_PATH,
    EnvOptions,
    EpisodeOptions,
    GuidanceOptions,
    ObservationOptions,
    PhysicsOptions,
    RewardOptions,
    Scenarios,
    TeamOptions,
    auto_max_steps,
    check_range,
)
from sb3_mapf.envs.physics import world_class
from sb3_mapf.envs.placement import check_capacity, place_random
from sb3_mapf.envs.rendering import HumanViewer, Trajectory, render_rgb, save_trajectory_png
from sb3_mapf.envs.rewards import (
    REWARD_TERMS,
    EpisodeCounters,
    RewardWeights,
    StepFacts,
    account,
    settle,
)
from sb3_mapf.envs.scenario import resolve_scenario

#: Reset options understood by ``reset(options=...)``.
RESET_OPTIONS = ("map_name", "start_target_range", "scenario", "scenario_offset")


class MAPFParallelEnv(ParallelEnv):
    """Discs that must each reach their own target on an occupancy grid.

    The options come in typed groups (:mod:`sb3_mapf.envs.options`, each checks its own values), or as
    the flat keyword arguments that map into them (:data:`~sb3_mapf.envs.options.FLAT_ARGUMENTS`:
    ``n_agents``, ``map_name``, ``max_speed``, ... as documented on each group); not both for one group.
    Every argument is keyword-only. The env knows nothing of planners: the centralized teacher of
    training is a wrapper (``make_vec_env(..., teacher=...)``).

    :param episodes: the map and its episodes (:class:`~sb3_mapf.envs.options.EpisodeOptions`: ``map_name``,
        ``max_steps``, ``start_target_range``, ``scenario``, ``scenario_offset``, ``arrival``); the attribute
        ``max_steps`` is the current episode's limit (set by ``reset``, see :func:`auto_max_steps`)
    :param team: :class:`~sb3_mapf.envs.options.TeamOptions` (``n_agents``)
    :param physics: :class:`~sb3_mapf.envs.options.PhysicsOptions` (``max_speed``, ``agent_radius``,
        ``goal_tolerance``, ``dt``, ``cell_size``, ``max_accel``, ``action_delay``, ``obs_noise``; its
        ``model`` picks the World of :data:`~sb3_mapf.envs.physics.PHYSICS`)
    :param observation: :class:`~sb3_mapf.envs.options.ObservationOptions` (``obs_extras``);
        ``env.obs_layout`` names the slices
    :param reward: :class:`~sb3_mapf.envs.options.RewardOptions` (``reward_weights``, ``success_discount``)
    :param guidance: :class:`~sb3_mapf.envs.options.GuidanceOptions` (``guide``: what the expert one-hot
        shows; ``shield="yield"``: the env executes the given actions made safe by the yield rule, the
        executed action of each agent is ``infos[agent]["executed_action"]`` and the reward is that of
        the executed action; ``shield="pibt"`` (:mod:`~sb3_mapf.envs.guides.pibt_shield`): the same, an
        agent's action may also be 9 per-action scores, and the infos hold the shield's messages)
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param flat: the flat keyword arguments
    """

    metadata = {
        "name": "mapf_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }
    # Robot dynamics and observation channels (set by __init__); here too for envs pickled before
    # they existed.
    obs_extras: tuple[str, ...] = ()
    shield: str | None = None
    max_accel: float | None = None
    action_delay: tuple[int, int] = (0, 0)
    obs_noise: float = 0.0
    arrival: str = "team"
    shield_state = None

    def __init__(
        self,
        *,
        episodes: EpisodeOptions | None = None,
        team: TeamOptions | None = None,
        physics: PhysicsOptions | None = None,
        observation: ObservationOptions | None = None,
        reward: RewardOptions | None = None,
        guidance: GuidanceOptions | None = None,
        render_mode: str | None = None,
        **flat: Any,
    ) -> None:
        groups = {"episodes": episodes, "team": team, "physics": physics, "observation": observation}
        options = EnvOptions.build({**groups, "reward": reward, "guidance": guidance}, flat)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        #: the options, one group each (:class:`~sb3_mapf.envs.options.EnvOptions`)
        self.options = options
        ph = options.physics
        self.success_discount = options.reward.success_discount
        self.arrival = options.episodes.arrival
        self.guide = options.guidance.guide
        self.shield = options.guidance.shield
        self.shield_state = shield_state(self.shield, ph)  # refuses a physics it cannot make safe
        self.n_agents = options.team.n_agents
        #: the argument (``"auto"`` or an int); ``max_steps`` is the current episode's limit
        self.max_steps_setting: int | str = options.episodes.max_steps
        self.max_steps = AUTO_MIN_STEPS if self.max_steps_setting == "auto" else self.max_steps_setting
        self.reward_weights = options.reward.weights
        self.dt, self.max_speed, self.cell_size = ph.dt, ph.max_speed, ph.cell_size
        self.agent_radius, self.goal_tolerance = ph.agent_radius, ph.goal_tolerance
        self.max_accel, self.action_delay, self.obs_noise = ph.max_accel, ph.action_delay, ph.obs_noise
        self.render_mode = render_mode
        self.possible_agents = [f"agent_{i}" for i in range(self.n_agents)]
        self.agents: list[str] = []
        self.obs_extras = options.observation.extras
        self.obs_layout = obs_layout(self.obs_extras)
        low, high = observation_bounds(self.obs_extras)
        self._obs_space = spaces.Box(low, high, dtype=np.float32)
        self._act_space = spaces.Discrete(N_ACTIONS)
        self._obs_spaces = {a: self._obs_space for a in self.possible_agents}
        self._act_spaces = {a: self._act_space for a in self.possible_agents}
        self._agent_index = {a: i for i, a in enumerate(self.possible_agents)}

        grid_map = get_map(options.episodes.map_name)
        self._start_target_range = options.episodes.start_target_range
        check_capacity(grid_map, self.n_agents)
        self.world = world_class(ph.model)(
            grid_map,
            self.n_agents,
            self.max_speed,
            self.agent_radius,
            self.goal_tolerance,
            max_accel=self.max_accel,
            action_delay=self.action_delay,
            obs_noise=self.obs_noise,
        )
        self._set_scenario(options.episodes.scenario, options.episodes.scenario_offset, grid_map)
        if self._scenario is None:
            # fail now, not at reset: placement finds a team whenever one exists, so one seed tells
            place_random(grid_map, self.n_agents, self._start_target_range, np.random.default_rng(0))
        self._rng = np.random.default_rng()
        self._pending: dict[str, Any] = {}
        self._viewer: HumanViewer | None = HumanViewer() if render_mode == "human" else None
        self._t = 0

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        try:
            return self._obs_spaces[agent]
        except KeyError:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}") from None

    def action_space(self, agent: str) -> spaces.Discrete:
        try:
            return self._act_spaces[agent]
        except KeyError:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}") from None

    @property
    def reward_weights(self) -> RewardWeights:
        """The Eq. 19 weights; assigning a new :class:`RewardWeights` takes effect at the next step."""
        return self._reward_weights

    @reward_weights.setter
    def reward_weights(self, value: RewardWeights | None) -> None:
        if value is None:
            value = RewardWeights()
        if not isinstance(value, RewardWeights):
            raise TypeError(f"reward_weights must be a RewardWeights, got {type(value).__name__}")
        self._reward_weights = value
        self._weights = np.array(value.as_tuple(), dtype=np.float64)
        options = self.__dict__.get("options")
        if options is not None and options.reward.weights is not value:  # the groups say what is in force
            self.options = replace(options, reward=replace(options.reward, weights=value))

    @property
    def grid_map(self) -> GridMap:
        return self.world.grid_map

    @property
    def start_target_range(self) -> tuple[float, float] | None:
        return self._start_target_range

    # ------------------------------------------------------------------ configuration
    def _set_scenario(self, scenario: Scenarios | None, offset: int, grid_map: GridMap) -> None:
        """Keep the scenario as given (to re-check on a new map) and its checked env-frame cells."""
        if scenario is None:
            if isinstance(offset, bool) or not isinstance(offset, (int, np.integer)) or offset != 0:
                raise ValueError(f"scenario_offset={offset!r} needs a scenario file (scenario=...)")
            self._scenario_spec, self._scenario_offset, self._scenario = None, 0, None
            return
        cells = resolve_scenario(scenario, grid_map, self.n_agents, offset)
        self._scenario_spec, self._scenario_offset, self._scenario = scenario, int(offset), cells

    def configure(
        self,
        map_name: str | os.PathLike | GridMap | None = None,
        start_target_range: tuple[float, float] | None = None,
    ) -> None:
        """Change the map and/or the start–target range from the next ``reset`` on.

        ``None`` leaves a setting unchanged; ``(0, math.inf)`` means any distance. The curriculum
        calls this through ``venv.env_method("configure", ...)``.
        """
        grid_map = get_map(map_name) if map_name is not None else self.world.grid_map
        rng_range = (
            check_range(start_target_range) if start_target_range is not None else self._start_target_range
        )
        check_capacity(grid_map, self.n_agents)
        if self._scenario is not None and map_name is not None:
            resolve_scenario(self._scenario_spec, grid_map, self.n_agents, self._scenario_offset)
        if self._scenario is None:
            place_random(grid_map, self.n_agents, rng_range, np.random.default_rng(0))
        if map_name is not None:
            self._pending["map"] = grid_map
        if start_target_range is not None:
            self._pending["range"] = rng_range

    # ------------------------------------------------------------------ episodes
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start an episode.

        :param seed: ``None`` (continue the env's random stream) or an integer >= 0
        :param options: any of :data:`RESET_OPTIONS`: ``map_name`` and ``start_target_range`` as in
            :meth:`configure`; ``scenario`` (``None`` for random episodes) and ``scenario_offset`` as in
            the constructor
        """
        if seed is not None:
            if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"reset seed must be None or an integer >= 0, got {seed!r}")
            self._rng = np.random.default_rng(seed)
        if options:
            unknown = sorted(set(options) - set(RESET_OPTIONS))
            if unknown:
                warnings.warn(
                    f"mapf_v0.reset ignores unknown options {unknown}; known: {list(RESET_OPTIONS)}",
                    stacklevel=2,
                )
            if "map_name" in options or "start_target_range" in options:
                self.configure(options.get("map_name"), options.get("start_target_range"))
            if "scenario" in options or "scenario_offset" in options:
                # a new scenario starts at its first agent unless told otherwise; an offset alone
                # moves along the current file
                scenario = options.get("scenario", self._scenario_spec)
                offset = options.get("scenario_offset", 0 if "scenario" in options else self._scenario_offset)
                grid_map = self._pending.get("map", self.world.grid_map)
                self._set_scenario(scenario, offset, grid_map)
        if "map" in self._pending:
            self.world.set_map(self._pending.pop("map"))
        if "range" in self._pending:
            self._start_target_range = self._pending.pop("range")
        if self._scenario is not None:
            start_cells, target_cells = self._scenario
        else:
            start_cells, target_cells = place_random(
                self.world.grid_map, self.n_agents, self._start_target_range, self._rng
            )
        world = self.world
        # after the placement, so the episodes of a seed are the same with or without dynamics
        lo, hi = self.action_delay
        delays = self._rng.integers(lo, hi + 1, size=self.n_agents) if hi > lo else None
        if self.obs_noise > 0:
            world.noise_rng = np.random.default_rng(self._rng.integers(2**63))
        world.reset(start_cells + 0.5, target_cells, delays)
        if self.shield_state is not None:
            self.shield_state.reset(world)
        n = self.n_agents
        self.agents = list(self.possible_agents)
        self._t = 0
        self._counters = EpisodeCounters.zeros(n)
        self._shortest = world.path_to_go().tolist()
        if self.max_steps_setting == "auto":
            self.max_steps = auto_max_steps(self._shortest, self.max_speed)
        self._expert = self._guide_actions()
        self._history = [world.pos.copy()]
        obs, _ = self._observe()
        zero_terms = dict.fromkeys(REWARD_TERMS, 0.0)
        zero_rows = [dict(zero_terms) for _ in range(n)]
        infos = self._counters.infos(self.possible_agents, world.on_target, self._shortest, zero_rows)
        return {a: obs[i] for i, a in enumerate(self.agents)}, infos

    def _guide_actions(self) -> np.ndarray:
        """The guide's action per agent at the current state (what the observation shows)."""
        return guide_actions(self.world, self.guide)

    def _observe(self) -> tuple[np.ndarray, np.ndarray]:
        """Observations from the seen positions, clearances (the reward's) from the true ones."""
        world = self.world
        if world.seen_pos is world.pos:
            obs, min_gap = build_observations(world, self._expert)
            return self._extend(obs), min_gap
        # The observation code reads world.pos: show it the seen positions for the observations.
        true_pos = world.pos
        world.pos = world.seen_pos
        try:
            obs, _ = build_observations(world, self._expert)
            obs = self._extend(obs)
        finally:
            world.pos = true_pos
        _, min_gap = build_observations(world, self._expert)
        return obs, min_gap

    def _extend(self, obs: np.ndarray) -> np.ndarray:
        """The optional channels (``obs_extras``) after the paper's values, from the same positions."""
        return extend_observations(self.world, obs, self.obs_layout) if self.obs_extras else obs

    # ------------------------------------------------------------------ step
    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("mapf_v0: the episode is over (or reset() was never called); call reset()")
        state, scores = self.shield_state, None
        if state is not None and state.scored:
            acts, scores = parse_scored_actions(actions, self.agents, self._agent_index)
        else:
            acts = parse_actions(actions, self.agents, self._agent_index)
        world = self.world
        done_before = None if self.arrival == "team" else self._counters.arrived()  # done for learning
        if self.arrival == "parked":
            acts = np.where(done_before, 0, acts)
        if self.shield is not None:  # from the state before the move, as the agents saw it
            acts = shield_actions(world, self.shield, acts, scores, state)
        on_before = world.on_target
        expert_before = self._expert
        world.step(acts)
        self._t += 1
        self._expert = self._guide_actions()
        obs, min_gap = self._observe()
        self._history.append(world.pos)
        facts = StepFacts(self._t * self.dt, min_gap, acts, expert_before, on_before)
        terms, total, n_on = account(
            world, self._counters, facts, weights=self._weights, cell_size=self.cell_size
        )
        terminated, extras, arrived = settle(
            self.arrival, self._counters, done_before, terms, total, n_on, self.success_discount
        )
        reward = total.tolist()
        # A literal per agent: this runs every step and dict(zip(...)) costs 3x more (REWARD_TERMS order).
        term_rows = [
            {"goal": g, "collision": c, "collision_force": f, "dir": d, "stop": s, "terminal": e}
            for (g, c, f, d, s), e in zip(terms.tolist(), extras, strict=True)
        ]

        truncated = (not terminated) and self._t >= self.max_steps
        agents = self.agents
        obs_d = dict(zip(agents, obs, strict=True))  # the row views obs[i], a third cheaper than indexing
        rew_d = dict(zip(agents, reward, strict=True))
        term_d = dict.fromkeys(agents, terminated)
        trunc_d = dict.fromkeys(agents, truncated)
        infos = self._counters.infos(self.possible_agents, world.on_target, self._shortest, term_rows)
        if self.shield is not None or self.arrival == "parked":
            for a, executed in zip(self.possible_agents, acts.tolist(), strict=True):
                infos[a]["executed_action"] = executed
        if state is not None:
            state.add_infos(infos, self.possible_agents)
        if self.arrival != "team":
            for a, d in zip(self.possible_agents, arrived.tolist(), strict=True):
                infos[a]["agent_done"] = d
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs_d, rew_d, term_d, trunc_d, infos

    # ------------------------------------------------------------------ rendering
    def trajectory(self) -> Trajectory:
        """Positions since the last reset, for :func:`~sb3_mapf.envs.rendering.save_trajectory_png`."""
        if not hasattr(self, "_history"):
            raise RuntimeError("mapf_v0: no episode yet; call reset()")
        return Trajectory(
            self.world.grid_map,
            np.stack(self._history),
            self.world.target_pos.copy(),
            self.agent_radius,
            self.goal_tolerance,
        )

    def save_trajectory_png(self, path: str | os.PathLike, title: str | None = None):
        """Save the current episode's picture (dotted paths, start discs, target discs)."""
        return save_trajectory_png(self.trajectory(), path, title=title)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            warnings.warn(
                "mapf_v0.render() called with render_mode=None; pass render_mode='rgb_array'", stacklevel=2
            )
            return None
        frame = render_rgb(self.trajectory())
        if self.render_mode == "human":
            self._viewer.show(frame)
            return None
        return frame

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()


def parallel_env(**kwargs: Any) -> MAPFParallelEnv:
    """The ParallelEnv (see :class:`MAPFParallelEnv` for the keyword arguments)."""
    return MAPFParallelEnv(**kwargs)


def raw_env(**kwargs: Any) -> parallel_to_aec_wrapper:
    """AEC form without the order-enforcing wrapper."""
    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs: Any):
    """AEC form (PettingZoo's ``parallel_to_aec``, order enforced)."""
    return parallel_to_aec(parallel_env(**kwargs))


__all__ = [
    "AUTO_MIN_STEPS",
    "AUTO_STEPS_PER_PATH",
    "GUIDES",
    "SHIELDS",
    "MAPFParallelEnv",
    "auto_max_steps",
    "parallel_env",
    "raw_env",
    "env",
    "OBS_LAYOUT",
    "PERSONAL_SIZE",
]
