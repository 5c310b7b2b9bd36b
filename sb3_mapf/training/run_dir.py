"""A run directory belongs to one run: a lock held while it trains, and no silent reuse.

* :func:`hold_run_dir` takes an exclusive lock on ``RUN_DIR/.lock`` (``filelock``: ``flock`` on
  POSIX, ``msvcrt`` on Windows; released by the OS if the process dies) for as long as the run
  writes there, so a second training on the same directory fails at once with
  :class:`RunDirError` instead of interleaving ``progress.csv``, deleting the other's temporary
  files and mixing checkpoints.
* A *fresh* run into a directory that already holds a run's files is refused (the old run's
  higher-numbered checkpoints would survive, pruning would delete the new run's own checkpoints as
  "older", and a later ``--resume`` would continue the old model under the new config): pass
  ``resume`` to continue it, or ``overwrite`` to delete the old run's files first
  (:data:`RUN_FILES`; other files in the directory are left alone).
"""

from __future__ import annotations

import shutil
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from filelock import FileLock, Timeout

__all__ = ["LOCK_FILE", "RUN_FILES", "RunDirError", "clear_run_dir", "hold_run_dir", "run_files"]

LOCK_FILE = ".lock"
#: What a run writes into its directory (glob patterns), i.e. what ``overwrite`` deletes.
RUN_FILES = (
    "checkpoints",
    "config.yaml",
    "progress.csv",
    "events.out.tfevents.*",
    "log.txt",
    "progress.json",
    "model.zip",
    "curriculum.json",
    "train_info.json",
    "eval.md",
    "eval_*.csv",
    "eval.json",
    "trajectory.png",
)

# (directory, thread) -> depth: run_experiment holds the lock and calls train, which holds it again
_held: dict[tuple[Path, int], int] = {}


class RunDirError(ValueError):
    """The run directory is in use by another training, or holds another run."""


def run_files(run_dir: str | Path, extra: tuple[str, ...] = ()) -> list[Path]:
    """The files and directories of a previous run in ``run_dir`` (see :data:`RUN_FILES`)."""
    run_dir = Path(run_dir)
    found: set[Path] = set()
    for pattern in (*RUN_FILES, *extra):
        found.update(run_dir.glob(pattern))
    return sorted(found)


def clear_run_dir(run_dir: str | Path, extra: tuple[str, ...] = ()) -> list[Path]:
    """Delete a previous run's files (checkpoints first, so no half-deleted run looks resumable).

    :param extra: more glob patterns the run wrote (e.g. a configured picture name)
    :return: what was deleted
    """
    found = run_files(run_dir, extra)
    found.sort(key=lambda p: p.name != "checkpoints")
    for path in found:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)
    return found


@contextmanager
def hold_run_dir(
    run_dir: str | Path, resume: bool = False, overwrite: bool = False, extra: tuple[str, ...] = ()
) -> Iterator[Path]:
    """Hold the run directory's lock (creating the directory); check, or clear, what it holds.

    Re-entrant within one thread (the outer holder already checked the directory).

    :param resume: the run continues the one in the directory (its files are expected)
    :param overwrite: delete a previous run's files first (ignored with ``resume``)
    :param extra: more glob patterns that belong to the run (for ``overwrite`` and the check)
    :raises RunDirError: another process (or thread) holds the lock, or the directory holds a
        previous run and neither ``resume`` nor ``overwrite`` is set
    """
    run_dir = Path(run_dir)
    key = (run_dir.resolve(), threading.get_ident())
    if key in _held:
        _held[key] += 1
        try:
            yield run_dir
        finally:
            _held[key] -= 1
        return
    run_dir.mkdir(parents=True, exist_ok=True)
    lock = FileLock(run_dir / LOCK_FILE, timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise RunDirError(
            f"{run_dir} is in use: another training holds its lock ({run_dir / LOCK_FILE}); wait for it "
            "to finish or train into another --run-dir"
        ) from None
    try:
        if not resume:
            old = run_files(run_dir, extra)
            if old and not overwrite:
                names = ", ".join(p.name for p in old[:5]) + (" ..." if len(old) > 5 else "")
                raise RunDirError(
                    f"{run_dir} already holds a run ({names}); continue it with --resume {run_dir}, "
                    "delete it with --overwrite, or train into another --run-dir"
                )
            if old:
                clear_run_dir(run_dir, extra)
        _held[key] = 1
        try:
            yield run_dir
        finally:
            del _held[key]
    finally:
        lock.release()
