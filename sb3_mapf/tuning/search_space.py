"""Search-space files: which config values a study tunes, over which ranges.

A search space is a YAML mapping with one required key, ``params``; each entry names a
parameter and gives its range::

    params:
      k1: {low: 1.0, high: 100.0, log: true}      # -> env.reward.k1
      k3: {low: 0.0, high: 1.0}
      learning_rate: {low: 1.0e-4, high: 3.0e-3, log: true}
      batch_size: {low: 256, high: 2048, type: int, log: true}
    enqueue_defaults: true                         # first trial = the paper's weights

Known names map to a config path (``KNOWN_TARGETS``); any other name needs an explicit
``target: section.field``. Every mistake is reported up front with the parameter's name,
before a single trial trains.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import optuna
import yaml

from sb3_mapf.envs.rewards import RewardWeights

# The seven reward weights of Eq. 19 (their defaults, Table 2, live in RewardWeights) are in the env
# config; the optional training hyperparameters in the algorithm config.
PAPER_REWARD_WEIGHTS: dict[str, float] = RewardWeights().as_dict()
KNOWN_TARGETS: dict[str, str] = {
    **{name: f"env.reward.{name}" for name in PAPER_REWARD_WEIGHTS},
    "learning_rate": "algo.learning_rate",
    "tau": "algo.tau",
    "gamma": "algo.gamma",
    "batch_size": "algo.batch_size",
    "exploration_std": "algo.exploration_std",
}
_ENTRY_KEYS = {"low", "high", "log", "step", "type", "target"}
_TOP_KEYS = {"params", "enqueue_defaults"}


class SearchSpaceError(ValueError):
    """A search-space file or mapping that cannot be used; the message names the culprit."""


@dataclass(frozen=True)
class ParamSpec:
    """The range of one tuned parameter.

    :param name: name of the Optuna parameter (``k1``, ``learning_rate``, ...)
    :param target: dotted config path the sampled value is written to
    :param low: lower bound (inclusive)
    :param high: upper bound (inclusive)
    :param log: sample on a log scale (needs ``low > 0``)
    :param step: discretisation step (not with ``log``)
    :param kind: ``"float"`` or ``"int"``
    """

    name: str
    target: str
    low: float
    high: float
    log: bool = False
    step: float | None = None
    kind: str = "float"

    def distribution(self) -> optuna.distributions.BaseDistribution:
        """:return: the Optuna distribution for this range."""
        if self.kind == "int":
            return optuna.distributions.IntDistribution(
                int(self.low), int(self.high), log=self.log, step=int(self.step or 1)
            )
        return optuna.distributions.FloatDistribution(self.low, self.high, log=self.log, step=self.step)

    def suggest(self, trial: optuna.Trial) -> float | int:
        """:return: the trial's value for this parameter."""
        if self.kind == "int":
            return trial.suggest_int(
                self.name, int(self.low), int(self.high), log=self.log, step=int(self.step or 1)
            )
        return trial.suggest_float(self.name, self.low, self.high, log=self.log, step=self.step)


@dataclass(frozen=True)
class SearchSpace:
    """A validated set of parameter ranges.

    :param params: the ranges, in file order
    :param enqueue_defaults: let the first trial of a new study try the paper's reward weights
        (clipped to nothing: they must lie in the ranges), so that the tuned result is never
        worse than the defaults on the tuning evaluation
    """

    params: tuple[ParamSpec, ...]
    enqueue_defaults: bool = False
    raw: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def names(self) -> list[str]:
        """:return: the parameter names."""
        return [p.name for p in self.params]

    def suggest(self, trial: optuna.Trial) -> dict[str, float | int]:
        """:return: the trial's value for every parameter, by name."""
        return {p.name: p.suggest(trial) for p in self.params}

    def overrides(self, values: Mapping[str, float | int]) -> list[str]:
        """Turn sampled values into ``path=value`` overrides for :func:`sb3_mapf.config.load_config`.

        :param values: parameter values by name (a trial's ``params``)
        :return: one ``target=value`` string per parameter
        """
        by_name = {p.name: p for p in self.params}
        unknown = sorted(set(values) - set(by_name))
        if unknown:
            raise SearchSpaceError(f"values for parameters not in the search space: {unknown}")
        return [f"{by_name[name].target}={_format(value)}" for name, value in values.items()]

    def default_trial(self) -> dict[str, float]:
        """:return: the paper's value of every reward weight in the space (the enqueued first trial)."""
        return {p.name: PAPER_REWARD_WEIGHTS[p.name] for p in self.params if p.name in PAPER_REWARD_WEIGHTS}


def _format(value: float | int) -> str:
    # repr keeps every digit of a float, so the tuned config holds exactly the trial's value.
    return repr(int(value)) if isinstance(value, int) else repr(float(value))


def _number(name: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SearchSpaceError(f"parameter {name!r}: {key} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise SearchSpaceError(f"parameter {name!r}: {key} must be finite, got {value!r}")
    return float(value)


def _parse_entry(name: str, entry: Any) -> ParamSpec:
    if not isinstance(entry, Mapping):
        raise SearchSpaceError(
            f"parameter {name!r}: expected a mapping like {{low: 0.1, high: 1.0, log: true}}, got {entry!r}"
        )
    extra = sorted(set(entry) - _ENTRY_KEYS)
    if extra:
        raise SearchSpaceError(f"parameter {name!r}: unknown keys {extra}; allowed: {sorted(_ENTRY_KEYS)}")
    target = entry.get("target", KNOWN_TARGETS.get(name))
    if target is None:
        raise SearchSpaceError(
            f"unknown parameter {name!r}: known parameters are {sorted(KNOWN_TARGETS)}; "
            "any other one needs an explicit 'target: section.field' config path"
        )
    if not isinstance(target, str) or not all(part.isidentifier() for part in target.split(".")):
        raise SearchSpaceError(f"parameter {name!r}: target must be a dotted config path, got {target!r}")
    for key in ("low", "high"):
        if key not in entry:
            raise SearchSpaceError(f"parameter {name!r}: missing {key!r}")
    low, high = _number(name, "low", entry["low"]), _number(name, "high", entry["high"])
    if not low < high:
        raise SearchSpaceError(f"parameter {name!r}: low ({low}) must be smaller than high ({high})")
    log = entry.get("log", False)
    if not isinstance(log, bool):
        raise SearchSpaceError(f"parameter {name!r}: log must be true or false, got {log!r}")
    if log and low <= 0:
        raise SearchSpaceError(f"parameter {name!r}: a log-scale range needs low > 0, got low={low}")
    kind = entry.get("type", "float")
    if kind not in ("float", "int"):
        raise SearchSpaceError(f"parameter {name!r}: type must be 'float' or 'int', got {kind!r}")
    step = entry.get("step")
    if step is not None:
        step = _number(name, "step", step)
        if step <= 0:
            raise SearchSpaceError(f"parameter {name!r}: step must be positive, got {step}")
        if log:
            raise SearchSpaceError(f"parameter {name!r}: step and log cannot be combined")
    if kind == "int" and not (low.is_integer() and high.is_integer() and (step is None or step.is_integer())):
        raise SearchSpaceError(f"parameter {name!r}: an int range needs integer low, high and step")
    return ParamSpec(name=name, target=target, low=low, high=high, log=log, step=step, kind=kind)


def parse_search_space(data: Any, source: str = "search space") -> SearchSpace:
    """Validate a search-space mapping (the parsed YAML).

    :param data: the mapping
    :param source: where it came from, for error messages
    :return: the validated space
    """
    if not isinstance(data, Mapping):
        raise SearchSpaceError(f"{source}: expected a mapping with a 'params' key, got {type(data).__name__}")
    extra = sorted(set(data) - _TOP_KEYS)
    if extra:
        raise SearchSpaceError(f"{source}: unknown top-level keys {extra}; allowed: {sorted(_TOP_KEYS)}")
    params = data.get("params")
    if not isinstance(params, Mapping) or not params:
        raise SearchSpaceError(f"{source}: 'params' must be a non-empty mapping of parameter ranges")
    try:
        specs = tuple(_parse_entry(str(name), entry) for name, entry in params.items())
    except SearchSpaceError as error:
        raise SearchSpaceError(f"{source}: {error}") from None
    targets = [s.target for s in specs]
    doubled = sorted({t for t in targets if targets.count(t) > 1})
    if doubled:
        raise SearchSpaceError(f"{source}: several parameters write the same config path {doubled}")
    enqueue = data.get("enqueue_defaults", False)
    if not isinstance(enqueue, bool):
        raise SearchSpaceError(f"{source}: enqueue_defaults must be true or false, got {enqueue!r}")
    space = SearchSpace(params=specs, enqueue_defaults=enqueue, raw=dict(data))
    if enqueue:
        for spec in specs:
            default = PAPER_REWARD_WEIGHTS.get(spec.name)
            if default is not None and not spec.low <= default <= spec.high:
                raise SearchSpaceError(
                    f"{source}: enqueue_defaults is on but the paper's {spec.name}={default} "
                    f"lies outside [{spec.low}, {spec.high}]"
                )
    return space


def load_search_space(path: str | Path) -> SearchSpace:
    """Read and validate a search-space YAML file.

    :param path: the file
    :return: the validated space
    """
    path = Path(path)
    if not path.is_file():
        raise SearchSpaceError(f"search-space file {str(path)!r} does not exist")
    with path.open() as handle:
        try:
            data = yaml.safe_load(handle)
        except yaml.YAMLError as error:
            raise SearchSpaceError(f"{path}: not valid YAML: {error}") from None
    return parse_search_space(data, source=str(path))
