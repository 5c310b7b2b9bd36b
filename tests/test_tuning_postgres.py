"""Distributed tuning on a real PostgreSQL server: separate worker processes share one study.

The server comes from ``.ci/start_postgres.sh`` (``.ci/run`` starts it and exports
``SB3_MAPF_TEST_POSTGRES_URL``). Without a reachable server these tests skip with a
message, except in CI (``CI=true``), where they fail: CI must run them.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from sb3_mapf.tuning import StudySettings, run_worker
from sb3_mapf.tuning.storage import database_url

pytestmark = pytest.mark.postgres

DEFAULT_URL = "postgresql://sb3mapf:sb3mapf@127.0.0.1:5432/sb3mapf"
TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent


def quick(trial: optuna.Trial) -> float:
    """A cheap objective that takes long enough (0.2 s) for two workers to interleave."""
    x = trial.suggest_float("x", -1.0, 1.0)
    time.sleep(0.2)
    return -(x**2)


def sleepy(trial: optuna.Trial) -> float:
    """Stands for a long training run: the worker running it gets killed."""
    trial.suggest_float("x", -1.0, 1.0)
    time.sleep(120)
    return 0.0


def _reachable(url: str) -> str | None:
    try:
        import psycopg2

        psycopg2.connect(url, connect_timeout=3).close()
    except Exception as error:  # any driver or connection problem means "no server here"
        return f"{type(error).__name__}: {str(error).strip()}"
    return None


@pytest.fixture(scope="module")
def postgres_url() -> str:
    url = os.environ.get("SB3_MAPF_TEST_POSTGRES_URL", DEFAULT_URL)
    problem = _reachable(url)
    if problem is not None:
        message = (
            f"no PostgreSQL server reachable at {url} ({problem}); run `bash .ci/start_postgres.sh` "
            "or set SB3_MAPF_TEST_POSTGRES_URL"
        )
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI must run the distributed tuning test: {message}")
        pytest.skip(message)
    return url


@pytest.fixture()
def settings(postgres_url: str, tmp_path: Path) -> Iterator[StudySettings]:
    name = f"test-{uuid.uuid4().hex[:12]}"
    yield StudySettings(
        study_name=name,
        n_trials=0,
        storage=postgres_url,
        studies_dir=str(tmp_path),
        startup_trials=3,
        heartbeat_interval=1,
        grace_period=3,
    )
    optuna.delete_study(study_name=name, storage=database_url(postgres_url))


def _start_worker(settings: StudySettings, objective: str, n_trials: int, index: int) -> subprocess.Popen:
    # A fresh interpreter per worker, as a user would start them on separate machines.
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]);"
        "import test_tuning_postgres as t; from sb3_mapf.tuning import StudySettings, run_worker;"
        "s = StudySettings(**dict(eval(sys.argv[2])));"
        "run_worker(s, getattr(t, sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]))"
    )
    fields = {k: getattr(settings, k) for k in settings.__dataclass_fields__}
    args = [sys.executable, "-c", code, str(TESTS), repr(fields), objective, str(n_trials), str(index)]
    return subprocess.Popen(args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_two_worker_processes_share_one_study_without_duplicates(settings: StudySettings) -> None:
    workers = [_start_worker(settings, "quick", 6, i) for i in range(2)]
    outputs = [w.communicate(timeout=120)[0] for w in workers]
    assert [w.returncode for w in workers] == [0, 0], outputs
    study = optuna.load_study(study_name=settings.study_name, storage=database_url(settings.storage))
    trials = study.get_trials()
    assert len(trials) == 12
    assert sorted(t.number for t in trials) == list(range(12))  # every trial exactly once
    assert all(t.state == TrialState.COMPLETE for t in trials)
    by_worker: dict[str, list[int]] = {}
    for t in trials:
        by_worker.setdefault(t.user_attrs["worker"], []).append(t.number)
    assert sorted(len(v) for v in by_worker.values()) == [6, 6]
    assert {w.split(":")[1] for w in by_worker} == {str(p.pid) for p in workers}
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 12  # no duplicated sampling


def test_a_killed_worker_trial_is_retried_by_another_worker(settings: StudySettings) -> None:
    doomed = _start_worker(settings, "sleepy", 1, 0)
    deadline = time.monotonic() + 60
    running: list = []
    while time.monotonic() < deadline and not running:
        time.sleep(0.3)
        try:
            study = optuna.load_study(study_name=settings.study_name, storage=database_url(settings.storage))
            # wait until its parameters are stored, so that the retry has something to repeat
            running = [t for t in study.get_trials(states=(TrialState.RUNNING,)) if "x" in t.params]
        except KeyError:  # the worker has not created the study yet
            pass
    assert running, "the first worker never started its trial"
    os.kill(doomed.pid, signal.SIGKILL)
    doomed.wait(timeout=10)
    time.sleep(settings.grace_period + 1)  # let its heartbeat go stale

    run_worker(settings, quick, n_trials=1, worker_index=1)
    study = optuna.load_study(study_name=settings.study_name, storage=database_url(settings.storage))
    first, retry = sorted(study.get_trials(), key=lambda t: t.number)
    assert first.state == TrialState.FAIL  # marked failed by the surviving worker
    assert retry.state == TrialState.COMPLETE
    assert retry.system_attrs["failed_trial"] == first.number
    assert retry.params == first.params  # the same parameters, run again
