"""The model zip without pickle: what ``MATD3.save`` adds to SB3's zip, and what ``MATD3.load`` reads instead.

SB3 writes a model's attributes into the zip's ``data`` JSON; those that are not JSON (spaces, the
policy class, schedules, ``train_freq``, ``_last_obs``, the episode-statistics deques, an action noise,
``policy_kwargs`` holding a class, ...) become base64 **cloudpickle** entries, and unpickling them runs
whatever code the file names. So:

* **saving** adds a member ``sb3_mapf.json`` that describes every such entry as plain data
  (:mod:`sb3_mapf.plain_data`: a ``Box`` as its low/high/dtype, ``Discrete`` as ``n``, arrays as
  numbers, classes by name, restricted to ``torch.nn.Module`` / optimizer / buffer classes of
  ``sb3_mapf``, ``torch`` and ``stable_baselines3``), plus the algorithm's class name;
* **loading** reads ``data`` as plain JSON first, rebuilds every pickled entry from that member and
  hands the results to SB3's ``custom_objects``, which SB3 uses *instead of* unpickling the entry
  (``save_util.json_to_data``); tensors are read by SB3 with ``torch.load(weights_only=True)``. An
  entry that is pickled and not described (a file from an older version or another program) is
  refused with :class:`PickleRequiredError` naming the file and the entries, unless the caller
  opts in with ``trust_pickle=True`` (CLI ``--trust-pickle``).
"""

from __future__ import annotations

import io
import json
import pathlib
import warnings
import zipfile
from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.noise import (
    NormalActionNoise,
    OrnsteinUhlenbeckActionNoise,
    VectorizedActionNoise,
)
from stable_baselines3.common.save_util import open_path
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

from sb3_mapf.plain_data import LIBRARY_CLASSES, PlainDataError, decode, encode
from sb3_mapf.untrusted import MAX_MODEL_FILE_BYTES, UntrustedFileError, check_zip_members, quote

__all__ = [
    "PLAIN_MEMBER",
    "ModelFileError",
    "PickleRequiredError",
    "pickled_entries",
    "plain_custom_objects",
    "read_model_bytes",
    "read_plain_member",
    "write_model_zip",
]

#: The zip member with the plain description of the pickled ``data`` entries.
PLAIN_MEMBER = "sb3_mapf.json"
FORMAT = 1
TRUST_HINT = (
    "unpickling can run arbitrary code; if you trust where the file comes from, load it with "
    "trust_pickle=True (CLI: --trust-pickle), and save it again to get a file that loads without"
)


def _model_classes() -> dict[str, type]:
    from sb3_mapf.maddpg.buffers import JointReplayBuffer
    from sb3_mapf.maddpg.policies import IndependentPolicy, KNearestPolicy, MATD3Policy

    return {
        **LIBRARY_CLASSES,
        "sb3_mapf.maddpg.policies:MATD3Policy": MATD3Policy,
        "sb3_mapf.maddpg.policies:IndependentPolicy": IndependentPolicy,
        "sb3_mapf.maddpg.policies:KNearestPolicy": KNearestPolicy,
        "sb3_mapf.maddpg.buffers:JointReplayBuffer": JointReplayBuffer,
    }


#: The classes a model file may name (policy, buffer, activation and optimizer classes), by their
#: names in the file: an explicit table matched by identity, so that a file names nothing else and
#: loading imports nothing. A class that moves keeps its name here.
MODEL_CLASSES: dict[str, type] = _model_classes()


class ModelFileError(ValueError):
    """A model file is missing, damaged, not an sb3-mapf model, or does not fit the env."""


class PickleRequiredError(ModelFileError):
    """A model (or checkpoint) file can only be read by unpickling parts of it, and nobody opted in."""


# --------------------------------------------------------------------------- SB3 kinds


def _hook(value: Any) -> dict[str, Any] | None:
    """Plain nodes for the SB3 objects a model's attributes hold (see :func:`_hooks` for the way back)."""
    if isinstance(value, TrainFreq):
        return {"$": "train_freq", "n": int(value.frequency), "unit": TrainFrequencyUnit(value.unit).value}
    if isinstance(value, FloatSchedule):
        inner = _hook(value.value_schedule)
        return None if inner is None else {"$": "schedule", "kind": "float", "v": inner}
    if isinstance(value, ConstantSchedule) and isinstance(value.val, int | float):
        return {"$": "schedule", "kind": "constant", "val": float(value.val)}
    if isinstance(value, LinearSchedule):
        args = (value.start, value.end, value.end_fraction)
        if all(isinstance(v, int | float) for v in args):
            return {"$": "schedule", "kind": "linear", "args": [float(v) for v in args]}
        return None
    if type(value) is NormalActionNoise:
        return {"$": "noise", "kind": "normal", "mean": _arr(value._mu), "sigma": _arr(value._sigma),
                "dtype": np.dtype(value._dtype).str}  # fmt: skip
    if type(value) is OrnsteinUhlenbeckActionNoise:
        initial = None if value.initial_noise is None else _arr(value.initial_noise)
        return {"$": "noise", "kind": "ou", "mean": _arr(value._mu), "sigma": _arr(value._sigma),
                "theta": float(value._theta), "dt": float(value._dt), "initial": initial,
                "prev": _arr(value.noise_prev), "dtype": np.dtype(value._dtype).str}  # fmt: skip
    if type(value) is VectorizedActionNoise:
        parts = [_hook(value.base_noise), *(_hook(n) for n in value.noises)]
        if any(p is None for p in parts):
            return None
        return {"$": "noise", "kind": "vectorized", "base": parts[0], "noises": parts[1:]}
    return None


def _arr(value: Any) -> dict[str, Any]:
    tree, _ = encode(np.asarray(value), inline_arrays=True)
    return tree


def _schedule(node: dict[str, Any], dec: Callable[[Any], Any]) -> Any:
    kind = node["kind"]
    if kind == "float":
        return FloatSchedule(dec(node["v"]))
    if kind == "constant":
        return ConstantSchedule(float(node["val"]))
    if kind == "linear":
        return LinearSchedule(*(float(v) for v in node["args"]))
    raise PlainDataError(f"unknown schedule {kind!r}")


def _noise(node: dict[str, Any], dec: Callable[[Any], Any]) -> Any:
    kind = node["kind"]
    if kind == "vectorized":
        noise = VectorizedActionNoise(_noise(node["base"], dec), len(node["noises"]))
        noise._noises = [_noise(n, dec) for n in node["noises"]]  # the setter would reset them
        return noise
    dtype = np.dtype(node["dtype"])
    if dtype.kind != "f":
        raise PlainDataError(f"action noise dtype {dtype}")
    if kind == "normal":
        return NormalActionNoise(dec(node["mean"]), dec(node["sigma"]), dtype=dtype)
    if kind == "ou":
        initial = None if node["initial"] is None else dec(node["initial"])
        noise = OrnsteinUhlenbeckActionNoise(
            dec(node["mean"]), dec(node["sigma"]), float(node["theta"]), float(node["dt"]), initial, dtype
        )
        noise.noise_prev = dec(node["prev"])
        return noise
    raise PlainDataError(f"unknown action noise {kind!r}")


def _train_freq(node: dict[str, Any], dec: Callable[[Any], Any]) -> TrainFreq:
    return TrainFreq(int(node["n"]), TrainFrequencyUnit(str(node["unit"])))


HOOKS = {"train_freq": _train_freq, "schedule": _schedule, "noise": _noise}


# --------------------------------------------------------------------------- reading the zip


def read_model_bytes(path: str | pathlib.Path | io.BufferedIOBase) -> tuple[bytes, str]:
    """The bytes of a model file and a name for messages (a path without ``.zip`` tries ``.zip``, as SB3).

    :raises ModelFileError: for a file larger than :data:`~sb3_mapf.untrusted.MAX_MODEL_FILE_BYTES`
    """
    own = isinstance(path, str | pathlib.Path)
    file = open_path(path, "r", verbose=0, suffix="zip") if own else path
    name = str(getattr(file, "name", path if own else "<model file>"))
    try:
        chunks, size = [], 0
        while size <= MAX_MODEL_FILE_BYTES:  # in chunks: read(n) would allocate n bytes up front
            chunk = file.read(2**24)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    finally:
        if own:
            file.close()
    if size > MAX_MODEL_FILE_BYTES:
        raise ModelFileError(f"{name}: larger than the {MAX_MODEL_FILE_BYTES} bytes a model file may have")
    return b"".join(chunks), name


def _data_json(archive: zipfile.ZipFile, name: str) -> dict[str, Any]:
    try:
        data = json.loads(archive.read("data").decode())
    except KeyError:
        raise ModelFileError(f"{name}: not an SB3 model (no 'data' in the archive)") from None
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise ModelFileError(f"{name}: the model's 'data' is not JSON ({type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise ModelFileError(f"{name}: the model's 'data' is not a JSON object")
    return data


def pickled_entries(data: dict[str, Any]) -> list[str]:
    """The keys of a ``data`` JSON whose values SB3 would unpickle."""
    return [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]


def read_plain_member(raw: bytes, name: str) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The ``data`` JSON (pickled entries left as they are: base64 text) and the plain member, if any."""
    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as archive:
            check_zip_members(archive, name, json_members=("data", PLAIN_MEMBER))
            data = _data_json(archive, name)
            member = archive.read(PLAIN_MEMBER) if PLAIN_MEMBER in archive.namelist() else None
    except UntrustedFileError as exc:
        raise ModelFileError(str(exc)) from None
    except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError) as exc:
        raise ModelFileError(f"{name}: not a model file ({quote(str(exc))})") from None
    if member is None:
        return data, None
    try:
        plain = json.loads(member.decode())
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise ModelFileError(f"{name}: unreadable {PLAIN_MEMBER} ({type(exc).__name__})") from None
    if (
        not isinstance(plain, dict)
        or plain.get("format") != FORMAT
        or not isinstance(plain.get("entries"), dict)
    ):
        raise ModelFileError(f"{name}: {PLAIN_MEMBER} is not format {FORMAT} of this version")
    return data, plain


def _foreign_policy(data: dict[str, Any]) -> str | None:
    """The policy's module path for a file whose policy class is not from ``sb3_mapf`` (SB3 stores its
    ``__module__`` as plain text beside the pickle), else ``None``."""
    entry = data.get("policy_class")
    module = entry.get("__module__") if isinstance(entry, dict) else None
    if isinstance(module, str) and not (module == "sb3_mapf" or module.startswith("sb3_mapf.")):
        return module
    return None


def plain_custom_objects(
    raw: bytes, name: str, trust_pickle: bool = False, given: dict[str, Any] | None = None
) -> dict[str, Any]:
    """SB3 ``custom_objects`` replacing every pickled entry of the model's ``data``, rebuilt from plain data.

    :param raw: the zip's bytes (:func:`read_model_bytes`)
    :param name: the file's name for messages
    :param trust_pickle: allow entries that have no plain description to be unpickled by SB3
    :param given: the caller's own ``custom_objects`` (they win, and count as described)
    :raises PickleRequiredError: a pickled entry has no plain description and ``trust_pickle`` is off
    :raises ModelFileError: not an sb3-mapf model, or an unreadable description
    """
    data, plain = read_plain_member(raw, name)
    pickled = pickled_entries(data)
    objects: dict[str, Any] = {}
    if plain is None:
        foreign = _foreign_policy(data)
        if foreign is not None:
            raise ModelFileError(
                f"{name}: not a MADDPG/MATD3 model of sb3-mapf (its policy class comes from {foreign!r}: "
                "a model of another algorithm or library)"
            )
    else:
        for key in pickled:
            if key in plain["entries"]:
                try:
                    objects[key] = decode(plain["entries"][key], hooks=HOOKS, references=MODEL_CLASSES)
                except PlainDataError as exc:
                    raise ModelFileError(f"{name}: entry {key!r} of {PLAIN_MEMBER}: {exc}") from None
    objects.update(given or {})
    missing = [key for key in pickled if key not in objects]
    if missing and not trust_pickle:
        where = "it has no " + PLAIN_MEMBER if plain is None else f"{PLAIN_MEMBER} does not describe them"
        raise PickleRequiredError(
            f"{name}: loading needs to unpickle the data entries {', '.join(missing)} ({where}: written by "
            f"an older sb3-mapf or other code); {TRUST_HINT}"
        )
    return objects


# --------------------------------------------------------------------------- writing the zip


def describe(model: Any, keys: list[str]) -> dict[str, Any]:
    """The plain member for a model whose ``data`` pickles ``keys`` (attributes of the model)."""
    entries: dict[str, Any] = {}
    undescribed: dict[str, str] = {}
    for key in keys:
        value = model.__dict__.get(key)
        try:
            entries[key], _ = encode(value, inline_arrays=True, hook=_hook, references=MODEL_CLASSES)
        except PlainDataError as exc:
            undescribed[key] = str(exc)
    if undescribed:
        warnings.warn(
            f"model.save: {', '.join(undescribed)} cannot be stored as plain data "
            f"({'; '.join(undescribed.values())}); loading the file will need trust_pickle=True",
            stacklevel=3,
        )
    return {
        "format": FORMAT,
        "algorithm": type(model).__name__,
        "entries": entries,
        "undescribed": undescribed,
    }


def write_model_zip(
    model: Any, path: str | pathlib.Path | io.BufferedIOBase, base_save: Callable[[io.BytesIO], None]
) -> None:
    """SB3's zip (written by ``base_save``) plus :data:`PLAIN_MEMBER`, to ``path`` (``.zip`` added
    when missing, as SB3 does).
    """
    buffer = io.BytesIO()
    base_save(buffer)
    with zipfile.ZipFile(buffer, "a") as archive:
        data = json.loads(archive.read("data").decode())
        member = describe(model, pickled_entries(data))
        archive.writestr(PLAIN_MEMBER, json.dumps(member, indent=1))
    file = open_path(path, "w", verbose=0, suffix="zip")
    try:
        file.write(buffer.getvalue())
    finally:
        if isinstance(path, str | pathlib.Path):
            file.close()
