"""Loading a saved MADDPG/MATD3 model with checks that turn bad files into clear errors, and no pickle.

SB3's ``load`` on a truncated zip, a corrupted member or a model for another env fails deep inside
``zipfile``, ``torch.load`` or a ``state_dict`` with a message that names neither the file nor the
cause. :func:`load_model` checks the file first (a readable zip, intact members, the members an SB3
model has) and, given an env, that the model was trained for the env's observation and action
spaces, and raises :class:`ModelFileError` naming the file and what is wrong.

``pretrained:NAME`` in place of a path is a model shipped in the package (:mod:`sb3_mapf.models`),
whose SHA-256 is checked first; :func:`resolve_model_path` is that lookup for callers that need the path.

Nothing here unpickles unless the caller passes ``trust_pickle=True``: the pickled entries of the
zip's ``data`` are rebuilt from the plain description the project's ``save`` writes beside them
(:mod:`sb3_mapf.maddpg.model_file`); a file without one raises :class:`PickleRequiredError`.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.save_util import json_to_data

from sb3_mapf.maddpg.model_file import (
    ModelFileError,
    PickleRequiredError,
    plain_custom_objects,
    read_plain_member,
)

__all__ = ["ModelFileError", "PickleRequiredError", "check_model_file", "load_model", "resolve_model_path"]

#: Members every SB3 model zip has.
REQUIRED_MEMBERS = ("data", "policy.pth")


def resolve_model_path(path: str | Path) -> Path:
    """``path`` as a ``Path``; ``"pretrained:NAME"`` becomes the shipped file, after its SHA-256 check.

    :raises UnknownModelError: (a ValueError) no shipped model of that name; the message lists them
    :raises ModelFileError: the shipped file fails its SHA-256 check
    """
    from sb3_mapf import models

    return models.resolve(path) if models.is_pretrained(path) else Path(path)


def check_model_file(path: str | Path, trust_pickle: bool = False) -> dict[str, Any]:
    """Check that ``path`` is an intact SB3 model zip and return its ``data`` (spaces, hyperparameters).

    Runs nothing from the file: the data's pickled entries come from its plain description.

    :param trust_pickle: unpickle entries the file does not describe (old files; only files you trust)
    :raises FileNotFoundError: when there is no such file
    :raises ModelFileError: for a file that is not a zip (or truncated), a member whose CRC does not
        match (corrupted), missing members, data that cannot be read, a model of another library
    :raises PickleRequiredError: (a ModelFileError) the data can only be read by unpickling
    """
    path = resolve_model_path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model file {str(path)!r} does not exist")
    if not zipfile.is_zipfile(path):
        raise ModelFileError(
            f"{path}: not a model file (not a zip archive: truncated, or not written by model.save)"
        )
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            bad = archive.testzip()  # reads every member and checks its CRC
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as exc:
        raise ModelFileError(f"{path}: damaged model file ({exc})") from None
    if bad is not None:
        raise ModelFileError(f"{path}: damaged model file (member {bad!r} fails its CRC check)")
    missing = [m for m in REQUIRED_MEMBERS if m not in names]
    if missing:
        raise ModelFileError(
            f"{path}: not an SB3 model (no {', '.join(missing)} in the archive; has {names})"
        )
    raw = path.read_bytes()
    objects = plain_custom_objects(raw, str(path), trust_pickle=trust_pickle)
    raw_data, _ = read_plain_member(raw, str(path))
    try:
        # the described entries replace the pickled ones; SB3 unpickles the rest only when trusted
        data = json_to_data(json.dumps(raw_data), custom_objects=objects)
    except Exception as exc:  # noqa: BLE001 - any failure to decode is a damaged file for the user
        raise ModelFileError(f"{path}: cannot read the model's data ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict) or "observation_space" not in data or "action_space" not in data:
        raise ModelFileError(f"{path}: not an SB3 model (its data has no observation/action space)")
    return data


def _check_spaces(path: Path, data: dict[str, Any], env: Any) -> None:
    saved_obs, saved_act = data["observation_space"], data["action_space"]
    obs, act = env.observation_space, env.action_space
    if getattr(saved_obs, "shape", None) != getattr(obs, "shape", None):
        raise ModelFileError(
            f"{path}: the model was trained for observations of shape {saved_obs.shape}, the env gives "
            f"{obs.shape}; use the env the model was trained on (same observation layout)"
        )
    if saved_act != act:
        raise ModelFileError(f"{path}: the model was trained for actions {saved_act}, the env has {act}")


def load_model(
    path: str | Path,
    env: Any = None,
    algo: str | type[BaseAlgorithm] | None = None,
    device: str = "cpu",
    trust_pickle: bool = False,
) -> BaseAlgorithm:
    """Load a MADDPG/MATD3 model after checking the file (and, with ``env``, that it fits the env).

    :param path: the ``.zip`` written by ``model.save``, or ``"pretrained:NAME"`` for a model shipped in
        the package (:mod:`sb3_mapf.models`; its algorithm is the registry's unless ``algo`` says otherwise)
    :param env: optional vec env to attach (spaces and team size are checked)
    :param algo: ``"maddpg"``, ``"matd3"`` or a class; default: the class the file names, else MADDPG (a
        MATD3 file loads with its own hyperparameters either way, as MADDPG is MATD3 configured)
    :param device: torch device
    :param trust_pickle: allow unpickling what the file does not describe as plain data (files of older
        versions; unpickling can run arbitrary code, so only for files you trust)
    :raises FileNotFoundError: no such file
    :raises UnknownModelError: (a ValueError) ``pretrained:NAME`` with an unknown name, listing the names
    :raises ModelFileError: a damaged file (or a shipped one failing its SHA-256), not a model, or a
        model for other spaces
    :raises PickleRequiredError: (a ModelFileError) the file needs unpickling and ``trust_pickle`` is off
    """
    from sb3_mapf import MADDPG, methods, models

    if algo is None and models.is_pretrained(path):
        algo = models.get(str(path)[len(models.PREFIX) :]).algo
    path = resolve_model_path(path)
    data = check_model_file(path, trust_pickle=trust_pickle)
    names = methods.algorithm_names()  # the registry's algorithms (maddpg, matd3)
    if algo is None:
        saved = _saved_algorithm(path).lower()
        cls: type[BaseAlgorithm] = methods.algorithm_class(saved) if saved in names else MADDPG
    elif isinstance(algo, str):
        if algo.lower() not in names:
            raise ValueError(f"unknown algorithm {algo!r}; allowed: {', '.join(names)}")
        cls = methods.algorithm_class(algo.lower())
    else:
        cls = algo
    if env is not None:
        _check_spaces(path, data, env)
    try:
        return cls.load(path, env=env, device=device, trust_pickle=trust_pickle)
    except PickleRequiredError:
        raise
    except (ValueError, KeyError, RuntimeError, TypeError, io.UnsupportedOperation) as exc:
        raise ModelFileError(f"{path}: cannot load as {cls.__name__} ({exc})") from exc


def _saved_algorithm(path: Path) -> str:
    """The algorithm class name recorded in the file's plain member ("" when there is none)."""
    _, plain = read_plain_member(path.read_bytes(), str(path))
    return str((plain or {}).get("algorithm", ""))
