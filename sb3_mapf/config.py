"""Experiment configuration: pydantic models, YAML loading and ``--set`` overrides.

One :class:`ExperimentConfig` describes a whole run: the env, the algorithm, the
training loop, the curriculum, the final evaluation, the trajectory picture and, for
``sb3-mapf benchmark``, the methods and seeds to compare. Every model forbids unknown
keys, so a typo in a YAML file is an error that names the key and the allowed ones
instead of a silently ignored setting.

Overrides use dotted paths and YAML-typed values, e.g. ``train.total_timesteps=2000``,
``env.start_target_range=[2, 6]``, ``curriculum.stages.0.episodes=50``.

The sections are :mod:`sb3_mapf.config_sections` (imported here: ``from sb3_mapf.config import
EnvConfig`` works), the allowed values of their named choices :mod:`sb3_mapf.config_choices`.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, Field, ValidationError, field_validator, model_validator

from sb3_mapf import methods
from sb3_mapf.config_sections import (
    MAX_AGENTS,
    AlgoConfig,
    BenchmarkConfig,
    CurriculumConfig,
    CurriculumStage,
    EnvConfig,
    EvalConfig,
    RenderConfig,
    RewardConfig,
    TrainConfig,
    _Strict,
)
from sb3_mapf.untrusted import UntrustedFileError, load_yaml, quote, yaml_error

__all__ = [
    "MAX_AGENTS",
    "AlgoConfig",
    "BenchmarkConfig",
    "ConfigError",
    "CurriculumConfig",
    "CurriculumStage",
    "EnvConfig",
    "EvalConfig",
    "ExperimentConfig",
    "RenderConfig",
    "RewardConfig",
    "TrainConfig",
    "apply_overrides",
    "config_to_dict",
    "load_config",
    "parse_override",
    "save_config",
]


class ConfigError(ValueError):
    """A config file or override is invalid; the message names the key, the value and what is allowed."""


class ExperimentConfig(_Strict):
    """A whole experiment. Every section has defaults; a YAML file overrides what it names."""

    name: str = Field("experiment", description="the run's name: runs/<name> unless --run-dir says otherwise")
    env: EnvConfig = Field(default_factory=EnvConfig)
    algo: AlgoConfig = Field(default_factory=AlgoConfig)
    train: TrainConfig = Field(default_factory=TrainConfig)
    curriculum: CurriculumConfig = Field(default_factory=CurriculumConfig)
    eval: EvalConfig = Field(default_factory=EvalConfig)
    render: RenderConfig = Field(default_factory=RenderConfig)
    benchmark: BenchmarkConfig = Field(default_factory=BenchmarkConfig)

    def team_sizes(self) -> list[int]:
        """Agents per env copy in each curriculum stage (``env.n_agents`` where a stage gives none);
        ``[env.n_agents]`` without a curriculum."""
        if not self.curriculum.enabled:
            return [self.env.n_agents]
        return [s.n_agents if s.n_agents is not None else self.env.n_agents for s in self.curriculum.stages]

    @model_validator(mode="after")
    def _team_change_needs_a_critic_for_any_n(self) -> ExperimentConfig:
        sizes = list(dict.fromkeys(self.team_sizes()))
        if len(sizes) < 2:
            return self
        aliases = methods.algorithm_class(self.algo.name).policy_aliases
        fits_any = [name for name, cls in aliases.items() if _critic_fits_any_team(cls)]
        if not _critic_fits_any_team(aliases[self.algo.policy]):
            raise ValueError(
                f"curriculum.stages change the team size ({' -> '.join(map(str, sizes))} agents per env "
                f"copy), but algo.policy {self.algo.policy!r} has a critic whose input is N * (obs + "
                f"action), fixed by N; for a growing team use a policy whose critic fits any N: "
                f"{', '.join(fits_any)} "
                "(or give every stage the same n_agents)"
            )
        return self

    @field_validator("name")
    @classmethod
    def _plain_name(cls, value: str) -> str:
        # the name becomes a directory under runs/: it must not climb out of it or be a path
        if not value or value in (".", "..") or any(c in value for c in "/\\\0") or value.strip() != value:
            raise ValueError(
                f"must be a plain directory name (no '/', '\\', '..' or surrounding spaces), got {value!r}"
            )
        return value


def _critic_fits_any_team(policy_class: type) -> bool:
    """Whether a policy class's critic has weights that fit any number of agents (``any_team_size``)."""
    return bool(getattr(getattr(policy_class, "critic_class", None), "any_team_size", False))


# --------------------------------------------------------------------------- errors


def _model_at(loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The pydantic model that owns the field at ``loc`` (to list its allowed keys)."""
    model: Any = ExperimentConfig
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        field = model.model_fields.get(part) if isinstance(model, type) else None
        if field is None:
            return None
        annotation = field.annotation
        # list[CurriculumStage] -> CurriculumStage
        args = getattr(annotation, "__args__", None)
        if args and isinstance(args[0], type) and issubclass(args[0], BaseModel):
            annotation = args[0]
        if not (isinstance(annotation, type) and issubclass(annotation, BaseModel)):
            return None
        model = annotation
    return model


def _format_error(err: Any) -> str:
    loc = tuple(err["loc"])
    path = ".".join(str(p) for p in loc) or "<top level>"
    if err["type"] == "extra_forbidden":
        owner = _model_at(loc)
        allowed = ", ".join(owner.model_fields) if owner is not None else "?"
        return f"{path}: unknown key {loc[-1]!r}; allowed keys: {allowed}"
    value = err.get("input")
    shown = "" if isinstance(value, dict) else f" = {quote(value)}"
    return f"{path}{shown}: {err['msg']}"


def _validate(data: Any, source: str) -> ExperimentConfig:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping of sections, got {type(data).__name__}")
    try:
        return ExperimentConfig.model_validate(data)
    except ValidationError as exc:
        lines = [_format_error(e) for e in exc.errors()]
        raise ConfigError(f"invalid config ({source}): " + "; ".join(lines)) from None


# --------------------------------------------------------------------------- overrides


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``"a.b.c=value"`` into the key path and the YAML-typed value.

    :param text: ``dotted.path=value``; the value is parsed as YAML (``3`` → int, ``[1, 2]`` → list)
    :return: the key path and the value
    """
    if "=" not in text:
        raise ConfigError(f"override {quote(text)} must look like dotted.key=value, e.g. train.seed=1")
    key, raw = text.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise ConfigError(f"override {quote(text)} has an empty key component")
    try:
        value = load_yaml(raw, f"override {quote(text)}") if raw.strip() else None
    except UntrustedFileError as exc:
        raise ConfigError(str(exc)) from None
    except yaml.YAMLError as exc:
        raise ConfigError(
            f"override {quote(text)}: the value is not valid YAML ({yaml_error(exc)})"
        ) from None
    return parts, value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``dotted.key=value`` overrides to a raw config mapping (a copy is returned).

    Integer components index lists (``curriculum.stages.0.episodes=10``). Unknown keys are
    left for validation to reject with the list of allowed keys.

    :param data: the raw mapping, as loaded from YAML
    :param overrides: the override strings
    """
    data = copy.deepcopy(data)
    for text in overrides:
        parts, value = parse_override(text)
        node: Any = data
        for i, part in enumerate(parts[:-1]):
            where = ".".join(parts[: i + 1])
            if isinstance(node, list):
                node = node[_list_index(node, part, where, text)]
                continue
            if not isinstance(node, dict):
                raise ConfigError(
                    f"override {quote(text)}: {'.'.join(parts[:i]) or 'top level'} is not a section"
                )
            if node.get(part) is None:
                # A section the YAML left out (defaults apply): create it so the key can be set.
                node[part] = {}
            node = node[part]
        last = parts[-1]
        if isinstance(node, list):
            node[_list_index(node, last, ".".join(parts), text)] = value
        elif isinstance(node, dict):
            node[last] = value
        else:
            raise ConfigError(f"override {quote(text)}: {'.'.join(parts[:-1])} is a value, not a section")
    return data


def _list_index(node: list[Any], part: str, where: str, text: str) -> int:
    try:
        index = int(part)
    except ValueError:
        raise ConfigError(f"override {quote(text)}: {where} indexes a list; use an integer index") from None
    if not -len(node) <= index < len(node):
        raise ConfigError(f"override {quote(text)}: index {index} out of range for a list of {len(node)}")
    return index


# --------------------------------------------------------------------------- load / save


def load_config(path: str | Path | None = None, overrides: list[str] | None = None) -> ExperimentConfig:
    """Load and validate an experiment config.

    :param path: a YAML file; ``None`` starts from the defaults
    :param overrides: ``dotted.key=value`` strings applied before validation
    :return: the validated config
    :raises ConfigError: on a missing file, invalid YAML, an unknown key or a bad value
    """
    source = "defaults"
    data: Any = {}
    if path is not None:
        path = Path(path)
        source = str(path)
        if not path.is_file():
            raise ConfigError(f"config file {str(path)!r} does not exist")
        try:
            data = load_yaml(path.read_text(encoding="utf-8-sig"), str(path)) or {}
        except UntrustedFileError as exc:
            raise ConfigError(str(exc)) from None
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML ({yaml_error(exc)})") from None
        except UnicodeDecodeError as exc:
            raise ConfigError(
                f"{path}: not a text file (byte {exc.start} is not UTF-8): give a YAML config"
            ) from None
        if not isinstance(data, dict):
            raise ConfigError(
                f"{path}: the top level must be a mapping of sections, not {type(data).__name__}"
            )
    if overrides:
        data = apply_overrides(data, list(overrides))
        source += " with overrides " + " ".join(overrides)
    return _validate(data, source)


def config_to_dict(config: ExperimentConfig) -> dict[str, Any]:
    """The resolved config as plain YAML-able data (tuples become lists)."""
    return config.model_dump(mode="json")


def save_config(config: ExperimentConfig, path: str | Path) -> None:
    """Write the resolved config as YAML; :func:`load_config` reads it back to an equal config."""
    Path(path).write_text(yaml.safe_dump(config_to_dict(config), sort_keys=False))
