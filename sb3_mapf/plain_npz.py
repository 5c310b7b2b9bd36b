"""A plain-data tree and its arrays as one ``.npz`` file (the tree as UTF-8 JSON in member ``__tree__``).

Reading never unpickles (``np.load(allow_pickle=False)``) and is bounded: every member's declared
size and compression ratio are checked before anything is decompressed, and each array's header
against the member's size before numpy allocates for it (:mod:`sb3_mapf.untrusted`).
"""

from __future__ import annotations

import json
import zipfile
from typing import Any, BinaryIO

import numpy as np

from sb3_mapf.plain_data import PlainDataError
from sb3_mapf.untrusted import UntrustedFileError, check_zip_members, quote

__all__ = ["TREE", "read_npz", "write_npz"]

TREE = "__tree__"


def write_npz(file: BinaryIO, tree: Any, arrays: list[np.ndarray]) -> None:
    """Write a tree and its arrays as one uncompressed ``.npz`` into an open binary file."""
    members = {f"a{i}": a for i, a in enumerate(arrays)}
    members[TREE] = np.frombuffer(json.dumps(tree).encode(), dtype=np.uint8)
    np.savez(file, **members)  # type: ignore[arg-type]


def read_npz(file: Any, name: str | None = None) -> tuple[Any, Any]:
    """The tree and the (lazily read) arrays of a file written by :func:`write_npz`; never unpickles.

    Every member's declared size is checked before anything is decompressed, and each array's header
    against the member's size before it is read (:mod:`sb3_mapf.untrusted`).

    :param name: the file's name for messages (default: the open file's name)
    :raises PlainDataError: for a file that is not such an ``.npz`` (or holds object arrays)
    """
    name = name or str(getattr(file, "name", file))
    try:
        archive = np.load(file, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise PlainDataError(f"not a plain-data .npz file ({quote(str(exc))})") from None
    if not hasattr(archive, "files") or TREE not in archive.files:
        raise PlainDataError("not a plain-data .npz file (no tree)")
    try:
        check_zip_members(archive.zip, name, json_members=(f"{TREE}.npy",))
    except UntrustedFileError as exc:
        raise PlainDataError(str(exc)) from None
    arrays = _Arrays(archive)
    try:
        tree = json.loads(bytes(arrays[TREE]).decode())
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise PlainDataError(f"unreadable tree ({type(exc).__name__}: {quote(str(exc))})") from None
    return tree, arrays


class _Arrays:
    """Reads ``.npz`` members on demand: a member whose header declares more data than it holds is
    refused before numpy allocates for it, and numpy's refusals become :class:`PlainDataError`."""

    def __init__(self, archive: Any) -> None:
        self.archive = archive

    def _check_header(self, key: str) -> None:
        member = f"{key}.npy"
        try:
            info = self.archive.zip.getinfo(member)
            with self.archive.zip.open(member) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                else:
                    shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
                header = fh.tell()
        except KeyError:
            raise PlainDataError(f"member {quote(key)} is missing") from None
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, SyntaxError) as exc:
            raise PlainDataError(f"member {quote(key)}: bad array header ({quote(str(exc))})") from None
        if dtype.hasobject:
            raise PlainDataError(f"member {quote(key)}: object arrays are not plain data")
        declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
        if declared != info.file_size - header:
            raise PlainDataError(
                f"member {quote(key)}: its header declares {declared} bytes of data, it holds "
                f"{info.file_size - header}"
            )

    def __getitem__(self, key: str) -> np.ndarray:
        self._check_header(key)
        try:
            return self.archive[key]
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:  # a bad CRC, a truncated member
            raise PlainDataError(f"member {key}: {type(exc).__name__}: {quote(str(exc))}") from None
        except KeyError:
            raise PlainDataError(f"member {quote(key)} is missing") from None
