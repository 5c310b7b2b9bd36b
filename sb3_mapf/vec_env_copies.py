"""The per-copy layer of the vec env: SuperSuit's ``MarkovVectorEnv`` with a command channel.

It runs where the env runs (in-process, or in a SuperSuit worker process, which pickles these classes
by reference): :class:`CommandMarkovVectorEnv` adds ``info["TimeLimit.truncated"]`` on time-outs, a clear
error when an env drops agents, and the command objects that :mod:`sb3_mapf.vec_env` sends through
SuperSuit's ``env_is_wrapped`` call to get, set or call attributes of the PettingZoo env.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from supersuit.vector.markov_vector_wrapper import MarkovVectorEnv

__all__ = ["AgentSetChangedError", "CommandMarkovVectorEnv", "CommandResult", "EnvCommand"]


class AgentSetChangedError(ValueError):
    """Raised when a PettingZoo env removes agents during an episode.

    SuperSuit's parameter-shared vec env (and the joint replay buffer) need the same agents at every
    step of an episode; agents that are done must stay in the env until all are done.
    """


# --------------------------------------------------------------------------------------------------
# The per-copy layer (runs where the env runs: in-process or in a SuperSuit worker process)
# --------------------------------------------------------------------------------------------------


@dataclass
class EnvCommand:
    """A request sent through ``env_is_wrapped`` to every copy.

    :param kind: ``"token"``, ``"get"``, ``"set"``, ``"call"`` or ``"next_reset"``
    :param name: attribute or method name (unused for ``token``/``next_reset``)
    :param per_copy: copy token -> (args, kwargs); copies whose token is absent do nothing.
        ``None`` means every copy, with ``args``/``kwargs``.
    """

    kind: str
    name: str = ""
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)
    per_copy: dict[str, tuple[tuple, dict]] | None = None


@dataclass
class CommandResult:
    token: str
    done: bool
    value: Any = None
    error: BaseException | None = None


class CommandMarkovVectorEnv(MarkovVectorEnv):
    """SuperSuit's ``MarkovVectorEnv`` plus time-out infos, an agent-set check and a command channel."""

    def __getstate__(self) -> dict[str, Any]:
        # Every copy is a cloudpickle clone of one template: a token must never be cloned with it.
        state = self.__dict__.copy()
        state.pop("_token", None)
        state.pop("_pending_reset", None)
        return state

    def _get_token(self) -> str:
        if "_token" not in self.__dict__:
            self._token = uuid.uuid4().hex
        return self._token

    def concat_obs(self, obs_dict: dict) -> np.ndarray:
        missing = [agent for agent in self.par_env.possible_agents if agent not in obs_dict]
        if missing:
            raise AgentSetChangedError(
                f"The environment returned no observation for agents {missing} during an episode. "
                "sb3_mapf needs a constant agent set per episode (agents that are done must stay until "
                "the whole episode ends); agent-dropping envs are not supported."
            )
        return super().concat_obs(obs_dict)

    def reset(self, seed: int | None = None, options: dict | None = None):
        pending = self.__dict__.pop("_pending_reset", None)
        if pending is not None:
            seed = pending["seed"] if seed is None else seed
            options = pending["options"] if options is None else options
        return super().reset(seed=seed, options=options)

    def step(self, actions):
        observations, rews, terms, truncs, infos = super().step(actions)
        # SuperSuit reports dones = terminated | truncated; SB3's buffers need to know which dones are
        # time-outs so that the target still bootstraps through them.
        for i in range(self.num_envs):
            if terms[i] or truncs[i]:
                infos[i]["TimeLimit.truncated"] = bool(truncs[i] and not terms[i])
        if list(self.par_env.agents) != list(self.par_env.possible_agents):
            raise AgentSetChangedError(
                f"The environment's agents changed during an episode: {list(self.par_env.agents)} "
                f"instead of {list(self.par_env.possible_agents)}. Agent-dropping envs are not supported."
            )
        return observations, rews, terms, truncs, infos

    def _target(self, name: str) -> Any:
        """The object that has ``name``: the (maybe wrapped) PettingZoo env, else its unwrapped env."""
        if hasattr(self.par_env, name):
            return self.par_env
        return self.par_env.unwrapped

    def _run(self, command: EnvCommand) -> CommandResult:
        token = self._get_token()
        if command.kind == "token":
            return CommandResult(token, True)
        if command.per_copy is None:
            args, kwargs = command.args, command.kwargs
        elif token in command.per_copy:
            args, kwargs = command.per_copy[token]
        else:
            return CommandResult(token, False)
        try:
            if command.kind == "get":
                value = getattr(self._target(command.name), command.name)
            elif command.kind == "set":
                setattr(self.par_env.unwrapped, command.name, args[0])
                value = None
            elif command.kind == "call":
                value = getattr(self._target(command.name), command.name)(*args, **kwargs)
            elif command.kind == "next_reset":
                self._pending_reset = dict(kwargs)
                value = None
            else:
                raise ValueError(f"unknown command kind {command.kind!r}")
        except Exception as exc:  # sent back and re-raised in the main process
            return CommandResult(token, True, error=exc)
        return CommandResult(token, True, value=value)

    def env_is_wrapped(self, wrapper_class):
        if isinstance(wrapper_class, EnvCommand):
            # one result per slot, as SuperSuit concatenates these lists over copies and workers
            return [self._run(wrapper_class)] * self.num_envs
        return super().env_is_wrapped(wrapper_class)


# --------------------------------------------------------------------------------------------------
# The SB3 side
# --------------------------------------------------------------------------------------------------
