"""What a resumed run needs besides the model and the buffer: RNG states and the env copies' states.

Everything is captured as plain data (:mod:`sb3_mapf.plain_data`) and written as one ``.npz``, so
reading it back runs no code:

* the global RNGs of ``random``, ``numpy``, ``torch`` (CPU and CUDA) and the model's spaces' RNGs;
* every env copy mid-episode: the PettingZoo env's ``__dict__`` (for ``mapf_v0``: the world's
  positions, targets and counters, the map, its episode RNG, a pending curriculum change), read and
  written through the vec env's ``get_attr`` / ``set_attr`` channel (which also reaches SuperSuit
  worker processes), and VecMonitor's running returns and lengths.

An env whose state holds something that is not plain data (a render window, a custom env's own
classes or handles) is not captured: :func:`capture_env_state` warns and returns ``None``, and a
resumed run starts new episodes with the buffer's open episodes ended as time-outs
(``JointReplayBuffer.truncate_last_trajectory``).
"""

from __future__ import annotations

import random
import warnings
from typing import Any, BinaryIO

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor

from sb3_mapf.envs import STATE_CLASSES
from sb3_mapf.plain_data import PlainDataError, decode, encode
from sb3_mapf.plain_npz import read_npz, write_npz

__all__ = [
    "EnvStateMismatch",
    "capture_env_state",
    "capture_rng_state",
    "read_state",
    "restore_env_state",
    "restore_rng_state",
    "write_state",
]

STATE_FORMAT = 1


class EnvStateMismatch(ValueError):
    """The saved env state is for another number of env copies than the env it is restored into."""


def capture_rng_state(model: BaseAlgorithm | None = None) -> dict[str, Any]:
    """States of the global RNGs of ``random``, ``numpy``, ``torch`` (+ CUDA) and of the model's spaces."""
    state: dict[str, Any] = {
        "python": random.getstate(),
        "numpy": np.random.get_state(),  # noqa: NPY002 - SB3 and our algorithms draw from the global RNG
        "torch": th.get_rng_state(),
    }
    if th.cuda.is_available():
        state["torch_cuda"] = th.cuda.get_rng_state_all()
    if model is not None:
        for name in ("action_space", "observation_space"):
            space = getattr(model, name, None)
            rng = getattr(space, "_np_random", None)
            if rng is not None:
                state[name] = rng.bit_generator.state
    return state


def restore_rng_state(state: dict[str, Any], model: BaseAlgorithm | None = None) -> None:
    """Inverse of :func:`capture_rng_state`."""
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])  # noqa: NPY002
    th.set_rng_state(state["torch"])
    if "torch_cuda" in state and th.cuda.is_available():
        th.cuda.set_rng_state_all(state["torch_cuda"])
    if model is not None:
        for name in ("action_space", "observation_space"):
            space = getattr(model, name, None)
            if name in state and space is not None:
                space.seed(0)  # creates the generator, whose state is then replaced
                space._np_random.bit_generator.state = state[name]


def _unwrap(venv: VecEnv, cls: type) -> Any:
    env: Any = venv
    while True:
        if isinstance(env, cls):
            return env
        if not isinstance(env, VecEnvWrapper):
            return None
        env = env.venv


def _copy_slots(venv: VecEnv) -> list[int] | None:
    """The first slot of every env copy (one PettingZoo env per copy), or ``None`` for other vec envs."""
    try:
        n_agents = int(venv.n_agents)  # VecEnvWrapper.__getattr__ looks through the wrappers
    except (AttributeError, TypeError):
        return None
    return list(range(0, venv.num_envs, n_agents))


def capture_env_state(venv: VecEnv) -> dict[str, Any] | None:
    """The state of every env copy (the PettingZoo env's ``__dict__``) and VecMonitor's counters.

    :return: ``None`` when a copy's state cannot be read or is not plain data (resume then starts
        new episodes)
    """
    slots = _copy_slots(venv)
    if slots is None:
        return None
    try:
        copies = list(venv.get_attr("__dict__", indices=slots))
        encode(copies, classes=STATE_CLASSES)  # fails here, not later inside the checkpoint write
    except Exception as exc:  # noqa: BLE001 - any env whose state cannot be stored falls back to new episodes
        warnings.warn(
            f"the env state cannot be saved as plain data ({type(exc).__name__}: {exc}); a resumed run "
            "starts new episodes",
            stacklevel=3,
        )
        return None
    out: dict[str, Any] = {"slots": slots, "copies": copies}
    monitor = _unwrap(venv, VecMonitor)
    if monitor is not None:
        out["monitor"] = {
            "episode_returns": monitor.episode_returns.copy(),
            "episode_lengths": monitor.episode_lengths.copy(),
            "episode_count": monitor.episode_count,
        }
    return out


def restore_env_state(venv: VecEnv, state: dict[str, Any] | None) -> bool:
    """Put the env copies back into the saved state. ``False`` (nothing changed) when there is none.

    :raises EnvStateMismatch: when the vec env has a different number of copies than the saved one
    """
    if state is None:
        return False
    slots = _copy_slots(venv)
    if slots != list(state["slots"]):
        raise EnvStateMismatch(
            f"the checkpoint holds {len(state['slots'])} env copies at slots {state['slots']}, the env has "
            f"{len(slots or [])}; resume with the run's own config (train.n_envs, env.n_agents)"
        )
    for slot, copy in zip(slots, state["copies"], strict=True):
        venv.set_attr("__dict__", copy, indices=[slot])
    monitor = _unwrap(venv, VecMonitor)
    if monitor is not None and "monitor" in state:
        monitor.episode_returns = np.array(state["monitor"]["episode_returns"])
        monitor.episode_lengths = np.array(state["monitor"]["episode_lengths"])
        monitor.episode_count = int(state["monitor"]["episode_count"])
    return True


def write_state(file: BinaryIO, state: dict[str, Any]) -> None:
    """Write a resume state (RNGs, env copies, callback states, ...) as a plain-data ``.npz``."""
    tree, arrays = encode(state, classes=STATE_CLASSES)
    write_npz(file, {"format": STATE_FORMAT, "state": tree}, arrays)


def read_state(file: Any) -> dict[str, Any]:
    """Read what :func:`write_state` wrote (``np.load(allow_pickle=False)``; nothing in it can run).

    :raises PlainDataError: for a file that is not such a state
    """
    tree, arrays = read_npz(file)
    if not isinstance(tree, dict) or tree.get("format") != STATE_FORMAT:
        raise PlainDataError(f"not a resume state of format {STATE_FORMAT}")
    state = decode(tree["state"], arrays, classes=STATE_CLASSES)
    if not isinstance(state, dict):
        raise PlainDataError("the resume state is not a mapping")
    return state
