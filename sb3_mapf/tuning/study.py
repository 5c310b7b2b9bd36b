"""Create or resume a study and run its trials in one or several worker processes.

The objective is a parameter (any picklable ``callable(trial)``), so the same runner
drives the real train-and-evaluate objective and the cheap functions of the tests.

- **Resume**: the study is created with ``load_if_exists``; running the same command again
  adds ``n_trials`` more trials to it, and the sampler sees all earlier ones.
- **Workers**: ``workers=K`` starts K processes (``spawn``) that share the study through its
  storage; the ``n_trials`` of one command are split between them in advance, so the
  command runs exactly ``n_trials`` trials (a worker on another machine started with its
  own command runs its own ``n_trials``).
- **Seeds**: worker ``i`` seeds its TPE sampler from ``(seed, i, trials already in the
  study)``, so workers and resumed runs do not replay each other's random start-up trials,
  and the same command on the same study state samples the same parameters.
- **Failures**: an exception or a NaN in one trial marks that trial failed (its error is kept
  as the trial's ``error`` user attribute) and the study goes on; only
  ``max_failures_in_a_row`` consecutive failures in one worker stop it, since that means
  the objective itself is broken.
"""

from __future__ import annotations

import multiprocessing
import os
import socket
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.trial import FrozenTrial, TrialState

from sb3_mapf.tuning.scoring import DIRECTIONS, MODES
from sb3_mapf.tuning.storage import DEFAULT_STUDIES_DIR, is_rdb_url, resolve_storage

PRUNERS = ("median", "halving", "none")
Objective = Callable[[optuna.Trial], Any]


class TuningError(RuntimeError):
    """A study that cannot be created, resumed or continued."""


@dataclass(frozen=True)
class StudySettings:
    """How to run a study (everything but the objective).

    :param study_name: the study's name in its storage
    :param n_trials: trials this call runs (split over the workers)
    :param storage: ``None`` (embedded journal file under ``studies_dir``), a journal file
        path, or a database URL such as ``postgresql://user:password@host:5432/db``
    :param studies_dir: folder of the default journal files
    :param workers: worker processes sharing the study
    :param seed: sampler seed
    :param mode: ``"single"`` (maximise one score) or ``"multi"`` (success ↑, time ↓)
    :param pruner: ``"median"``, ``"halving"`` (successive halving) or ``"none"``
    :param startup_trials: random trials before TPE models the results
    :param pruner_startup_trials: finished trials before the median pruner may prune
    :param max_failures_in_a_row: consecutive failed trials in one worker that stop the study
    :param heartbeat_interval: seconds between heartbeats of a running trial (database storage only)
    :param grace_period: seconds without heartbeat before a trial counts as dead (database storage only)
    :param enqueue: parameter sets tried first when the study is new (e.g. the paper's weights)
    :param user_attrs: stored on the study when it is created (command line, config, search space)
    :param must_match: study attributes that a resumed study must have with these values
        (e.g. the base config's hash): resuming with a changed setup would make trials incomparable
    """

    study_name: str
    n_trials: int
    storage: str | None = None
    studies_dir: str = str(DEFAULT_STUDIES_DIR)
    workers: int = 1
    seed: int = 0
    mode: str = "single"
    pruner: str = "median"
    startup_trials: int = 10
    pruner_startup_trials: int = 5
    max_failures_in_a_row: int = 5
    heartbeat_interval: int = 20
    grace_period: int | None = None
    enqueue: tuple[dict[str, Any], ...] = ()
    user_attrs: dict[str, Any] = field(default_factory=dict)
    must_match: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.study_name or any(c in self.study_name for c in "/\\") or self.study_name.startswith("."):
            raise ValueError(
                f"study name {self.study_name!r} must be non-empty, not start with '.', "
                "and contain no '/' or '\\'"
            )
        for name in ("n_trials", "workers", "max_failures_in_a_row", "heartbeat_interval"):
            value = getattr(self, name)
            if (
                not isinstance(value, int)
                or isinstance(value, bool)
                or value < (0 if name == "n_trials" else 1)
            ):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if self.mode not in MODES:
            raise ValueError(f"mode {self.mode!r} is not one of {MODES}")
        if self.pruner not in PRUNERS:
            raise ValueError(f"pruner {self.pruner!r} is not one of {PRUNERS}")
        if self.startup_trials < 0 or self.pruner_startup_trials < 0:
            raise ValueError("startup_trials and pruner_startup_trials must be >= 0")


def split_trials(n_trials: int, workers: int) -> list[int]:
    """:return: how many trials each worker runs; the counts add up to ``n_trials``."""
    return [n_trials // workers + (1 if i < n_trials % workers else 0) for i in range(workers)]


def worker_seed(seed: int, worker_index: int, n_existing: int) -> int:
    """:return: the sampler seed of a worker, distinct per worker and per study state."""
    return int(np.random.SeedSequence([seed, worker_index, n_existing]).generate_state(1)[0])


def make_pruner(settings: StudySettings) -> optuna.pruners.BasePruner:
    """:return: the pruner named by ``settings.pruner`` (none for multi-objective studies)."""
    if settings.mode == "multi" or settings.pruner == "none":
        return optuna.pruners.NopPruner()
    if settings.pruner == "halving":
        return optuna.pruners.SuccessiveHalvingPruner()
    return optuna.pruners.MedianPruner(n_startup_trials=settings.pruner_startup_trials)


def open_study(settings: StudySettings, worker_index: int = 0) -> optuna.Study:
    """Create the study or load it, with a sampler seeded for ``worker_index``.

    :param settings: the study settings
    :param worker_index: which worker opens it (changes only the sampler seed)
    :return: the study
    """
    storage, where = resolve_storage(
        settings.storage,
        settings.study_name,
        settings.studies_dir,
        heartbeat_interval=settings.heartbeat_interval,
        grace_period=settings.grace_period,
    )
    existing = {s.study_name: s for s in optuna.get_all_study_summaries(storage, include_best_trial=False)}
    directions = list(DIRECTIONS[settings.mode])
    if settings.study_name in existing:
        found = [d.name.lower() for d in existing[settings.study_name].directions]
        if found != directions:
            raise TuningError(
                f"study {settings.study_name!r} in {where} has directions {found}, but mode "
                f"{settings.mode!r} needs {directions}; use the mode it was created with or a new study name"
            )
        n_existing = existing[settings.study_name].n_trials
    else:
        n_existing = 0
    sampler = optuna.samplers.TPESampler(
        seed=worker_seed(settings.seed, worker_index, n_existing),
        n_startup_trials=settings.startup_trials,
    )
    study = optuna.create_study(
        storage=storage,
        study_name=settings.study_name,
        directions=directions,
        sampler=sampler,
        pruner=make_pruner(settings),
        load_if_exists=True,
    )
    return study


def _initialise(study: optuna.Study, settings: StudySettings) -> None:
    # Only the process that finds the study without its attributes writes them, so a
    # resumed study keeps the command line that created it.
    if "mode" in study.user_attrs:
        expected = {"mode": settings.mode, **settings.must_match}
        for key, value in expected.items():
            if key in study.user_attrs and study.user_attrs[key] != value:
                raise TuningError(
                    f"study {settings.study_name!r} was created with a different {key} "
                    f"({study.user_attrs[key]!r}, now {value!r}); its trials would not be comparable: "
                    "restore the original setup or use a new --study name"
                )
        return
    created = {**settings.user_attrs, **settings.must_match, "mode": settings.mode, "seed": settings.seed}
    for key, value in created.items():
        study.set_user_attr(key, value)
    study.set_user_attr("created_at", time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    if not study.trials:
        for params in settings.enqueue:
            study.enqueue_trial(params, user_attrs={"enqueued": True}, skip_if_exists=True)


class _FailureLimit:
    """Stop the study after ``limit`` consecutive failed trials of this worker."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.in_a_row = 0
        self.tripped = False

    def __call__(self, study: optuna.Study, trial: FrozenTrial) -> None:
        self.in_a_row = self.in_a_row + 1 if trial.state == TrialState.FAIL else 0
        if self.in_a_row >= self.limit:
            self.tripped = True
            study.stop()


class _RecordedObjective:
    """Wrap the objective: tag each trial with its worker, keep the error of a failed one."""

    def __init__(self, objective: Objective, worker: str) -> None:
        self.objective = objective
        self.worker = worker

    def __call__(self, trial: optuna.Trial) -> Any:
        trial.set_user_attr("worker", self.worker)
        try:
            return self.objective(trial)
        except optuna.TrialPruned:
            raise
        except Exception as error:
            trial.set_user_attr("error", f"{type(error).__name__}: {error}")
            trial.set_user_attr("traceback", traceback.format_exc(limit=20)[-4000:])
            raise


def run_worker(settings: StudySettings, objective: Objective, n_trials: int, worker_index: int = 0) -> None:
    """Run ``n_trials`` trials of the study in this process.

    :param settings: the study settings
    :param objective: the objective (``callable(trial)``)
    :param n_trials: trials to run here
    :param worker_index: the worker's index (seeds its sampler)
    """
    study = open_study(settings, worker_index)
    _initialise(study, settings)
    limit = _FailureLimit(settings.max_failures_in_a_row)
    worker = f"{socket.gethostname()}:{os.getpid()}:{worker_index}"
    with warnings.catch_warnings():
        # Heartbeats and the retry callback are marked experimental; they are what we want.
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        study.optimize(
            _RecordedObjective(objective, worker),
            n_trials=n_trials,
            catch=(Exception,),
            callbacks=[limit],
            gc_after_trial=True,
        )
    if limit.tripped:
        errors = [
            t.user_attrs.get("error", "objective returned NaN or nothing")
            for t in study.trials[-limit.limit :]
        ]
        raise TuningError(
            f"study {settings.study_name!r} stopped: {limit.limit} trials in a row failed; "
            f"last error: {errors[-1]}"
        )


def _worker_process(settings: StudySettings, objective: Objective, n_trials: int, worker_index: int) -> None:
    try:
        run_worker(settings, objective, n_trials, worker_index)
    except TuningError as error:
        print(f"worker {worker_index}: {error}", flush=True)
        raise SystemExit(1) from None


def recover_dead_local_trials(study: optuna.Study, max_retry: int = 2) -> list[int]:
    """Fail and re-queue RUNNING trials whose worker process on this machine is gone.

    The journal file has no heartbeat, so a trial of a killed embedded worker would stay
    RUNNING for ever. Each trial records ``host:pid:index`` of its worker; a RUNNING trial
    of this host whose pid no longer exists is marked FAIL and its parameters are queued
    again, as :class:`~optuna.storages.RetryHeartbeatStaleTrialCallback` does for databases.
    A trial of another host, or whose pid is alive (maybe reused), is left alone.

    :param study: the study
    :param max_retry: how many times one trial's parameters are queued again
    :return: the numbers of the trials marked failed
    """
    from sb3_mapf.tuning.storage import _RetryCallback

    host = socket.gethostname()
    recovered = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker_host, _, rest = str(trial.user_attrs.get("worker", "")).partition(":")
        pid = rest.partition(":")[0]
        if worker_host != host or not pid.isdigit() or _alive(int(pid)):
            continue
        study.tell(trial.number, state=TrialState.FAIL)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            _RetryCallback(max_retry=max_retry)(study, study._storage.get_trial(trial._trial_id))
        recovered.append(trial.number)
    return recovered


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def run_study(settings: StudySettings, objective: Objective) -> optuna.Study:
    """Create or resume the study and run ``settings.n_trials`` trials in ``settings.workers`` processes.

    :param settings: the study settings
    :param objective: the objective; with several workers it must be picklable (a module-level
        function or an instance of a module-level class)
    :return: the study, reloaded after all workers finished
    """
    study = open_study(settings)
    _initialise(study, settings)
    if settings.storage is None or not is_rdb_url(settings.storage):  # databases have heartbeats
        recovered = recover_dead_local_trials(study)
        if recovered:
            print(f"trials {recovered} of dead workers marked failed; their parameters run again", flush=True)
    counts = split_trials(settings.n_trials, settings.workers)
    if settings.workers == 1:
        run_worker(settings, objective, counts[0], 0)
    else:
        context = multiprocessing.get_context("spawn")
        processes = [
            context.Process(target=_worker_process, args=(settings, objective, n, i), name=f"tune-worker-{i}")
            for i, n in enumerate(counts)
            if n > 0
        ]
        for process in processes:
            process.start()
        for process in processes:
            process.join()
        failed = [p.name for p in processes if p.exitcode != 0]
        if failed:
            raise TuningError(f"worker processes {failed} exited with an error (see their output above)")
    return open_study(settings)


def study_folder(settings: StudySettings) -> Path:
    """:return: the folder of the study's outputs (CSV, plots, trial runs), ``<studies_dir>/<study>``."""
    return Path(settings.studies_dir) / settings.study_name
