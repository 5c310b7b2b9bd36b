"""``sb3_mapf.load``: one way to load a model: from a run directory, a model file or ``pretrained:NAME``.

Every entry point calls :func:`load`: ``sb3-mapf evaluate`` / ``render`` / ``validate``, the benchmark's
trained models, ``train --resume`` and shipping a run. ``MADDPG.load`` / ``MATD3.load`` (SB3's way,
a path and a class) run the same code, :func:`sb3_mapf.maddpg.model_file.load_archive`.

One load reads the file once: its bytes are read (:func:`~sb3_mapf.maddpg.model_file.read_model_bytes`),
a shipped model's SHA-256 is checked on them, the zip and its members are checked in memory
(:func:`~sb3_mapf.maddpg.model_file.read_archive`) and SB3 gets the same bytes. The file's own record
(the algorithm class name in its plain member ``sb3_mapf.json``) decides the algorithm, not a run's
``config.yaml``; a caller that expects a class (``algorithm=``) gets an error when the file holds
another. Nothing is unpickled unless the caller passes ``trust_pickle=True``.

This module imports torch and SB3 only when a model is loaded: resolving a name
(:func:`find_model`, :func:`trained_config`) is what config validation and ``--help`` need.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from sb3_mapf import models

__all__ = ["CONFIG_FILE", "MODEL_FILE", "find_model", "load", "trained_config"]

#: The model file of a run directory.
MODEL_FILE = "model.zip"
#: The config file beside a run's model (``sb3-mapf train`` writes both).
CONFIG_FILE = "config.yaml"


def find_model(spec: str | os.PathLike[str]) -> Path:
    """The model file that ``spec`` names, without reading it.

    :param spec: ``"pretrained:NAME"`` (the shipped file), a run directory (its ``model.zip``), or a model
        file (``.zip`` is tried when the name has no such suffix, as SB3 does)
    :raises UnknownModelError: (a ValueError) ``pretrained:NAME`` with an unknown name, listing the names
    :raises FileNotFoundError: no such file, naming ``spec`` and what is accepted
    """
    if models.is_pretrained(spec):
        return models.shipped_file(str(spec)[len(models.PREFIX) :])
    path = Path(spec)
    if path.is_dir():
        path = path / MODEL_FILE
    elif not path.is_file() and path.suffix != ".zip":
        path = path.with_name(path.name + ".zip")
    if not path.is_file():
        raise FileNotFoundError(
            f"model file {str(spec)!r} not found; give a model .zip, a run directory with a {MODEL_FILE}, "
            f"or a shipped model: {', '.join(models.PREFIX + n for n in models.names())}"
        )
    return path


def trained_config(spec: str | os.PathLike[str]) -> Path | None:
    """The config the model of ``spec`` was trained with: the shipped model's for ``pretrained:NAME``,
    else the ``config.yaml`` of the model's run directory; ``None`` when there is none (an unknown
    ``pretrained:NAME`` included: loading it reports the names there are).
    """
    if models.is_pretrained(spec):
        name = str(spec)[len(models.PREFIX) :]
        return models.config_path(name) if name in models.names() else None
    path = Path(spec)
    config = (path if path.is_dir() else path.parent) / CONFIG_FILE
    return config if config.is_file() else None


def load(
    spec: str | os.PathLike[str],
    env: Any = None,
    *,
    device: str = "auto",
    trust_pickle: bool = False,
    algorithm: type | None = None,
    acting_only: bool = False,
    **kwargs: Any,
) -> Any:
    """The model of a run directory, a model file or a shipped model, of the class its file records.

    :param spec: ``"pretrained:NAME"`` (a model of :data:`sb3_mapf.models.MODELS`, SHA-256 checked), a
        run directory (its ``model.zip``) or a model file (:func:`find_model`)
    :param env: optional vec env to attach: its observation and action spaces and its team size are
        checked against the model's (to go on training; acting needs no env)
    :param device: torch device
    :param trust_pickle: allow unpickling what the file does not describe as plain data (files of older
        versions; unpickling can run arbitrary code, so only for files you trust)
    :param algorithm: the class the caller expects (``train --resume``: the run's): a file that records
        another is refused; the class of a file without a record. ``None``: the file's record decides
    :param acting_only: a model to act with (evaluate, predict, render): its replay buffer gets one slot
        instead of the size it was trained with, whose joint rows grow with the team, so a model of
        any team loads in little memory; it is not one to go on training
    :param kwargs: further arguments of SB3's ``load`` (``force_reset``, ``custom_objects``, ...)
    :return: a :class:`~sb3_mapf.MADDPG` or :class:`~sb3_mapf.MATD3`, the class the file records (a file
        written before the record existed, which loads only with ``trust_pickle``, loads as
        ``algorithm``, else as MADDPG)
    :raises FileNotFoundError: no such file
    :raises UnknownModelError: (a ValueError) ``pretrained:NAME`` with an unknown name, listing the names
    :raises ModelFileError: (a ValueError) naming the file: damaged (or a shipped one failing its
        SHA-256), not a model of this package, of an unknown class or not ``algorithm``, or not fitting
        ``env``
    :raises PickleRequiredError: (a ModelFileError) the file needs unpickling and ``trust_pickle`` is off
    """
    from sb3_mapf.maddpg.model_file import load_archive, read_archive, read_model_bytes

    raw, name = read_model_bytes(find_model(spec))
    if models.is_pretrained(spec):
        models.check_digest(str(spec)[len(models.PREFIX) :], hashlib.sha256(raw).hexdigest())
    archive = read_archive(raw, name)
    cls = algorithm if algorithm is not None else _recorded_class(archive.algorithm, name)
    if acting_only:
        kwargs["custom_objects"] = {"buffer_size": 1, **(kwargs.get("custom_objects") or {})}
    # load_archive refuses a file whose record names another class than cls
    return load_archive(archive, cls, env, device=device, trust_pickle=trust_pickle, **kwargs)


def _recorded_class(recorded: str | None, name: str) -> type:
    """The class a file's record names (``None``: a file without a record, MADDPG as always)."""
    from sb3_mapf.maddpg import MADDPG, MATD3
    from sb3_mapf.maddpg.model_file import ModelFileError
    from sb3_mapf.untrusted import quote

    known = {cls.__name__: cls for cls in (MADDPG, MATD3)}
    if recorded is None:
        return MADDPG
    if recorded not in known:
        raise ModelFileError(
            f"{name}: the file holds a {quote(recorded)} model; sb3_mapf.load knows {', '.join(known)} (a "
            "subclass of them loads with its own class: its .load(path))"
        )
    return known[recorded]
