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

from sb3_mapf.envs import _kernels as kernels
from sb3_mapf.envs.actions import N_ACTIONS
from sb3_mapf.envs.expert import target_field
from sb3_mapf.envs.layout import OBS_LAYOUT, PERSONAL_SIZE, observation_bounds
from sb3_mapf.envs.maps import GridMap, get_map
from sb3_mapf.envs.observation import build_observations
from sb3_mapf.envs.rendering import HumanViewer, Trajectory, render_rgb, save_trajectory_png
from sb3_mapf.envs.rewards import EQ19_TERMS, REWARD_TERMS, RewardWeights, terminal_completion
from sb3_mapf.envs.world import World

#: Values of the ``guide`` argument (what the observation's expert one-hot shows).
GUIDES = ("astar", "yield")
#: Reset options understood by ``reset(options=...)``.
RESET_OPTIONS = ("map_name", "start_target_range", "scenario")
_PLACEMENT_TRIES = 200


def _observation_bounds() -> tuple[np.ndarray, np.ndarray]:
    """The observation space's bounds, part by part from :func:`sb3_mapf.envs.layout.observation_bounds`."""
    return observation_bounds()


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
    :param map_name: built-in map name (``env1`` ... ``env5``, ``unknown``), path to a MovingAI
        ``.map`` file, or a :class:`~sb3_mapf.envs.maps.GridMap`
    :param max_steps: steps before truncation
    :param reward_weights: the Eq. 19 weights (default: the paper's)
    :param dt: simulated seconds per step (only scales reported times)
    :param max_speed: cells per step, in (0, 1)
    :param agent_radius: disc radius, cells, in (0, 0.5)
    :param goal_tolerance: on target = centre within this many cells of the target centre, in (0, 0.5]
    :param cell_size: metres per cell (reward units and reporting)
    :param start_target_range: ``(lo, hi)`` shortest-path length in cells between each agent's
        start and target for random episodes, ``None`` for any
    :param scenario: fixed episode ``{"starts": [(col, row), ...], "targets": [(col, row), ...]}``
        (agents start at the cell centres); ``None`` for random episodes
    :param success_discount: discount gamma of the learner, in [0, 1): when all agents reach their
        targets (termination) each also gets ``r * gamma / (1 - gamma)``, the value of waiting on
        target for ever, so that arriving is never worse than hovering (see
        :mod:`sb3_mapf.envs.rewards`); ``None``: plain Eq. 19
    :param guide: what the expert one-hot of the observation (``OBS_LAYOUT.expert``) and the reward's
        expert-direction term refer to: ``"astar"`` the first move of the agent's own shortest path,
        blind to the other agents (the paper); ``"yield"`` that move made safe against the agents
        the agent sees (:meth:`~sb3_mapf.envs.world.World.yield_actions`, a decentralized rule under
        which agents that all follow it never collide)
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    """

    metadata = {
        "name": "mapf_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        n_agents: int = 3,
        map_name: str | os.PathLike | GridMap = "env1",
        max_steps: int = 200,
        reward_weights: RewardWeights | None = None,
        dt: float = 0.01,
        max_speed: float = 0.5,
        agent_radius: float = 0.3,
        goal_tolerance: float = 0.3,
        cell_size: float = 0.1,
        start_target_range: tuple[float, float] | None = None,
        scenario: Mapping[str, Sequence] | None = None,
        success_discount: float | None = 0.95,
        guide: str = "astar",
        render_mode: str | None = None,
    ) -> None:
        if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)):
            raise TypeError(f"n_agents must be an integer >= 1, got {n_agents!r}")
        if n_agents < 1:
            raise ValueError(f"n_agents must be >= 1, got {n_agents}")
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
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
        self.n_agents = int(n_agents)
        self.max_steps = int(max_steps)
        self.reward_weights = reward_weights
        self.dt = float(dt)
        self.max_speed = float(max_speed)
        self.agent_radius = float(agent_radius)
        self.goal_tolerance = float(goal_tolerance)
        self.cell_size = float(cell_size)
        self.render_mode = render_mode
        self.possible_agents = [f"agent_{i}" for i in range(self.n_agents)]
        self.agents: list[str] = []
        self.obs_layout = OBS_LAYOUT
        low, high = _observation_bounds()
        self._obs_space = spaces.Box(low, high, dtype=np.float32)
        self._act_space = spaces.Discrete(N_ACTIONS)
        self._obs_spaces = {a: self._obs_space for a in self.possible_agents}
        self._act_spaces = {a: self._act_space for a in self.possible_agents}
        self._agent_index = {a: i for i, a in enumerate(self.possible_agents)}

        grid_map = get_map(map_name)
        self._start_target_range = _check_range(start_target_range)
        self._check_capacity(grid_map)
        self.world = World(grid_map, self.n_agents, self.max_speed, self.agent_radius, self.goal_tolerance)
        self._scenario = None if scenario is None else self._check_scenario(scenario, grid_map)
        if self._scenario is None:
            self._place(
                grid_map, self._start_target_range, np.random.default_rng(0)
            )  # fail now, not at reset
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

    @property
    def grid_map(self) -> GridMap:
        return self.world.grid_map

    @property
    def start_target_range(self) -> tuple[float, float] | None:
        return self._start_target_range

    # ------------------------------------------------------------------ configuration
    def _check_capacity(self, grid_map: GridMap) -> None:
        labels = grid_map.components()
        sizes = np.bincount(labels[labels >= 0])
        capacity = int(sizes[sizes >= 2].sum())
        if self.n_agents > capacity:
            raise ValueError(
                f"map {grid_map.name!r} can place at most {capacity} agents (distinct start and target cells "
                f"in connected regions), got n_agents={self.n_agents}"
            )

    def _check_scenario(
        self, scenario: Mapping[str, Sequence], grid_map: GridMap
    ) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(scenario, Mapping) or set(scenario) != {"starts", "targets"}:
            raise ValueError(
                f"scenario must be a dict with exactly the keys 'starts' and 'targets', got {scenario!r}"
            )
        arrays = []
        for key in ("starts", "targets"):
            try:
                arr = np.asarray(scenario[key])
            except (TypeError, ValueError):
                raise ValueError(f"scenario[{key!r}] must be a list of (col, row) integer pairs") from None
            if arr.shape != (self.n_agents, 2) or arr.dtype.kind not in "iu":
                raise ValueError(
                    f"scenario[{key!r}] must be {self.n_agents} (col, row) integer pairs (one per agent), "
                    f"got {scenario[key]!r}"
                )
            for i, (c, r) in enumerate(arr.tolist()):
                if not grid_map.is_free(c, r):
                    raise ValueError(
                        f"scenario[{key!r}] for agent_{i}: cell {(c, r)} is blocked or outside the "
                        f"{grid_map.width}x{grid_map.height} map {grid_map.name!r}"
                    )
            if len({tuple(p) for p in arr.tolist()}) != self.n_agents:
                raise ValueError(f"scenario[{key!r}] cells must be distinct, got {arr.tolist()}")
            arrays.append(arr.astype(np.int64))
        labels = grid_map.components()
        for i, (s, t) in enumerate(zip(*arrays, strict=True)):
            if labels[s[1], s[0]] != labels[t[1], t[0]]:
                raise ValueError(f"scenario: agent_{i} cannot reach its target {tuple(t)} from {tuple(s)}")
        return arrays[0], arrays[1]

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
        self._check_capacity(grid_map)
        if self._scenario is not None and map_name is not None:
            self._check_scenario({"starts": self._scenario[0], "targets": self._scenario[1]}, grid_map)
        if self._scenario is None:
            self._place(grid_map, rng_range, np.random.default_rng(0))
        if map_name is not None:
            self._pending["map"] = grid_map
        if start_target_range is not None:
            self._pending["range"] = rng_range

    # ------------------------------------------------------------------ episodes
    def _place(
        self, grid_map: GridMap, rng_range: tuple[float, float] | None, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Random start and target cells: distinct starts, distinct targets, start != own target,
        start reachable from target with path length in ``rng_range``."""
        lo, hi = rng_range if rng_range is not None else (0.0, math.inf)
        free = ~grid_map.blocked
        start_used = np.zeros_like(free)
        target_used = np.zeros_like(free)
        starts, targets = [], []
        for i in range(self.n_agents):
            for _ in range(_PLACEMENT_TRIES):
                tr, tc = np.nonzero(free & ~target_used)
                k = int(rng.integers(len(tr)))
                target = (int(tc[k]), int(tr[k]))
                dist = target_field(grid_map, target).distance
                ok = free & ~start_used & (dist >= max(lo, 1.0)) & (dist <= hi)
                sr, sc = np.nonzero(ok)
                if len(sr):
                    j = int(rng.integers(len(sr)))
                    starts.append((int(sc[j]), int(sr[j])))
                    targets.append(target)
                    start_used[sr[j], sc[j]] = True
                    target_used[target[1], target[0]] = True
                    break
            else:
                raise ValueError(
                    f"cannot place agent_{i} on map {grid_map.name!r} with start_target_range={rng_range}: "
                    f"no free start cell at path length in [{max(lo, 1.0)}, {hi}] from a free target after "
                    f"{_PLACEMENT_TRIES} tries; widen the range or use fewer agents"
                )
        return np.array(starts, dtype=np.int64), np.array(targets, dtype=np.int64)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is not None:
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
            if "scenario" in options:
                scenario = options["scenario"]
                grid_map = self._pending.get("map", self.world.grid_map)
                self._scenario = None if scenario is None else self._check_scenario(scenario, grid_map)
        if "map" in self._pending:
            self.world.set_map(self._pending.pop("map"))
        if "range" in self._pending:
            self._start_target_range = self._pending.pop("range")
        if self._scenario is not None:
            start_cells, target_cells = self._scenario
        else:
            start_cells, target_cells = self._place(self.world.grid_map, self._start_target_range, self._rng)
        world = self.world
        world.reset(start_cells + 0.5, target_cells)
        n = self.n_agents
        self.agents = list(self.possible_agents)
        self._t = 0
        self._coll_agents = np.zeros(n, dtype=np.int64)
        self._coll_walls = np.zeros(n, dtype=np.int64)
        self._path_length = np.zeros(n)
        self._time_to_target = np.full(n, np.inf)
        self._shortest = world.path_to_go().tolist()
        self._expert = self._guide_actions()
        self._history = [world.pos.copy()]
        obs, _ = build_observations(world, self._expert)
        zero_terms = dict.fromkeys(REWARD_TERMS, 0.0)
        infos = self._infos([dict(zero_terms) for _ in range(n)])
        return {a: obs[i] for i, a in enumerate(self.agents)}, infos

    def _guide_actions(self) -> np.ndarray:
        """The guide's action per agent at the current state (what the observation shows)."""
        expert = self.world.expert_actions()
        if self.guide == "yield":
            return self.world.yield_actions(expert)
        return expert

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
        except ValueError:  # ragged input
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
                f"action for {agents[i]} must be an integer in [0, {N_ACTIONS - 1}], got {acts[i]}"
            )
        return acts

    @staticmethod
    def _check_one(agent: str, value: Any) -> int:
        v = value
        if isinstance(v, np.ndarray) and v.size == 1:
            v = v.reshape(()).item() if v.dtype.kind in "iu" else v
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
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
        on_before = world.on_target
        expert_before = self._expert
        world.step(acts)
        self._t += 1
        self._expert = self._guide_actions()
        obs, min_gap = build_observations(world, self._expert)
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


__all__ = ["GUIDES", "MAPFParallelEnv", "parallel_env", "raw_env", "env", "OBS_LAYOUT", "PERSONAL_SIZE"]
