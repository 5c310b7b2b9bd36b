"""Where a study lives: an embedded journal file by default, PostgreSQL (or any RDB URL) to share.

The embedded default is Optuna's :class:`~optuna.storages.JournalStorage` on a
:class:`~optuna.storages.journal.JournalFileBackend`: one append-only file, no server,
safe for several processes on one machine (file lock), and readable by ``optuna-dashboard``
as is. SQLite would also need no server, but Optuna itself warns against it for parallel
writers, which is exactly what ``--workers`` does.

An RDB URL (``postgresql://...``) gets heartbeats: a worker that dies mid-trial stops
beating, the next worker that asks for a trial marks it failed, and
:class:`~optuna.storages.RetryHeartbeatStaleTrialCallback` re-queues the same parameters.
"""

from __future__ import annotations

import importlib.util
import random
import time
import warnings
from pathlib import Path

from optuna.exceptions import ExperimentalWarning
from optuna.storages import BaseStorage, JournalStorage, RDBStorage
from optuna.storages.journal import JournalFileBackend

try:  # Optuna >= 4.9 renamed the callback and its argument.
    from optuna.storages import RetryHeartbeatStaleTrialCallback as _RetryCallback

    _STALE_ARGUMENT = "heartbeat_stale_trial_callback"
except ImportError:  # pragma: no cover - older Optuna
    from optuna.storages import RetryFailedTrialCallback as _RetryCallback

    _STALE_ARGUMENT = "failed_trial_callback"

RDB_SCHEMES = ("postgresql", "postgres", "mysql", "sqlite")
DEFAULT_STUDIES_DIR = Path("runs") / "tune"
JOURNAL_FILE = "journal.log"
_OPEN_ATTEMPTS = 5


class StorageError(ValueError):
    """A storage URL or path that cannot be used."""


def default_journal_path(study_name: str, studies_dir: str | Path = DEFAULT_STUDIES_DIR) -> Path:
    """:return: the embedded journal file of a study, ``<studies_dir>/<study>/journal.log``."""
    return Path(studies_dir) / study_name / JOURNAL_FILE


def is_rdb_url(storage: str) -> bool:
    """:return: whether ``storage`` is an SQLAlchemy database URL (as opposed to a journal file path)."""
    scheme = storage.split("://", 1)[0].split("+", 1)[0].lower() if "://" in storage else ""
    return scheme in RDB_SCHEMES


def resolve_storage(
    storage: str | None,
    study_name: str,
    studies_dir: str | Path = DEFAULT_STUDIES_DIR,
    heartbeat_interval: int = 20,
    grace_period: int | None = None,
    max_retry: int = 2,
) -> tuple[BaseStorage, str]:
    """Open the storage of a study.

    :param storage: ``None`` for the embedded journal file under ``studies_dir``, a path to a
        journal file, or a database URL (``postgresql://user:password@host:port/db``)
    :param study_name: the study's name (names the default journal file's folder)
    :param studies_dir: where default journal files go
    :param heartbeat_interval: seconds between heartbeats of a running trial (RDB only)
    :param grace_period: seconds without heartbeat after which a trial counts as dead
        (RDB only; Optuna's default is twice the interval)
    :param max_retry: how many times a dead worker's trial is re-queued (RDB only)
    :return: the storage and a printable description of it (URL with the password hidden, or the path)
    """
    if storage is None or storage == "":
        path = default_journal_path(study_name, studies_dir)
        return _journal(path), str(path)
    if is_rdb_url(storage):
        url = database_url(storage)
        return _open_rdb(url, heartbeat_interval, grace_period, max_retry), describe_url(storage)
    if "://" in storage:
        raise StorageError(
            f"storage {storage!r}: unsupported URL scheme; use a journal file path or one of "
            f"{', '.join(s + '://' for s in RDB_SCHEMES)}"
        )
    return _journal(Path(storage)), storage


def database_url(url: str) -> str:
    """Name a PostgreSQL driver that is installed when the URL names none.

    SQLAlchemy 2.1 maps a bare ``postgresql://`` to psycopg 3, while psycopg2 is at least
    as common; take whichever is installed (psycopg 3 first), and accept ``postgres://``
    (Heroku style), which SQLAlchemy rejects.

    :param url: a database URL
    :return: the URL with an explicit driver for PostgreSQL, unchanged otherwise
    """
    scheme, rest = url.split("://", 1)
    if scheme.lower() not in ("postgresql", "postgres"):
        return url
    for module, driver in (("psycopg", "psycopg"), ("psycopg2", "psycopg2")):
        if importlib.util.find_spec(module) is not None:
            return f"postgresql+{driver}://{rest}"
    raise StorageError(
        f"storage {describe_url(url)!r} needs a PostgreSQL driver: "
        "pip install 'psycopg[binary]' or psycopg2-binary"
    )


def _open_rdb(url: str, heartbeat_interval: int, grace_period: int | None, max_retry: int) -> RDBStorage:
    # Workers started together on an empty database race to create Optuna's tables and
    # enum types (CREATE TYPE ... fails with a unique violation in all but one); the
    # losers find the schema there on a second try.
    error: Exception | None = None
    for attempt in range(_OPEN_ATTEMPTS):
        try:
            with warnings.catch_warnings():
                # Heartbeats and the retry callback are marked experimental; they are what we want.
                warnings.simplefilter("ignore", ExperimentalWarning)
                return RDBStorage(
                    url,
                    heartbeat_interval=heartbeat_interval,
                    grace_period=grace_period,
                    **{_STALE_ARGUMENT: _RetryCallback(max_retry=max_retry)},
                )
        except ImportError as missing:
            raise StorageError(
                f"storage {describe_url(url)!r}: missing database driver ({missing})"
            ) from None
        except Exception as failure:  # sqlalchemy.exc.OperationalError, IntegrityError, ...
            error = failure
            time.sleep(0.2 * (attempt + 1) + random.random() * 0.2)
    raise StorageError(f"cannot open storage {describe_url(url)!r}: {error}")


def _journal(path: Path) -> JournalStorage:
    if path.exists() and path.is_dir():
        raise StorageError(f"journal storage {str(path)!r} is a directory; give a file path")
    path.parent.mkdir(parents=True, exist_ok=True)
    return JournalStorage(JournalFileBackend(str(path)))


def describe_url(url: str) -> str:
    """:return: ``url`` with any password replaced by ``***`` (for logs and study attributes)."""
    if "://" not in url or "@" not in url:
        return url
    scheme, rest = url.split("://", 1)
    credentials, host = rest.rsplit("@", 1)
    user = credentials.split(":", 1)[0]
    return f"{scheme}://{user}:***@{host}" if ":" in credentials else url
