"""Saving and loading a MADDPG/MATD3 model and its replay buffer: the methods, over the file format of
:mod:`sb3_mapf.maddpg.model_file` (one read of a file, no unpickling unless the caller trusts it).

:class:`PersistenceMixin` comes before SB3's ``OffPolicyAlgorithm`` in the algorithm's bases, so its
``save``/``load`` wrap SB3's own (``super()``) instead of re-implementing them.
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import torch as th
from stable_baselines3.common.type_aliases import GymEnv

from sb3_mapf.maddpg.buffers import JointReplayBuffer
from sb3_mapf.maddpg.model_file import (
    EXCLUDED_ATTRIBUTES,
    TORCH_MEMBERS,
    TRUST_HINT,
    PickleRequiredError,
    load_archive,
    read_archive,
    read_model_bytes,
    write_model_zip,
)

__all__ = ["PersistenceMixin", "read_replay_buffer"]

SelfModel = TypeVar("SelfModel", bound="PersistenceMixin")


class PersistenceMixin:
    """``save``/``load`` of the model file and ``save_replay_buffer``/``load_replay_buffer``."""

    n_agents: int | None
    device: th.device
    replay_buffer: Any

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), *EXCLUDED_ATTRIBUTES]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return list(TORCH_MEMBERS), []

    def save(self, path: Any, exclude: Any = None, include: Any = None) -> None:
        """SB3's zip plus ``sb3_mapf.json``, a plain description of the entries SB3 pickles, so that
        :meth:`load` never needs to unpickle a file this method wrote."""
        write_model_zip(
            self, path, lambda buffer: super(PersistenceMixin, self).save(buffer, exclude, include)
        )

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfModel],
        path: Any,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        trust_pickle: bool = False,
        **kwargs: Any,
    ) -> SelfModel:
        """SB3's ``load`` without unpickling (:func:`sb3_mapf.maddpg.model_file.load_archive`, which
        :func:`sb3_mapf.load` runs too): the file is read once, the pickled ``data`` entries are rebuilt
        from ``sb3_mapf.json``, and the file must hold a model of this class.

        :param trust_pickle: let SB3 unpickle the entries the file does not describe (files of older
            versions or other code; unpickling can run arbitrary code: only for files you trust)
        :raises PickleRequiredError: (a ``ValueError``) the file needs unpickling and ``trust_pickle`` is off
        :raises ModelFileError: (a ``ValueError``) naming the file: damaged, of another class, or not
            fitting ``env``
        """
        return load_archive(
            read_archive(*read_model_bytes(path)),
            cls,
            env,
            device=device,
            trust_pickle=trust_pickle,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
        )

    def save_replay_buffer(self, path: Any) -> None:
        """Save the replay buffer as an ``.npz`` that holds no code (:meth:`JointReplayBuffer.save`)."""
        self.replay_buffer.save(path)

    def load_replay_buffer(
        self, path: Any, truncate_last_traj: bool = True, trust_pickle: bool = False
    ) -> None:
        """Load a buffer written by :meth:`save_replay_buffer` (or, with ``trust_pickle``, an old pickle;
        :func:`sb3_mapf.maddpg.model_file.read_replay_buffer`).

        :param truncate_last_traj: SB3's option for HER buffers; a JointReplayBuffer is loaded as it was
            saved (call ``replay_buffer.truncate_last_trajectory()`` when the env starts new episodes)
        :param trust_pickle: also accept a pickled buffer (SB3's format, which can run code when loaded)
        """

        def load_pickled(file: Path) -> Any:
            super(PersistenceMixin, self).load_replay_buffer(file, truncate_last_traj)
            return self.replay_buffer

        self.replay_buffer = read_replay_buffer(path, self.n_agents, self.device, trust_pickle, load_pickled)


def read_replay_buffer(
    path: Any, n_agents: int, device: th.device | str, trust_pickle: bool, load_pickled: Callable[[Path], Any]
) -> JointReplayBuffer:
    """A replay buffer written by ``save_replay_buffer`` (an ``.npz`` that holds no code), or, with
    ``trust_pickle``, an SB3 pickle read by ``load_pickled``.

    :param path: the file (``.npz`` or ``.pkl`` tried when it has no suffix), or an open binary file
    :param n_agents: the model's agents per env copy: the buffer must have as many
    :param load_pickled: SB3's ``load_replay_buffer`` of the model, returning the buffer it set
    :raises PickleRequiredError: a pickled file without ``trust_pickle``
    :raises ValueError: naming the file, for one that is not a JointReplayBuffer of ``n_agents`` agents
    """
    file = _buffer_file(path)
    if isinstance(file, Path) and file.is_file() and not zipfile.is_zipfile(file):
        if not trust_pickle:
            raise PickleRequiredError(f"{file}: not an .npz replay buffer but a pickle; {TRUST_HINT}")
        buffer = load_pickled(file)
    else:
        buffer = JointReplayBuffer.load(file, device=device)
    if not isinstance(buffer, JointReplayBuffer) or buffer.n_agents != n_agents:
        raise ValueError(f"the replay buffer in {path} is not a JointReplayBuffer of {n_agents} agents")
    return buffer


def _buffer_file(path: Any) -> Any:
    """The file a buffer ``path`` names: as given, else with ``.npz`` (ours) or ``.pkl`` (SB3's) added."""
    if not isinstance(path, str | Path):
        return path
    for candidate in (Path(path), Path(f"{path}.npz"), Path(f"{path}.pkl")):
        if candidate.exists():
            return candidate
    return Path(path)
