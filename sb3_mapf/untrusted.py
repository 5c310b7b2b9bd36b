"""Limits for reading files that come from elsewhere, and how their errors quote what they read.

A model zip, a checkpoint's ``.npz`` files, a YAML config, a ``.map`` or a ``.scen`` may have been
written by anyone. Reading one must never cost more memory or time than its size on disk justifies,
and an error about it is one line that names the file and what is wrong, quoting at most a short
piece of the bad value (never a file's contents, never a value that an alias bomb expanded). Every
limit lives here, with its unit; the readers (:mod:`sb3_mapf.plain_data`, the model file, the config
loader, the map parser) import them.
"""

from __future__ import annotations

import errno
import os
import zipfile
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "MAX_COMPRESSION_RATIO",
    "MAX_DEPTH",
    "MAX_JSON_BYTES",
    "MAX_MAP_CELLS",
    "MAX_MEMBER_BYTES",
    "MAX_MODEL_FILE_BYTES",
    "MAX_YAML_NODES",
    "DiskFullError",
    "UntrustedFileError",
    "check_zip_members",
    "disk_full_error",
    "load_yaml",
    "quote",
    "yaml_error",
]

#: Bytes: the largest JSON text read from a file (a model zip's ``data`` and ``sb3_mapf.json``
#: members, a ``.npz``'s plain-data tree). Real ones are kilobytes to a few megabytes.
MAX_JSON_BYTES = 64 * 2**20
#: Bytes: the largest member of a model zip or ``.npz`` once decompressed. A replay buffer of the
#: paper's size (1e6 agent-steps of 279 float32 values) is about 1.1 GB; 8 GiB leaves room above it.
MAX_MEMBER_BYTES = 8 * 2**30
#: Decompressed / compressed size of one member, above which it is refused (a "zip bomb"). SB3 deflates
#: its members (tensors compress 1-3x, JSON 5-20x); our ``.npz`` files are stored uncompressed (1x).
MAX_COMPRESSION_RATIO = 200
#: Members smaller than this (bytes, decompressed) are never refused for their ratio: a tiny JSON of
#: repeated keys may compress very well and costs nothing.
RATIO_FLOOR_BYTES = 2**20
#: Bytes: the largest model zip read (a model holds weights and settings, never a replay buffer;
#: the paper-size MADDPG model is about 1 MB).
MAX_MODEL_FILE_BYTES = 2 * 2**30
#: Nesting depth of a plain-data tree (lists in dicts in objects ...): real files stay under 20.
MAX_DEPTH = 100
#: Nodes of a YAML document after its aliases are expanded (a config has a few hundred).
MAX_YAML_NODES = 100_000
#: Bytes of a YAML config file (real ones are a few kilobytes).
MAX_YAML_BYTES = 16 * 2**20
#: Cells of a map (width x height): 16.7 million, 64x the largest MovingAI benchmark map (1024x1024).
MAX_MAP_CELLS = 2**24
#: Characters of a bad value quoted in an error message.
QUOTE_CHARS = 80


class UntrustedFileError(ValueError):
    """A file from elsewhere is damaged, crafted, or larger than the reader allows."""


class DiskFullError(OSError):
    """Writing a run's files failed for lack of space; nothing already written was lost."""


def quote(value: Any, limit: int = QUOTE_CHARS) -> str:
    """``repr(value)`` cut to its first line and ``limit`` characters, for an error message.

    A message never prints a whole bad value: it may be a file's contents or a value that an alias
    bomb expanded into gigabytes. Containers are cut before they are turned into text.
    """
    if isinstance(value, list | tuple | set | frozenset | dict) and len(value) > 8:
        kind = type(value).__name__
        return f"<{kind} of {len(value)} items>"
    try:
        text = repr(value)
    except RecursionError:
        return f"<deeply nested {type(value).__name__}>"
    first, _, rest = text.partition("\n")
    if rest or len(first) > limit:
        first = first[: limit - 3] + "..."
    return first


def _expanded_nodes(root: yaml.Node, limit: int) -> int:
    """Nodes of the document once its aliases are expanded (stops counting past ``limit``)."""
    counts: dict[int, int] = {}
    open_nodes: set[int] = set()

    def count(node: yaml.Node) -> int:
        key = id(node)
        if key in counts:
            return counts[key]
        if key in open_nodes:  # an alias inside its own anchor: it never ends
            return limit + 1
        open_nodes.add(key)
        total = 1
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [item for pair in node.value for item in pair]
        else:
            children = []
        for child in children:
            total += count(child)
            if total > limit:
                break
        open_nodes.discard(key)
        counts[key] = total
        return total

    return count(root)


def load_yaml(text: str, source: str) -> Any:
    """``yaml.safe_load(text)``, refusing a document that its aliases expand past :data:`MAX_YAML_NODES`.

    PyYAML shares an aliased node instead of copying it, so an "alias bomb" of a few hundred bytes
    costs nothing to load and gigabytes to validate or print; its size is counted before it is built.

    :param source: the file or option it came from, for messages
    :raises UntrustedFileError: for a document that is too large
    :raises yaml.YAMLError: for text that is not YAML
    """
    if len(text) > MAX_YAML_BYTES:
        raise UntrustedFileError(
            f"{source}: {len(text)} characters of YAML, more than the {MAX_YAML_BYTES} allowed"
        )
    loader = yaml.SafeLoader(text)
    try:
        try:
            node = loader.get_single_node()
        except RecursionError:
            raise UntrustedFileError(f"{source}: the YAML is nested too deep") from None
        if node is None:
            return None
        try:
            nodes = _expanded_nodes(node, MAX_YAML_NODES)
        except RecursionError:
            raise UntrustedFileError(f"{source}: the YAML is nested too deep") from None
        if nodes > MAX_YAML_NODES:
            raise UntrustedFileError(
                f"{source}: the YAML expands to more than {MAX_YAML_NODES} values (its aliases repeat "
                "parts of it): refused"
            )
        try:
            return loader.construct_document(node)
        except RecursionError:
            raise UntrustedFileError(f"{source}: the YAML is nested too deep") from None
    finally:
        loader.dispose()


def yaml_error(exc: yaml.YAMLError) -> str:
    """A YAML error as one line, where and what, without the source lines that PyYAML quotes."""
    parts = []
    for what, mark in (("context", "context_mark"), ("problem", "problem_mark")):
        text, where = getattr(exc, what, None), getattr(exc, mark, None)
        if text:
            parts.append(f"{text} at line {where.line + 1}, column {where.column + 1}" if where else text)
    return "; ".join(parts) or type(exc).__name__


def check_zip_members(archive: zipfile.ZipFile, name: str, json_members: tuple[str, ...] = ()) -> None:
    """Refuse a zip whose members declare more than the limits above, before any is decompressed.

    ``zipfile`` never returns more bytes than a member's declared size (and checks the CRC), so the
    declared sizes bound what reading costs.

    :param name: the file's name for messages
    :param json_members: members holding JSON text, held to :data:`MAX_JSON_BYTES`
    :raises UntrustedFileError: naming the file, the member, its declared size and the limit
    """
    for info in archive.infolist():
        size, packed = info.file_size, info.compress_size
        limit = MAX_JSON_BYTES if info.filename in json_members else MAX_MEMBER_BYTES
        if size > limit:
            raise UntrustedFileError(
                f"{name}: member {quote(info.filename)} declares {size} bytes, more than the {limit} allowed"
            )
        if size > RATIO_FLOOR_BYTES and size > MAX_COMPRESSION_RATIO * max(packed, 1):
            raise UntrustedFileError(
                f"{name}: member {quote(info.filename)} expands {packed} bytes to {size} "
                f"(more than {MAX_COMPRESSION_RATIO}x: refused as a zip bomb)"
            )


def disk_full_error(exc: OSError, directory: str | os.PathLike, needed_bytes: int | None) -> OSError:
    """A one-line :class:`DiskFullError` for ``exc`` when it is ENOSPC/EDQUOT, else ``exc`` itself.

    :param directory: the directory that was being written
    :param needed_bytes: bytes written before the failure (the write needed more), when known
    """
    if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
        return exc
    need = f"more than the {needed_bytes} bytes it wrote" if needed_bytes else "more space"
    try:
        stat = os.statvfs(Path(directory))
        free = f"{stat.f_bavail * stat.f_frsize} bytes free"
    except OSError:
        free = "free space unknown"
    return DiskFullError(
        exc.errno,
        f"no space left in {os.fspath(directory)}: the write needs {need} ({free}); "
        "nothing already written was lost: free space and run again (train --resume continues)",
    )
