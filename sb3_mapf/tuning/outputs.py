"""What a study leaves behind: the tuned config, the trials as CSV, plots, a Pareto front.

- ``configs/tuned/<study>.yaml``: the base config file with the tuned values written into
  it (nothing else changes), headed by a comment saying which study and trial it came
  from. ``sb3-mapf train --config configs/tuned/<study>.yaml`` takes it as is.
- ``<study folder>/trials.csv``: one row per trial (number, state, value(s), parameters,
  task metrics, the evaluation it was scored on, worker, error, start, duration).
- ``<study folder>/history.png``, ``importances.png`` and, multi-objective, ``pareto_front.png``
  via :mod:`optuna.visualization.matplotlib`.
"""

from __future__ import annotations

import copy
import csv
import math
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import optuna
import yaml
from optuna.trial import FrozenTrial, TrialState

from sb3_mapf.tuning.identity import EVALUATION_KEYS
from sb3_mapf.tuning.search_space import SearchSpace

_METRIC_KEYS = ("success_rate", "collision_rate", "mean_time")


def best_trial(study: optuna.Study) -> FrozenTrial:
    """The trial whose parameters become the tuned config.

    Single objective: Optuna's best trial. Multi-objective: on the Pareto front, the trial
    with the highest success rate, ties broken by the shorter time, then the lower number.

    :param study: the study
    :return: the chosen trial
    """
    if len(study.directions) == 1:
        try:
            return study.best_trial
        except ValueError:
            raise ValueError(f"study {study.study_name!r} has no completed trial yet") from None
    front = study.best_trials
    if not front:
        raise ValueError(f"study {study.study_name!r} has no completed trial yet")
    return min(front, key=lambda t: (-t.values[0], t.values[1], t.number))


class _ConfigDumper(yaml.SafeDumper):
    """Block mappings, inline lists of scalars (``actor_net: [64, 64]``): reads like a hand-written config."""


def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    flow = all(not isinstance(item, (dict, list)) for item in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_ConfigDumper.add_representer(list, _represent_list)


def _set_path(data: dict[str, Any], dotted: str, value: Any) -> None:
    node = data
    *parents, leaf = dotted.split(".")
    for key in parents:
        child = node.get(key)
        if child is None:
            child = node[key] = {}
        if not isinstance(child, dict):
            raise ValueError(f"cannot write {dotted!r}: {key!r} in the base config is not a mapping")
        node = child
    node[leaf] = value


def tuned_config_data(
    base: Mapping[str, Any], space: SearchSpace, params: Mapping[str, Any]
) -> dict[str, Any]:
    """:return: a deep copy of the base config mapping with each tuned value written to its target path."""
    data = copy.deepcopy(dict(base))
    targets = {p.name: p.target for p in space.params}
    for name, value in params.items():
        if name not in targets:
            raise ValueError(f"parameter {name!r} of the trial is not in the search space {sorted(targets)}")
        _set_path(data, targets[name], value)
    return data


def write_tuned_config(
    study: optuna.Study,
    space: SearchSpace,
    base_config: str | Path,
    path: str | Path,
    validate: Callable[[Path], Any] | None = None,
    source: str | Path | None = None,
) -> Path:
    """Write the best trial's values into a copy of the base config file.

    :param study: the study
    :param space: its search space (maps parameter names to config paths)
    :param base_config: the config file the study tuned
    :param path: where to write the tuned config
    :param validate: called with the written path (e.g. :func:`sb3_mapf.config.load_config`)
        so that a config the pipeline would reject is reported here, not at training time
    :param source: the name of the base config for the header (default: ``base_config``),
        when ``base_config`` is a snapshot of it
    :return: the written path
    """
    trial = best_trial(study)
    base = yaml.safe_load(Path(base_config).read_text()) or {}
    if not isinstance(base, dict):
        raise ValueError(f"base config {str(base_config)!r} is not a YAML mapping")
    data = tuned_config_data(base, space, trial.params)
    values = ", ".join(f"{v:.6g}" for v in trial.values)
    header = (
        f"# Tuned by sb3-mapf tune: study {study.study_name!r}, trial {trial.number}, value(s) {values}.\n"
        f"# Base config: {source or base_config}. Tuned: {', '.join(sorted(trial.params))}.\n"
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.dump(data, Dumper=_ConfigDumper, sort_keys=False, width=100))
    if validate is not None:
        validate(path)
    return path


def _cell(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return ""
    return value


def write_trials_csv(study: optuna.Study, path: str | Path) -> Path:
    """Write one row per trial of the study.

    :param study: the study
    :param path: the CSV file
    :return: the written path
    """
    trials = sorted(study.get_trials(deepcopy=False), key=lambda t: t.number)
    param_names = sorted({name for t in trials for name in t.params})
    n_values = len(study.directions)
    value_names = ["value"] if n_values == 1 else [f"value_{i}" for i in range(n_values)]
    header = ["number", "state", *value_names, *(f"params_{n}" for n in param_names), *_METRIC_KEYS]
    header += list(EVALUATION_KEYS)
    header += ["retried_from", "worker", "error", "datetime_start", "duration_s"]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for t in trials:
            values = list(t.values) if t.values is not None else [""] * n_values
            duration = t.duration.total_seconds() if t.duration is not None else ""
            row = [t.number, t.state.name, *values, *(t.params.get(n, "") for n in param_names)]
            row += [t.user_attrs.get(k, "") for k in (*_METRIC_KEYS, *EVALUATION_KEYS)]
            row += [
                t.system_attrs.get("failed_trial", ""),
                t.user_attrs.get("worker", ""),
                t.user_attrs.get("error", ""),
                t.datetime_start.isoformat() if t.datetime_start else "",
                duration,
            ]
            writer.writerow([_cell(v) for v in row])
    return path


def pareto_front(study: optuna.Study) -> list[FrozenTrial]:
    """:return: the Pareto-optimal trials of a multi-objective study, by falling success rate."""
    return sorted(study.best_trials, key=lambda t: (-t.values[0], t.values[1], t.number))


def format_pareto_front(study: optuna.Study) -> str:
    """:return: the Pareto front as a text table (trial, success, time, parameters)."""
    lines = [f"{'trial':>5}  {'success':>7}  {'time (s)':>8}  parameters"]
    for t in pareto_front(study):
        params = ", ".join(f"{k}={v:.4g}" for k, v in sorted(t.params.items()))
        lines.append(f"{t.number:>5}  {t.values[0]:>7.3f}  {t.values[1]:>8.4f}  {params}")
    return "\n".join(lines)


def write_plots(study: optuna.Study, folder: str | Path) -> dict[str, Path | str]:
    """Save optimisation history, parameter importances and (multi-objective) Pareto front as PNG.

    A plot that the study cannot make yet (importances need two completed trials with
    differing parameters) is skipped with its reason instead of failing the command.

    :param study: the study
    :param folder: where the PNG files go
    :return: for each plot name the written path, or the reason it was skipped
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as ovm

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    multi = len(study.directions) > 1
    first: dict[str, Any] = {"target": lambda t: t.values[0], "target_name": "success rate"} if multi else {}
    plots: dict[str, Callable[[], Any]] = {
        "history": lambda: ovm.plot_optimization_history(study, **first),
        "importances": lambda: ovm.plot_param_importances(study, **first),
    }
    if multi:
        plots["pareto_front"] = lambda: ovm.plot_pareto_front(
            study, target_names=["success rate", "time (s)"]
        )
    done: dict[str, Path | str] = {}
    completed = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    for name, make in plots.items():
        if not completed:
            done[name] = "no completed trial"
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the matplotlib backend is marked experimental
                axes = make()
            figure = axes.figure if hasattr(axes, "figure") else axes.flat[0].figure
            figure.tight_layout()
            target = folder / f"{name}.png"
            figure.savefig(target, dpi=110)
            plt.close(figure)
            done[name] = target
        except (ValueError, RuntimeError, ZeroDivisionError) as error:
            done[name] = f"skipped: {error}"
    return done
