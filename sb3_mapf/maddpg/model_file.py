"""The model file of MADDPG/MATD3, in one place: what ``save`` writes, how a file is read, checked and
loaded without pickle. ``MATD3.save``/``load`` and :func:`sb3_mapf.load`
call the functions here (the methods themselves: :mod:`sb3_mapf.maddpg.persistence`).

SB3 writes a model's attributes into the zip's ``data`` JSON; those that are not JSON (spaces, the
policy class, schedules, ``train_freq``, ``_last_obs``, the episode-statistics deques, an action noise,
``policy_kwargs`` holding a class, ...) become base64 **cloudpickle** entries, and unpickling them runs
whatever code the file names. So:

* **saving** adds a member ``sb3_mapf.json`` that describes every such entry as plain data
  (:mod:`sb3_mapf.plain_data`: a ``Box`` as its low/high/dtype, ``Discrete`` as ``n``, arrays as
  numbers, classes by name, restricted to ``torch.nn.Module`` / optimizer / buffer classes of
  ``sb3_mapf``, ``torch`` and ``stable_baselines3``), plus the algorithm's class name (the file's
  record of what it holds: the loaders take the class from it);
* **loading** reads the file's bytes once (:func:`read_model_bytes`), checks the zip and reads its
  members from memory (:func:`read_archive`, the one place members are read), rebuilds every pickled
  entry from the plain member and hands the results to SB3's ``custom_objects``, which SB3 uses
  *instead of* unpickling the entry (``save_util.json_to_data``), with the same bytes
  (:func:`load_archive`); tensors are read by SB3 with ``torch.load(weights_only=True)``. An entry that
  is pickled and not described (a file from an older version or another program) is refused with
  :class:`PickleRequiredError` naming the file and the entries, unless the caller opts in with
  ``trust_pickle=True`` (CLI ``--trust-pickle``).
"""

from __future__ import annotations

import io
import json
import pathlib
import pickle
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.save_util import json_to_data, open_path

from sb3_mapf.maddpg.sb3_kinds import HOOKS, encode_hook
from sb3_mapf.plain_data import LIBRARY_CLASSES, PlainDataError, decode, encode
from sb3_mapf.untrusted import MAX_MODEL_FILE_BYTES, UntrustedFileError, check_zip_members, quote

__all__ = [
    "EXCLUDED_ATTRIBUTES",
    "PLAIN_MEMBER",
    "REQUIRED_MEMBERS",
    "TORCH_MEMBERS",
    "ModelArchive",
    "ModelFileError",
    "PickleRequiredError",
    "load_archive",
    "pickled_entries",
    "plain_custom_objects",
    "read_archive",
    "read_model_bytes",
    "write_model_zip",
]

#: The zip member with the plain description of the pickled ``data`` entries.
PLAIN_MEMBER = "sb3_mapf.json"
#: Members every SB3 model zip has.
REQUIRED_MEMBERS = ("data", "policy.pth")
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


# --------------------------------------------------------------------------- reading the zip


def read_model_bytes(path: str | pathlib.Path | io.BufferedIOBase) -> tuple[bytes, str]:
    """The bytes of a model file and a name for messages (a path without ``.zip`` tries ``.zip``, as SB3).

    The one read of a model file: everything after it (the checks, SB3's ``load``) works on these bytes.

    :raises FileNotFoundError: naming the file, when there is none
    :raises ModelFileError: for a file larger than :data:`~sb3_mapf.untrusted.MAX_MODEL_FILE_BYTES`
    """
    own = isinstance(path, str | pathlib.Path)
    if own:
        try:
            file = open_path(path, "r", verbose=0, suffix="zip")
        except FileNotFoundError:
            raise FileNotFoundError(f"model file {str(path)!r} does not exist") from None
    else:
        file = path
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


@dataclass(frozen=True)
class ModelArchive:
    """A model zip in memory, checked (:func:`read_archive`): what loading it needs, read once.

    :param raw: the zip's bytes, handed to SB3's ``load`` as they are
    :param name: the file's name for messages
    :param data: the ``data`` JSON, its pickled entries left as they are (base64 text, never unpickled here)
    :param plain: the plain member :data:`PLAIN_MEMBER`, or ``None`` for a file without one
    """

    raw: bytes
    name: str
    data: dict[str, Any]
    plain: dict[str, Any] | None

    @property
    def algorithm(self) -> str | None:
        """The algorithm class name the file records (``"MADDPG"``, ``"MATD3"``), ``None`` when it has no
        plain member (a file of an older version)."""
        return None if self.plain is None else str(self.plain.get("algorithm", "")) or None


def read_archive(raw: bytes, name: str) -> ModelArchive:
    """Check the bytes of a model file and read its members: the one place the zip's members are read.

    :param raw: the file's bytes (:func:`read_model_bytes`)
    :param name: the file's name for messages
    :raises ModelFileError: naming the file, for bytes that are not a zip (or a truncated one), a member
        whose CRC does not match (corrupted), missing members, a ``data`` or plain member that is not JSON
    """
    try:
        archive = zipfile.ZipFile(io.BytesIO(raw))
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise ModelFileError(
            f"{name}: not a model file (not a zip archive: truncated, or not written by model.save; "
            f"{quote(str(exc))})"
        ) from None
    with archive:
        try:
            # the declared sizes first: testzip and read decompress, a zip bomb must not get that far
            check_zip_members(archive, name, json_members=("data", PLAIN_MEMBER))
            names = archive.namelist()
            bad = archive.testzip()  # reads every member and checks its CRC
            content = archive.read("data") if "data" in names else None
            member = archive.read(PLAIN_MEMBER) if PLAIN_MEMBER in names else None
        except UntrustedFileError as exc:
            raise ModelFileError(str(exc)) from None
        except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as exc:
            # a bad CRC or header (BadZipFile), a truncated member (EOFError, OSError), a member in a
            # compression method zipfile does not read (NotImplementedError)
            raise ModelFileError(f"{name}: damaged model file ({quote(str(exc))})") from None
    if bad is not None:
        raise ModelFileError(f"{name}: damaged model file (member {quote(bad)} fails its CRC check)")
    missing = [m for m in REQUIRED_MEMBERS if m not in names]
    if missing or content is None:
        raise ModelFileError(
            f"{name}: not an SB3 model (no {', '.join(missing)} in the archive; has {quote(names)})"
        )
    data = _data_json(content, name)
    return ModelArchive(raw, name, data, None if member is None else _plain_json(member, name))


def _data_json(content: bytes, name: str) -> dict[str, Any]:
    try:
        data = json.loads(content.decode())
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise ModelFileError(f"{name}: the model's 'data' is not JSON ({type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise ModelFileError(f"{name}: the model's 'data' is not a JSON object")
    return data


def _plain_json(member: bytes, name: str) -> dict[str, Any]:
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
    return plain


def pickled_entries(data: dict[str, Any]) -> list[str]:
    """The keys of a ``data`` JSON whose values SB3 would unpickle."""
    return [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]


def _foreign_policy(data: dict[str, Any]) -> str | None:
    """The policy's module path for a file whose policy class is not from ``sb3_mapf`` (SB3 stores its
    ``__module__`` as plain text beside the pickle), else ``None``."""
    entry = data.get("policy_class")
    module = entry.get("__module__") if isinstance(entry, dict) else None
    if isinstance(module, str) and not (module == "sb3_mapf" or module.startswith("sb3_mapf.")):
        return module
    return None


def plain_custom_objects(
    archive: ModelArchive, trust_pickle: bool = False, given: dict[str, Any] | None = None
) -> dict[str, Any]:
    """SB3 ``custom_objects`` replacing every pickled entry of the model's ``data``, rebuilt from plain data.

    :param archive: the checked file (:func:`read_archive`)
    :param trust_pickle: allow entries that have no plain description to be unpickled by SB3
    :param given: the caller's own ``custom_objects`` (they win, and count as described)
    :raises PickleRequiredError: a pickled entry has no plain description and ``trust_pickle`` is off
    :raises ModelFileError: not an sb3-mapf model, or an unreadable description
    """
    name, data, plain = archive.name, archive.data, archive.plain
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


# --------------------------------------------------------------------------- loading


def load_archive(
    archive: ModelArchive,
    cls: type[BaseAlgorithm],
    env: Any = None,
    *,
    device: th.device | str = "auto",
    trust_pickle: bool = False,
    custom_objects: dict[str, Any] | None = None,
    **kwargs: Any,
) -> Any:
    """SB3's ``load`` of a checked file without unpickling: what ``MATD3.load`` and ``sb3_mapf.load`` run.

    The pickled ``data`` entries are rebuilt from :data:`PLAIN_MEMBER` and handed to SB3 as
    ``custom_objects``; SB3 reads the tensors with ``torch.load(weights_only=True)`` from the bytes
    already in memory.

    :param archive: the file (:func:`read_archive`)
    :param cls: the algorithm class; a file that records another class is refused
    :param env: optional vec env to attach: its spaces are checked against the model's first
    :param device: torch device
    :param trust_pickle: let SB3 unpickle the entries the file does not describe (files of older versions
        or other code; unpickling can run arbitrary code: only for files you trust)
    :param custom_objects: SB3's (they replace the file's entries of the same name)
    :param kwargs: further arguments of SB3's ``load`` (``force_reset``, ``print_system_info``, ...)
    :raises PickleRequiredError: (a ModelFileError) the file needs unpickling and ``trust_pickle`` is off
    :raises ModelFileError: naming the file: a model of another class, of other spaces than ``env``'s, or
        one that SB3 cannot load
    """
    name = archive.name
    saved = archive.algorithm
    if saved is not None and saved != cls.__name__:
        raise ModelFileError(
            f"{name}: the file holds a {saved} model, not the {cls.__name__} asked for; {saved}.load(path) "
            "or sb3_mapf.load(path) (which takes the class from the file) loads it"
        )
    objects = plain_custom_objects(archive, trust_pickle=trust_pickle, given=custom_objects)
    if env is not None:
        _check_spaces(archive, objects, env)
    try:
        # SB3's own load (BaseAlgorithm.load): cls.load is MATD3.load, the way in to this function
        return BaseAlgorithm.load.__func__(  # type: ignore[attr-defined]
            cls, io.BytesIO(archive.raw), env=env, device=device, custom_objects=objects, **kwargs
        )
    except PickleRequiredError:
        raise
    except (ValueError, KeyError, RuntimeError, TypeError, EOFError, zipfile.BadZipFile,
            io.UnsupportedOperation, pickle.UnpicklingError, AttributeError, IndexError, OverflowError,
            RecursionError, MemoryError) as exc:  # fmt: skip
        # whatever SB3, torch (a .pth that is a pickle: UnpicklingError) or numpy raise for a damaged or
        # crafted file: one line naming the file, not a traceback from deep inside them
        raise ModelFileError(
            f"{name}: cannot load as {cls.__name__} ({type(exc).__name__}: {quote(str(exc), 160)})"
        ) from None


def _check_spaces(archive: ModelArchive, objects: dict[str, Any], env: Any) -> None:
    """The model's observation shape and action space against ``env``'s, before SB3 builds anything."""
    name, spaces = archive.name, {}
    for key in ("observation_space", "action_space"):
        if key in objects:
            spaces[key] = objects[key]
            continue
        if key not in archive.data:
            raise ModelFileError(f"{name}: not an SB3 model (its data has no {key})")
        try:  # only with trust_pickle: plain_custom_objects refuses an undescribed entry otherwise
            spaces[key] = json_to_data(json.dumps({key: archive.data[key]}))[key]
        except Exception as exc:  # noqa: BLE001 - any failure to decode is a damaged file for the user
            raise ModelFileError(
                f"{name}: cannot read the model's {key} ({type(exc).__name__}: {exc})"
            ) from None
    saved_obs, saved_act = spaces["observation_space"], spaces["action_space"]
    obs, act = env.observation_space, env.action_space
    if getattr(saved_obs, "shape", None) != getattr(obs, "shape", None):
        raise ModelFileError(
            f"{name}: the model was trained for observations of shape {getattr(saved_obs, 'shape', None)}, "
            f"the env gives {getattr(obs, 'shape', None)}; use the env the model was trained on (same "
            "observation layout)"
        )
    if saved_act != act:
        raise ModelFileError(f"{name}: the model was trained for actions {saved_act}, the env has {act}")


# --------------------------------------------------------------------------- writing the zip

#: Attributes ``save`` leaves out besides SB3's: aliases of the policy's networks (saved once, in the
#: policy) and the teacher labels of the last step (rebuilt by the next rollout).
EXCLUDED_ATTRIBUTES = ("actor", "critic", "actor_target", "critic_target", "_last_teacher_actions")
#: The ``torch.save`` members: the policy (actor, critics and their targets) and both optimizers.
TORCH_MEMBERS = ("policy", "actor.optimizer", "critic.optimizer")


def describe(model: Any, keys: list[str]) -> dict[str, Any]:
    """The plain member for a model whose ``data`` pickles ``keys`` (attributes of the model)."""
    entries: dict[str, Any] = {}
    undescribed: dict[str, str] = {}
    for key in keys:
        value = model.__dict__.get(key)
        try:
            entries[key], _ = encode(value, inline_arrays=True, hook=encode_hook, references=MODEL_CLASSES)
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
