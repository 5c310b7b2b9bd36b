"""SuperSuit's parameter-shared vec env for Stable-Baselines3, with the faults of SuperSuit 3.11 fixed.

The pipeline is the one the design card names::

    ParallelEnv --pettingzoo_env_to_vec_env_v1--> one slot per agent (MarkovVectorEnv)
                --concat_vec_envs_v1(n_envs, num_cpus, base_class="stable_baselines3")--> n_envs copies
                --MultiAgentVecEnv (ours)--> [VecMonitor]

so slot ``copy * N + agent`` (``possible_agents`` order). Our fixes live in this module and its
per-copy layer :mod:`sb3_mapf.vec_env_copies`:

* ``CommandMarkovVectorEnv`` is SuperSuit's ``MarkovVectorEnv`` (what ``pettingzoo_env_to_vec_env_v1``
  builds) with three additions that travel with every copy, also into SuperSuit's worker processes:
  ``info["TimeLimit.truncated"]`` on time-outs, a clear error when an env drops agents, and a command
  channel. SuperSuit's worker loop only understands ``reset``/``step``/``render``/``env_is_wrapped``;
  ``env_is_wrapped`` forwards its argument to every copy and sends the per-slot list back, so we pass a
  small command object through it to get, set or call attributes of the PettingZoo env (and to queue a
  seed for its next reset). This works the same with ``num_cpus=0`` (in-process) and ``num_cpus > 1``.
* ``MultiAgentVecEnv`` is a proper :class:`~stable_baselines3.common.vec_env.VecEnvWrapper` (SuperSuit's
  ``SB3VecEnvWrapper`` never calls ``VecEnvWrapper.__init__``, so ``seed()`` raises) that implements
  ``seed``/``set_options``/``get_attr``/``set_attr``/``env_method`` on top of that channel.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import supersuit as ss
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from sb3_mapf.vec_env_copies import AgentSetChangedError, CommandMarkovVectorEnv, CommandResult, EnvCommand

__all__ = [
    "AgentSetChangedError",
    "MultiAgentVecEnv",
    "REGISTERED_ENVS",
    "get_n_agents",
    "make_env",
    "make_vec_env",
]

#: Environment names that :func:`make_vec_env` resolves lazily (module imported only when asked).
REGISTERED_ENVS: dict[str, str] = {"mapf_v0": "sb3_mapf.envs.mapf_v0"}


def _indices_list(indices: VecEnvIndices, num_envs: int) -> list[int]:
    if indices is None:
        return list(range(num_envs))
    if isinstance(indices, int | np.integer):
        return [int(indices)]
    return [int(i) for i in indices]


class MultiAgentVecEnv(VecEnvWrapper):
    """SB3 vec env of ``n_envs`` copies of an N-agent PettingZoo env, one slot per agent.

    Slot ``copy * n_agents + agent_index`` holds agent ``possible_agents[agent_index]`` of copy ``copy``.

    ``get_attr``/``set_attr``/``env_method`` take *slot* indices (SB3's convention) and reach the
    PettingZoo env of each copy those slots belong to **once per copy** (a ``configure`` call for slots
    0..N-1 runs once); results are returned one per requested slot (the agents of one copy share it).
    Attributes are looked up on the PettingZoo env as built, then on its ``unwrapped`` env.

    :param venv: SuperSuit's SB3 vec env (``concat_vec_envs_v1(..., base_class="stable_baselines3")``)
        built from :class:`CommandMarkovVectorEnv` copies
    :param n_agents: agents per copy
    :param possible_agents: agent names of one copy, in slot order
    """

    def __init__(self, venv: VecEnv, n_agents: int, possible_agents: Sequence[str]):
        super().__init__(venv)
        self.n_agents = n_agents
        self.n_copies = venv.num_envs // n_agents
        self.possible_agents = list(possible_agents)
        self.metadata = getattr(venv.venv, "metadata", {}) or {}
        # copy index -> token of that copy's MarkovVectorEnv (tokens come back in slot order)
        results = self._broadcast(EnvCommand("token"))
        self._tokens = [results[c * n_agents].token for c in range(self.n_copies)]

    # -- command channel ---------------------------------------------------------------------------
    def _broadcast(self, command: EnvCommand) -> list[CommandResult]:
        # SuperSuit's ConcatVecEnv/ProcConcatVec forward env_is_wrapped's argument to every copy.
        results = self.venv.venv.env_is_wrapped(command)
        if len(results) != self.num_envs:  # pragma: no cover - would mean SuperSuit changed
            raise RuntimeError(f"expected {self.num_envs} command results, got {len(results)}")
        return results

    def _per_copy(
        self, kind: str, name: str, copies: Sequence[int], args_for: Callable[[int], tuple]
    ) -> dict:
        per_copy = {self._tokens[c]: args_for(c) for c in copies}
        results = self._broadcast(EnvCommand(kind, name, per_copy=per_copy))
        by_copy: dict[int, Any] = {}
        for c in copies:
            result = results[c * self.n_agents]
            if result.error is not None:
                raise result.error
            by_copy[c] = result.value
        return by_copy

    def _copies_of(self, indices: VecEnvIndices) -> tuple[list[int], list[int]]:
        slots = _indices_list(indices, self.num_envs)
        bad = [s for s in slots if not 0 <= s < self.num_envs]
        if bad:
            raise IndexError(f"slot indices {bad} out of range 0..{self.num_envs - 1}")
        copies = sorted({s // self.n_agents for s in slots})
        return slots, copies

    # -- VecEnv API --------------------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        seeds, options = self._seeds, self._options
        if any(s is not None for s in seeds) or any(options):
            # queue each copy's seed/options for its next reset (SuperSuit's reset has no per-copy seeds
            # and gives overlapping seeds with several worker processes)
            def args_for(c: int) -> tuple:
                slot = c * self.n_agents
                return (), {"seed": seeds[slot], "options": options[slot] or None}

            self._per_copy("next_reset", "", range(self.n_copies), args_for)
        obs = self.venv.reset()
        self.reset_infos = list(self.venv.reset_infos)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        return obs, rewards, np.asarray(dones, dtype=bool), infos  # SuperSuit gives uint8 with workers

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed every copy: copy ``c`` is reset with ``seed + c`` at the next :meth:`reset`.

        SB3 calls this from ``model.set_random_seed`` and ``reset(seed)``; SuperSuit's own wrapper
        raises ``AttributeError`` here.
        """
        if seed is None:
            return [None] * self.num_envs
        # one seed per slot as SB3 expects; the agents of a copy share the copy's seed
        self._seeds = [seed + slot // self.n_agents for slot in range(self.num_envs)]
        return self._seeds

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """Options for the next reset (one dict for all, or one per slot; a copy uses its first slot's)."""
        if options is None:
            options = {}
        if isinstance(options, dict):
            self._options = [dict(options) for _ in range(self.num_envs)]
        else:
            if len(options) != self.num_envs:
                raise ValueError(f"set_options got {len(options)} dicts, expected one or {self.num_envs}")
            self._options = [dict(o) for o in options]

    def has_attr(self, attr_name: str) -> bool:
        try:
            self.get_attr(attr_name, indices=[0])
        except AttributeError:
            return False
        return True

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":  # SB3 asks for it per slot
            # asked by VecEnv.__init__ before our attributes exist
            return [getattr(self.venv, "render_mode", None)] * len(_indices_list(indices, self.num_envs))
        slots, copies = self._copies_of(indices)
        values = self._per_copy("get", attr_name, copies, lambda c: ((), {}))
        return [values[s // self.n_agents] for s in slots]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        _, copies = self._copies_of(indices)
        self._per_copy("set", attr_name, copies, lambda c: ((value,), {}))

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        slots, copies = self._copies_of(indices)
        values = self._per_copy("call", method_name, copies, lambda c: (method_args, method_kwargs))
        return [values[s // self.n_agents] for s in slots]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        # PettingZoo envs are never gymnasium-wrapped (SuperSuit answers False for every slot)
        return [False] * len(_indices_list(indices, self.num_envs))

    def getattr_recursive(self, name: str) -> Any:
        all_attributes = self._get_all_attributes()
        if name in all_attributes:
            return getattr(self, name)
        raise AttributeError(name)  # SuperSuit's wrapper below has no recursive lookup

    def getattr_depth_check(self, name: str, already_found: bool) -> str | None:
        if name in self._get_all_attributes() and already_found:
            return f"{type(self).__module__}.{type(self).__name__}"
        return None


# --------------------------------------------------------------------------------------------------
# Construction
# --------------------------------------------------------------------------------------------------


def _resolve_env_fn(env: str | Callable[..., ParallelEnv] | ParallelEnv) -> Callable[..., ParallelEnv]:
    if isinstance(env, ParallelEnv):
        return lambda **kwargs: env
    if isinstance(env, str):
        if env not in REGISTERED_ENVS:
            raise ValueError(
                f"Unknown env name {env!r}; known: {sorted(REGISTERED_ENVS)} (or pass a constructor)"
            )
        module = importlib.import_module(REGISTERED_ENVS[env])
        return module.parallel_env
    if callable(env):
        return env
    raise TypeError(
        f"env must be a registered name, a PettingZoo ParallelEnv constructor or instance, got {type(env)!r}"
    )


def check_homogeneous(par_env: ParallelEnv) -> tuple[spaces.Space, spaces.Space]:
    """Check that all agents share observation and action spaces (parameter sharing needs it).

    :return: the shared observation and action space
    """
    agents = list(getattr(par_env, "possible_agents", []) or [])
    if not agents:
        raise ValueError("The PettingZoo env has no possible_agents")
    obs_space = par_env.observation_space(agents[0])
    act_space = par_env.action_space(agents[0])
    for agent in agents[1:]:
        if par_env.observation_space(agent) != obs_space:
            raise ValueError(
                f"Agents must share one observation space: {agents[0]!r} has {obs_space}, "
                f"{agent!r} has {par_env.observation_space(agent)}"
            )
        if par_env.action_space(agent) != act_space:
            raise ValueError(
                f"Agents must share one action space: {agents[0]!r} has {act_space}, "
                f"{agent!r} has {par_env.action_space(agent)}"
            )
    if not (isinstance(obs_space, spaces.Box) and len(obs_space.shape) == 1):
        raise ValueError(f"Only flat Box observation spaces are supported, got {obs_space}")
    if not (
        isinstance(act_space, spaces.Discrete)
        or (isinstance(act_space, spaces.Box) and len(act_space.shape) == 1)
    ):
        raise ValueError(f"Only Discrete or flat Box action spaces are supported, got {act_space}")
    return obs_space, act_space


def make_env(
    env: str | Callable[..., ParallelEnv] | ParallelEnv = "mapf_v0",
    *,
    teacher: str | None = None,
    **env_kwargs: Any,
) -> ParallelEnv:
    """One PettingZoo env, wrapped in a centralized teacher when one is asked for.

    :param env: ``"mapf_v0"`` (imported lazily), a ``ParallelEnv`` constructor called with ``env_kwargs``,
        or a ``ParallelEnv`` instance
    :param teacher: ``None``, or a teacher of :data:`sb3_mapf.planners.teacher.TEACHERS`: the env is
        wrapped in :class:`~sb3_mapf.planners.teacher.TeacherWrapper`, which writes its labels into
        ``infos[agent]["teacher_action"]``
    :param env_kwargs: passed to the env constructor
    """
    par_env = _resolve_env_fn(env)(**env_kwargs)
    if teacher is not None:
        from sb3_mapf.planners.teacher import TeacherWrapper  # the planners only when asked for

        par_env = TeacherWrapper(par_env, teacher)
    return par_env


def make_vec_env(
    env: str | Callable[..., ParallelEnv] | ParallelEnv,
    n_envs: int = 1,
    seed: int | None = None,
    num_cpus: int = 0,
    monitor: bool = True,
    **env_kwargs: Any,
) -> VecEnv:
    """Build the parameter-shared SB3 vec env of ``n_envs`` copies of a homogeneous PettingZoo env.

    :param env: ``"mapf_v0"`` (imported lazily), a ``ParallelEnv`` constructor called with ``env_kwargs``,
        or a ``ParallelEnv`` instance (cloned per copy)
    :param n_envs: number of env copies; the vec env has ``n_envs * n_agents`` slots
    :param seed: if given, copy ``c`` is reset with ``seed + c`` at the first reset (reproducible runs)
    :param num_cpus: SuperSuit worker processes (0 or 1: all copies in this process)
    :param monitor: wrap in :class:`~stable_baselines3.common.vec_env.VecMonitor` (episode reward and
        length per agent slot: ``rollout/ep_rew_mean`` is the mean per-agent episode return)
    :param env_kwargs: passed to :func:`make_env` (``teacher=...`` wraps each copy in the centralized
        teacher, the rest go to the env constructor)
    :return: the vec env; ``venv.n_agents`` is N, ``venv.num_envs`` is ``n_envs * N``
    """
    if not isinstance(n_envs, int | np.integer) or n_envs < 1:
        raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}")
    if not isinstance(num_cpus, int | np.integer) or num_cpus < 0:
        raise ValueError(f"num_cpus must be a non-negative integer, got {num_cpus!r}")
    par_env = make_env(env, **env_kwargs)
    if not isinstance(par_env, ParallelEnv):
        raise TypeError(f"The env constructor must return a PettingZoo ParallelEnv, got {type(par_env)!r}")
    check_homogeneous(par_env)
    n_agents = len(par_env.possible_agents)
    # What pettingzoo_env_to_vec_env_v1 builds, plus our per-copy fixes (see module docstring).
    markov = CommandMarkovVectorEnv(par_env)
    sb3_venv = ss.concat_vec_envs_v1(
        markov, int(n_envs), num_cpus=int(num_cpus), base_class="stable_baselines3"
    )
    venv: VecEnv = MultiAgentVecEnv(sb3_venv, n_agents, par_env.possible_agents)
    if monitor:
        venv = VecMonitor(venv)
    if seed is not None:
        venv.seed(seed)
    return venv


def get_n_agents(venv: VecEnv) -> int:
    """Agents per env copy of a vec env built by :func:`make_vec_env` (through any SB3 wrappers)."""
    try:
        return int(venv.n_agents)  # VecEnvWrapper.__getattr__ looks through the wrapper stack
    except AttributeError:
        raise TypeError(
            f"{type(venv).__name__} does not say how many agents one env copy has; build the env with "
            "sb3_mapf.make_vec_env (a SuperSuit parameter-shared vec env of a PettingZoo ParallelEnv)"
        ) from None
