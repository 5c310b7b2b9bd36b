"""``mapf_v0``: the multi-agent path-finding particle world as a PettingZoo ParallelEnv.

``parallel_env(**kwargs)`` is the environment; ``raw_env``/``env`` are its AEC forms
(PettingZoo's converter, ``env`` with the order-enforcing wrapper). See the README's
Environment section for the observation table, reward units and maps.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec, parallel_to_aec_wrapper

from sb3_mapf.defaults import GAMMA
from sb3_mapf.envs import _kernels as kernels
from sb3_mapf.envs.actions import N_ACTIONS
from sb3_mapf.envs.layout import OBS_LAYOUT, PERSONAL_SIZE, check_extras, obs_layout, observation_bounds
from sb3_mapf.envs.maps import GridMap, get_map
from sb3_mapf.envs.observation import build_observations
from sb3_mapf.envs.observation_extras import extend_observations
from sb3_mapf.envs.rendering import HumanViewer, Trajectory, render_rgb, save_trajectory_png
from sb3_mapf.envs.rewards import EQ19_TERMS, REWARD_TERMS, RewardWeights, terminal_completion
from sb3_mapf.envs.scenario import Scenario, check_capacity, place_random, resolve_scenario
from sb3_mapf.envs.world import World

#: Values of the ``guide`` argument (what the observation's expert one-hot shows).
GUIDES = ("astar", "yield")
#: Safety shields understood by ``mapf_v0(shield=...)``.
SHIELDS = ("yield",)
#: Reset options understood by ``reset(options=...)``.
RESET_OPTIONS = ("map_name", "start_target_range", "scenario", "scenario_offset")
#: ``max_steps="auto"``: the step limit is ``max(AUTO_MIN_STEPS, ceil(AUTO_STEPS_PER_PATH * L / max_speed))``
#: for the longest start-target shortest path ``L`` (cells) of the episode. ``L / max_speed`` steps is
#: the straight run at full speed; 2.5 times that leaves room to wait and detour. The floor is the
#: paper's 200 steps, and on the built-in maps (longest shortest path 37.8 cells, env5) with the
#: default ``max_speed=0.5`` the limit is exactly 200 for every episode.
AUTO_MIN_STEPS = 200
AUTO_STEPS_PER_PATH = 2.5
Scenarios = Mapping[str, Sequence] | str | os.PathLike | Scenario


def auto_max_steps(path_lengths: Sequence[float] | np.ndarray, max_speed: float) -> int:
    """The ``max_steps="auto"`` limit of an episode whose shortest paths are ``path_lengths`` cells."""
    longest = float(np.max(path_lengths)) if len(path_lengths) else 0.0
    return max(AUTO_MIN_STEPS, math.ceil(AUTO_STEPS_PER_PATH * longest / max_speed))


def _observation_bounds(extras: tuple[str, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    """The observation space's bounds, part by part from :func:`sb3_mapf.envs.layout.observation_bounds`."""
    return observation_bounds(extras)


def _check_range(value: Any) -> tuple[float, float] | None:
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


class MAPFParallelEnv(ParallelEnv):
    """Discs that must each reach their own target on an occupancy grid.

    :param n_agents: number of agents (>= 1)
    :param map_name: built-in map name (``env1`` ... ``env5``, ``unknown``), a shipped MovingAI map
        (``random-32-32-10``, ...), a generated map name (``room-32-32-4-s0``, see
        :func:`~sb3_mapf.envs.maps.get_map`), a path to a MovingAI ``.map`` file, or a
        :class:`~sb3_mapf.envs.maps.GridMap`
    :param max_steps: steps before truncation: an integer >= 1, or ``"auto"`` (``None`` means the same)
        for a limit that follows each episode:
        ``max(200, ceil(2.5 * longest start-target shortest path / max_speed))``
        (:data:`AUTO_MIN_STEPS`, :data:`AUTO_STEPS_PER_PATH`), so big maps are not cut off by a limit
        made for 16x16 maps; on the built-in maps at the default speed it is the paper's 200.
        The attribute ``max_steps`` is the current episode's limit (set by ``reset``).
    :param reward_weights: the Eq. 19 weights (default: the paper's)
    :param dt: simulated seconds per step (only scales reported times)
    :param max_speed: cells per step, in (0, 1)
    :param agent_radius: disc radius, cells, in (0, 0.5)
    :param goal_tolerance: on target = centre within this many cells of the target centre, in (0, 0.5]
    :param cell_size: metres per cell (reward units and reporting)
    :param start_target_range: ``(lo, hi)`` shortest-path length in cells between each agent's
        start and target for random episodes, ``None`` for any
    :param scenario: fixed episode: ``{"starts": [(col, row), ...], "targets": [(col, row), ...]}`` in
        the env's frame (row 0 at the bottom), or a MovingAI ``.scen`` file (a path, a shipped name
        such as ``"random-32-32-10-random-1"``, or a :class:`~sb3_mapf.envs.scenario.Scenario`) whose
        agents ``scenario_offset`` ... ``scenario_offset + n_agents - 1`` are used (agents start at
        the cell centres); ``None`` for random episodes
    :param scenario_offset: first agent line used of a scenario file (0: the field's first ``K``)
    :param success_discount: discount gamma of the learner, in [0, 1): when all agents reach their
        targets (termination) each also gets ``r * gamma / (1 - gamma)``, the value of waiting on
        target for ever, so that arriving is never worse than hovering (see
        :mod:`sb3_mapf.envs.rewards`); ``None``: plain Eq. 19
    :param guide: what the expert one-hot of the observation (``OBS_LAYOUT.expert``) and the reward's
        expert-direction term refer to: ``"astar"`` the first move of the agent's own shortest path,
        blind to the other agents (the paper); ``"yield"`` that move made safe against the agents
        the agent sees (:meth:`~sb3_mapf.envs.world.World.yield_actions`, a decentralized rule under
        which agents that all follow it never collide)
    :param teacher: a centralized teacher for training (:mod:`sb3_mapf.planners.teacher`): ``"pibt"``
        (one PIBT step from the agents' cells, cheap at every step), ``"lacam"`` (a complete LaCAM
        plan, replanned when the world leaves it) or ``"pibt-local"`` (one PIBT step from each
        robot's own cell at every step, no team re-centring). After every reset and step its action
        for each agent, computed from the whole world state, is ``infos[agent]["teacher_action"]``
        (an int). Nothing of it enters the observation. ``None`` (default): no teacher, no such info
    :param obs_extras: optional 9x9 channels appended after the paper's 279 values, names from
        :data:`~sb3_mapf.envs.layout.OBS_EXTRAS` (``"cost_to_go"``, ``"neighbour_motion"``, see
        :mod:`sb3_mapf.envs.observation_extras`); ``env.obs_layout`` names their slices. ``()``
        (default): the paper's observation
    :param max_accel: robot dynamics (:mod:`sb3_mapf.envs.dynamics`): acceleration limit per axis,
        cells/step^2 (``a [m/s^2] = max_accel * cell_size / dt^2``); ``None`` or ``inf``: none (the
        kinematic world)
    :param action_delay: actuation delay, steps: an integer >= 0, or ``(lo, hi)`` to draw each
        agent's delay per episode from ``lo ... hi`` with the env's seeded random stream
    :param obs_noise: std (cells) of Gaussian noise on the positions the observations and the guide
        see; the true positions drive the physics, the reward's goal and collision terms, infos and
        pictures (its expert-direction term refers to the guide shown)
    :param shield: ``"yield"``: the env executes the given actions made safe by the yield rule
        (:meth:`~sb3_mapf.envs.world.World.yield_actions` with them as the proposed moves: an agent
        keeps its action when the rule, from what its 9x9 window shows, allows it, else takes the
        allowed move of least potential), so no collision happens, still decentralized; the executed
        action of each agent is ``infos[agent]["executed_action"]`` (an int) after every step, and
        the reward is that of the executed action. ``None`` (default): the actions as given
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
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

    def __init__(
        self,
        n_agents: int = 3,
        map_name: str | os.PathLike | GridMap = "env1",
        max_steps: int | str | None = "auto",
        reward_weights: RewardWeights | None = None,
        dt: float = 0.01,
        max_speed: float = 0.5,
        agent_radius: float = 0.3,
        goal_tolerance: float = 0.3,
        cell_size: float = 0.1,
        start_target_range: tuple[float, float] | None = None,
        scenario: Scenarios | None = None,
        scenario_offset: int = 0,
        success_discount: float | None = GAMMA,
        guide: str = "astar",
        teacher: str | None = None,
        obs_extras: Sequence[str] = (),
        max_accel: float | None = None,
        action_delay: int | tuple[int, int] = 0,
        obs_noise: float = 0.0,
        shield: str | None = None,
        render_mode: str | None = None,
    ) -> None:
        if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)):
            raise TypeError(f"n_agents must be an integer >= 1, got {n_agents!r}")
        if n_agents < 1:
            raise ValueError(f"n_agents must be >= 1, got {n_agents}")
        if max_steps is None:
            max_steps = "auto"
        if max_steps != "auto" and (
            isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1
        ):
            raise ValueError(f"max_steps must be an integer >= 1, 'auto' or None, got {max_steps!r}")
        for name, value, lo, hi, hi_ok in (
            ("max_speed", max_speed, 0.0, 1.0, False),
            ("agent_radius", agent_radius, 0.0, 0.5, False),
            ("goal_tolerance", goal_tolerance, 0.0, 0.5, True),
        ):
            if not isinstance(value, (int, float, np.floating, np.integer)) or not (
                lo < value < hi or (hi_ok and value == hi)
            ):
                raise ValueError(f"{name} must be in (0, {hi}{']' if hi_ok else ')'} cells, got {value!r}")
        for name, value in (("dt", dt), ("cell_size", cell_size)):
            if not isinstance(value, (int, float, np.floating, np.integer)) or not (0 < value < math.inf):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )

        if success_discount is not None and (
            isinstance(success_discount, bool)
            or not isinstance(success_discount, (int, float, np.integer, np.floating))
            or not 0.0 <= success_discount < 1.0
        ):
            raise ValueError(f"success_discount must be None or a number in [0, 1), got {success_discount!r}")
        self.success_discount = None if success_discount is None else float(success_discount)
        if guide not in GUIDES:
            raise ValueError(f"guide must be one of {list(GUIDES)}, got {guide!r}")
        self.guide = guide
        if shield is not None and shield not in SHIELDS:
            raise ValueError(f"shield must be None or one of {list(SHIELDS)}, got {shield!r}")
        self.shield = shield
        self.teacher = teacher
        self._teacher = None
        if teacher is not None:
            from sb3_mapf.planners.teacher import make_teacher  # the planners import the env's modules

            self._teacher = make_teacher(teacher)
        self.n_agents = int(n_agents)
        #: the argument (``"auto"`` or an int); ``max_steps`` is the current episode's limit
        self.max_steps_setting: int | str = max_steps if max_steps == "auto" else int(max_steps)
        self.max_steps = AUTO_MIN_STEPS if max_steps == "auto" else int(max_steps)
        self.reward_weights = reward_weights
        self.dt = float(dt)
        self.max_speed = float(max_speed)
        self.agent_radius = float(agent_radius)
        self.goal_tolerance = float(goal_tolerance)
        self.cell_size = float(cell_size)
        self.render_mode = render_mode
        self.possible_agents = [f"agent_{i}" for i in range(self.n_agents)]
        self.agents: list[str] = []
        self.obs_extras = check_extras(obs_extras)
        self.obs_layout = obs_layout(self.obs_extras)
        low, high = _observation_bounds(self.obs_extras)
        self._obs_space = spaces.Box(low, high, dtype=np.float32)
        self._act_space = spaces.Discrete(N_ACTIONS)
        self._obs_spaces = {a: self._obs_space for a in self.possible_agents}
        self._act_spaces = {a: self._act_space for a in self.possible_agents}
        self._agent_index = {a: i for i, a in enumerate(self.possible_agents)}

        grid_map = get_map(map_name)
        self._start_target_range = _check_range(start_target_range)
        check_capacity(grid_map, self.n_agents)
        self.world = World(
            grid_map,
            self.n_agents,
            self.max_speed,
            self.agent_radius,
            self.goal_tolerance,
            max_accel=max_accel,
            action_delay=action_delay,
            obs_noise=obs_noise,
        )
        self.max_accel = self.world.max_accel
        self.action_delay = self.world.action_delay
        self.obs_noise = self.world.obs_noise
        self._set_scenario(scenario, scenario_offset, grid_map)
        if self._scenario is None:
            # fail now, not at reset: placement finds a team whenever one exists, so one seed tells
            place_random(grid_map, self.n_agents, self._start_target_range, np.random.default_rng(0))
        self._rng = np.random.default_rng()
        self._episodes = 0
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
            _check_range(start_target_range) if start_target_range is not None else self._start_target_range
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
        n = self.n_agents
        self.agents = list(self.possible_agents)
        self._t = 0
        self._coll_agents = np.zeros(n, dtype=np.int64)
        self._coll_walls = np.zeros(n, dtype=np.int64)
        self._path_length = np.zeros(n)
        self._time_to_target = np.full(n, np.inf)
        self._shortest = world.path_to_go().tolist()
        if self.max_steps_setting == "auto":
            self.max_steps = auto_max_steps(self._shortest, self.max_speed)
        self._expert = self._guide_actions()
        self._history = [world.pos.copy()]
        obs, _ = self._observe()
        zero_terms = dict.fromkeys(REWARD_TERMS, 0.0)
        infos = self._infos([dict(zero_terms) for _ in range(n)])
        if self._teacher is not None:
            # the teacher's tie-breaking follows the episode seed, so seeded runs repeat
            self._teacher.reset(self, self._episodes if seed is None else int(seed))
            self._episodes += 1
            self._label(infos)
        return {a: obs[i] for i, a in enumerate(self.agents)}, infos

    def _label(self, infos: dict[str, dict]) -> None:
        """Write the teacher's action for every agent at the current world state into ``infos``."""
        labels = self._teacher.act(self.world).tolist()
        for i, a in enumerate(self.possible_agents):
            infos[a]["teacher_action"] = labels[i]

    def _guide_actions(self) -> np.ndarray:
        """The guide's action per agent at the current state (what the observation shows)."""
        expert = self.world.expert_actions()
        if self.guide == "yield":
            return self.world.yield_actions(expert)
        return expert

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

    def _infos(self, terms: list[dict]) -> dict[str, dict]:
        on = self.world.on_target.tolist()
        ttt = self._time_to_target.tolist()
        ca = self._coll_agents.tolist()
        cw = self._coll_walls.tolist()
        pl = self._path_length.tolist()
        sp = self._shortest
        return {
            a: {
                "on_target": on[i],
                "time_to_target": ttt[i],
                "collisions": ca[i] + cw[i],
                "collisions_agents": ca[i],
                "collisions_walls": cw[i],
                "path_length": pl[i],
                "shortest_path_length": sp[i],
                "reward_terms": terms[i],
            }
            for i, a in enumerate(self.possible_agents)
        }

    # ------------------------------------------------------------------ step
    def _parse_actions(self, actions: Mapping[str, Any]) -> np.ndarray:
        if not isinstance(actions, Mapping):
            raise ValueError(
                f"actions must be a dict {{agent: int in [0, {N_ACTIONS - 1}]}}, got {type(actions).__name__}"
            )
        agents = self.agents
        try:
            values = [actions[a] for a in agents]
            # bool is an int subclass that numpy would silently turn into 0/1
            acts = np.array(values) if bool not in map(type, values) else np.empty(0)
        except KeyError:
            missing = [a for a in agents if a not in actions]
            raise ValueError(f"missing actions for agents {missing}; every live agent needs one") from None
        except (ValueError, OverflowError):  # ragged input, or an integer beyond int64
            acts = np.empty(0)
        if len(actions) != len(agents):
            unknown = sorted(str(a) for a in actions if a not in self._agent_index)
            raise ValueError(f"actions for unknown agents {unknown}; agents are {agents}")
        if acts.dtype.kind not in "iu" or acts.shape != (len(agents),):
            acts = np.array([self._check_one(a, actions[a]) for a in agents], dtype=np.int64)
        elif acts.dtype != np.int64:
            acts = acts.astype(np.int64)
        i = kernels.first_bad_action(acts, N_ACTIONS)
        if i >= 0:
            raise ValueError(
                # the value as given: a uint64 beyond int64 shows wrapped in acts
                f"action for {agents[i]} must be an integer in [0, {N_ACTIONS - 1}], "
                f"got {actions[agents[i]]!r}"
            )
        return acts

    @staticmethod
    def _check_one(agent: str, value: Any) -> int:
        v = value
        if isinstance(v, np.ndarray) and v.size == 1:
            v = v.reshape(()).item() if v.dtype.kind in "iu" else v
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or not 0 <= v < N_ACTIONS:
            # the range check here, not after the int64 cast: 2**70 would overflow the cast
            raise ValueError(
                f"action for {agent} must be an integer in [0, {N_ACTIONS - 1}], "
                f"got {value!r} ({type(value).__name__})"
            )
        return int(v)

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("mapf_v0: the episode is over (or reset() was never called); call reset()")
        acts = self._parse_actions(actions)
        world = self.world
        if self.shield is not None:  # from the state before the move, as the agents saw it
            acts = world.yield_actions(acts)
        on_before = world.on_target
        expert_before = self._expert
        world.step(acts)
        self._t += 1
        self._expert = self._guide_actions()
        obs, min_gap = self._observe()
        self._history.append(world.pos)
        n = self.n_agents
        terms = np.empty((n, len(EQ19_TERMS)))
        total = np.empty(n)
        n_on = kernels.account(
            world.pos,
            world.vel,
            world.target_cells,
            world.wall_hit,
            world.agent_hit,
            world.on_target,
            self._t * self.dt,
            self._coll_agents,
            self._coll_walls,
            self._path_length,
            self._time_to_target,
            min_gap,
            acts,
            expert_before,
            on_before,
            self._weights,
            self.cell_size,
            terms,
            total,
        )
        terminated = n_on == n
        if terminated and self.success_discount is not None:
            terminal = terminal_completion(total, self.success_discount)
            total += terminal
            extras = terminal.tolist()
        else:
            extras = [0.0] * n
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
        infos = self._infos(term_rows)
        if self.shield is not None:
            for a, executed in zip(self.possible_agents, acts.tolist(), strict=True):
                infos[a]["executed_action"] = executed
        if self._teacher is not None:
            self._label(infos)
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
