"""Loading a saved MADDPG/MATD3 model with checks that turn bad files into clear errors.

SB3's ``load`` on a truncated zip, a corrupted member or a model for another env fails deep inside
``zipfile``, ``torch.load`` or a ``state_dict`` with a message that names neither the file nor the
cause. :func:`load_model` checks the file first (a readable zip, intact members, the members an SB3
model has) and, given an env, that the model was trained for the env's observation and action
spaces, and raises :class:`ModelFileError` naming the file and what is wrong.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.save_util import load_from_zip_file

__all__ = ["ModelFileError", "check_model_file", "load_model"]

#: Members every SB3 model zip has.
REQUIRED_MEMBERS = ("data", "policy.pth")


class ModelFileError(ValueError):
    """A model file is missing, damaged, not an SB3 model, or does not fit the env."""


def check_model_file(path: str | Path) -> dict[str, Any]:
    """Check that ``path`` is an intact SB3 model zip and return its ``data`` (spaces, hyperparameters).

    :raises FileNotFoundError: when there is no such file
    :raises ModelFileError: for a file that is not a zip (or truncated), a member whose CRC does not
        match (corrupted), missing members, or data that cannot be read
    """
    path = Path(path)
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
    try:
        data, _, _ = load_from_zip_file(path, load_data=True, device="cpu")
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
    path: str | Path, env: Any = None, algo: str | type[BaseAlgorithm] | None = None, device: str = "cpu"
) -> BaseAlgorithm:
    """Load a MADDPG/MATD3 model after checking the file (and, with ``env``, that it fits the env).

    :param path: the ``.zip`` written by ``model.save``
    :param env: optional vec env to attach (spaces and team size are checked)
    :param algo: ``"maddpg"``, ``"matd3"`` or a class; default MADDPG (a MATD3 file loads with its
        own hyperparameters either way, as MADDPG is MATD3 configured)
    :param device: torch device
    :raises FileNotFoundError: no such file
    :raises ModelFileError: a damaged file, not a model, or a model for other spaces
    """
    from sb3_mapf import MADDPG, MATD3

    path = Path(path)
    data = check_model_file(path)
    classes: dict[str, type[BaseAlgorithm]] = {"maddpg": MADDPG, "matd3": MATD3}
    if algo is None:
        cls: type[BaseAlgorithm] = MADDPG
    elif isinstance(algo, str):
        if algo.lower() not in classes:
            raise ValueError(f"unknown algorithm {algo!r}; allowed: {', '.join(classes)}")
        cls = classes[algo.lower()]
    else:
        cls = algo
    if env is not None:
        _check_spaces(path, data, env)
    try:
        return cls.load(path, env=env, device=device)
    except (ValueError, KeyError, RuntimeError, TypeError, io.UnsupportedOperation) as exc:
        raise ModelFileError(f"{path}: cannot load as {cls.__name__} ({exc})") from exc
