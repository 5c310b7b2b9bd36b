"""Files that are either wholly written or not at all, and their digests.

:func:`atomic_write` writes to a temporary file in the same directory, ``fsync``-s it, moves it into
place with ``os.replace`` and ``fsync``-s the directory, so a kill at any moment leaves the old
content or the complete new one. :func:`file_digest` gives size and SHA-256, which a checkpoint's
manifest records to detect a file damaged later on disk (a digest beside the file detects
corruption, not tampering: whoever can write the file can rewrite the digest).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from sb3_mapf.untrusted import disk_full_error

__all__ = ["TMP_GLOB", "atomic_write", "file_digest", "fsync_dir"]

#: Names of the temporary files :func:`atomic_write` uses (a killed writer leaves them behind).
TMP_GLOB = ".*.tmp-*"


def fsync_dir(path: str | Path) -> None:
    """Make a rename (or deletion) inside ``path`` durable; a no-op where a directory cannot be opened."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(
    path: str | Path, write: Callable[[BinaryIO], None], pause: Callable[[], None] | None = None
) -> None:
    """Write a file so that ``path`` holds either its old content or the complete new one, never a part.

    :param path: the destination
    :param write: called with a binary file open on a temporary file in the same directory
        (same file system, so the final ``os.replace`` is atomic); it may close the file
    :param pause: called after the data is durable and before the rename (a test hook)
    :raises ~sb3_mapf.untrusted.DiskFullError: when the file system is full (``path`` keeps its old content)
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with tmp.open("wb") as fh:
            write(fh)
        # ``write`` may have closed the file: fsync through a new descriptor
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        if pause is not None:
            pause()
        os.replace(tmp, path)
    except OSError as exc:
        written = tmp.stat().st_size if tmp.exists() else 0
        tmp.unlink(missing_ok=True)
        error = disk_full_error(exc, path.parent, written)
        if error is exc:
            raise
        raise error from None  # one line naming the directory and the space, not a chain of OSErrors
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def file_digest(path: str | Path) -> tuple[int, str]:
    """Size in bytes and SHA-256 hex digest of a file."""
    digest = hashlib.sha256()
    size = 0
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
            size += len(block)
    return size, digest.hexdigest()
