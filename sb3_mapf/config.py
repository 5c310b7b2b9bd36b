"""Experiment configuration: pydantic models, YAML loading and ``--set`` overrides.

One :class:`ExperimentConfig` describes a whole run: the env, the algorithm, the
training loop, the curriculum, the final evaluation, the trajectory picture and, for
``sb3-mapf benchmark``, the methods and seeds to compare. Every model forbids unknown
keys, so a typo in a YAML file is an error that names the key and the allowed ones
instead of a silently ignored setting.

Overrides use dotted paths and YAML-typed values, e.g. ``train.total_timesteps=2000``,
``env.start_target_range=[2, 6]``, ``curriculum.stages.0.episodes=50``.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    create_model,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from sb3_mapf import methods
from sb3_mapf.envs.dynamics import check_action_delay
from sb3_mapf.envs.rewards import RewardWeights
from sb3_mapf.planners.teacher import TEACHERS
from sb3_mapf.untrusted import UntrustedFileError, load_yaml, quote, yaml_error

__all__ = [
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
    "load_config",
    "parse_override",
    "save_config",
]


class ConfigError(ValueError):
    """A config file or override is invalid; the message names the key, the value and what is allowed."""


class _Strict(BaseModel):
    # validate_assignment so that code editing a loaded config cannot bypass the checks.
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


#: Largest team a config may ask for (the benchmark's big-map runs go to 1 024).
MAX_AGENTS = 4096


def _check_map(name: str) -> str:
    """A map name must resolve when the config loads, not at stage 2 of a training run."""
    from sb3_mapf.envs.maps import get_map

    get_map(name)  # raises ValueError naming the map and the kinds of names allowed
    return name


def _check_range(value: tuple[float, float] | None) -> tuple[float, float] | None:
    if value is not None and not 0 <= value[0] <= value[1]:
        raise ValueError(f"must be [lo, hi] with 0 <= lo <= hi, got {list(value)}")
    return value


def _one_of(allowed: Callable[[], tuple[str, ...]]) -> AfterValidator:
    """Accept a value of ``allowed()``, looked up at validation time so that a method registered after
    import counts; the error reads like pydantic's own for a ``Literal``."""

    def check(value: str) -> str:
        options = allowed()
        if value not in options:
            raise PydanticCustomError(
                "literal_error", "Input should be {expected}", {"expected": methods.format_choices(options)}
            )
        return value

    return AfterValidator(check)


#: ``algo.name``, ``algo.policy``, ``benchmark.methods`` entries: what :mod:`sb3_mapf.methods` allows.
AlgorithmName = Annotated[str, _one_of(methods.algorithm_names)]
PolicyName = Annotated[str, _one_of(methods.policy_names)]
MethodName = Annotated[str, _one_of(methods.method_names)]


def _benchmark_method(value: str) -> str:
    """A registry name, or a trained model (``pretrained:NAME``, a model file or run directory) whose
    name and file are checked now (:func:`sb3_mapf.methods.model_method`), not after an hour of runs."""
    if methods.is_model_name(value):
        methods.model_method(value)  # ValueError: an unknown shipped model, a missing file
        return value
    options = methods.method_names()
    if value not in options:
        raise PydanticCustomError(
            "literal_error",
            "Input should be {expected}, or {models}",
            {"expected": methods.format_choices(options), "models": methods.MODEL_CHOICES},
        )
    return value


#: A ``benchmark.methods`` entry: a method of the registry or a trained model, evaluated as it is.
BenchmarkMethod = Annotated[str, AfterValidator(_benchmark_method)]

# A weight's description is its ``:param`` line in the RewardWeights docstring (the one home of the
# weights, their defaults and their meaning).
_WEIGHT_DOCS = dict(
    line.strip()[len(":param ") :].split(": ", 1)
    for line in (RewardWeights.__doc__ or "").splitlines()
    if line.strip().startswith(":param ")
)
# Decay rates must not be negative (a negative k1 or k2 would reward distance or closeness).
_NON_NEGATIVE = ("k1", "k2")

RewardConfig = create_model(
    "RewardConfig",
    __base__=_Strict,
    __doc__="The seven reward weights of Eq. 19 / Table 2: :class:`~sb3_mapf.envs.rewards.RewardWeights`.",
    **{
        f.name: (
            float,
            Field(f.default, ge=0 if f.name in _NON_NEGATIVE else None, description=_WEIGHT_DOCS.get(f.name)),
        )
        for f in dataclasses.fields(RewardWeights)
    },
)


class EnvConfig(_Strict):
    """Keyword arguments of ``mapf_v0.parallel_env``; ``None`` keeps the env's own default."""

    n_agents: int = Field(3, ge=1, le=MAX_AGENTS)
    map_name: str = "env1"

    @field_validator("map_name")
    @classmethod
    def _known_map(cls, value: str) -> str:
        return _check_map(value)

    # "auto": the step limit follows the map (mapf_v0.auto_max_steps); None: the env's default, "auto"
    max_steps: Annotated[int, Field(ge=1)] | Literal["auto"] | None = None
    dt: float | None = Field(None, gt=0)
    max_speed: float | None = Field(None, gt=0)
    agent_radius: float | None = Field(None, gt=0)
    goal_tolerance: float | None = Field(None, gt=0)
    cell_size: float | None = Field(None, gt=0)
    start_target_range: tuple[float, float] | None = None
    # The learner's gamma for the terminal completion at success (see sb3_mapf.envs.rewards):
    # set algo.gamma and this together; null turns the completion off (plain Eq. 19). Unlike the
    # fields above, null is a value here, so the default is spelled out (the env's, the paper's gamma).
    success_discount: float | None = Field(0.95, ge=0, lt=1)
    # What the observation's expert one-hot (and the reward's expert term) shows: the blind A*
    # move (the paper) or that move made safe against the agents in view (sb3_mapf.envs.world).
    guide: Literal["astar", "yield"] = "astar"
    # A centralized teacher for training (sb3_mapf.planners.teacher): its action per agent, from the
    # whole world state, goes into info["teacher_action"], never into the observation. Evaluation
    # envs are built without it. Used by algo.kwargs bc_source: teacher / teacher_rollout_prob.
    # The names are sb3_mapf.planners.teacher.TEACHERS.
    teacher: Literal[TEACHERS] | None = None  # type: ignore[valid-type]
    # Optional observation channels after the paper's 279 values (sb3_mapf.envs.layout.OBS_EXTRAS):
    # cost_to_go, neighbour_motion. Empty: the paper's observation.
    obs_extras: list[Literal["cost_to_go", "neighbour_motion"]] = Field(default_factory=list)
    # Robot dynamics (sb3_mapf.envs.dynamics; null/0: the kinematic world): acceleration limit per
    # axis in cells/step^2 (x cell_size / dt^2 = m/s^2), actuation delay in steps (an int or [lo, hi]
    # drawn per agent and episode), std of the observed positions' noise in cells.
    max_accel: float | None = Field(None, gt=0)
    action_delay: Annotated[int, Field(ge=0)] | tuple[int, int] = 0
    obs_noise: float = Field(0.0, ge=0, allow_inf_nan=False)
    # A safety shield (sb3_mapf.envs.mapf_v0 SHIELDS): "yield" executes the actions made safe by
    # the yield rule (decentralized, so evaluation keeps it); info["executed_action"]. Null: none.
    shield: Literal["yield"] | None = None
    reward: RewardConfig = Field(default_factory=RewardConfig)

    @field_validator("action_delay")
    @classmethod
    def _valid_delay(cls, value: int | tuple[int, int]) -> int | tuple[int, int]:
        check_action_delay(value)
        return value

    @field_validator("start_target_range")
    @classmethod
    def _valid_range(cls, value: tuple[float, float] | None) -> tuple[float, float] | None:
        return _check_range(value)

    def env_kwargs(self, **replace: Any) -> dict[str, Any]:
        """Keyword arguments for ``mapf_v0.parallel_env`` / ``make_vec_env`` (``RewardWeights`` built here).

        :param replace: entries that take precedence (e.g. ``map_name`` or ``n_agents`` for evaluation)
        """
        kwargs: dict[str, Any] = {"n_agents": self.n_agents, "map_name": self.map_name}
        for key in (
            "max_steps",
            "dt",
            "max_speed",
            "agent_radius",
            "goal_tolerance",
            "cell_size",
            "start_target_range",
        ):
            value = getattr(self, key)
            if value is not None:
                kwargs[key] = tuple(value) if key == "start_target_range" else value
        kwargs["success_discount"] = self.success_discount
        kwargs["guide"] = self.guide
        # only when set, so that configs without dynamics build the env they always built
        if self.max_accel is not None:
            kwargs["max_accel"] = self.max_accel
        if self.action_delay != 0:
            kwargs["action_delay"] = self.action_delay
        if self.obs_noise != 0:
            kwargs["obs_noise"] = self.obs_noise
        if self.teacher is not None:
            kwargs["teacher"] = self.teacher
        if self.obs_extras:
            kwargs["obs_extras"] = tuple(self.obs_extras)
        if self.shield is not None:
            kwargs["shield"] = self.shield
        kwargs["reward_weights"] = RewardWeights(**self.reward.model_dump())
        kwargs.update(replace)
        return kwargs


class AlgoConfig(_Strict):
    """The learner. ``None`` keeps the algorithm's own default; ``kwargs`` passes anything else through."""

    name: AlgorithmName = "maddpg"
    policy: PolicyName = Field(
        "MlpPolicy",
        description="MlpPolicy: central critic; IndependentPolicy: critic sees own obs/action only",
    )
    learning_rate: float | None = Field(None, gt=0)
    buffer_size: int | None = Field(None, ge=1)
    learning_starts: int | None = Field(None, ge=0)
    batch_size: int | None = Field(None, ge=1)
    tau: float | None = Field(None, gt=0, le=1)
    gamma: float | None = Field(None, ge=0, le=1)
    train_freq: int | None = Field(None, ge=1)
    gradient_steps: int | None = Field(None, ge=-1)
    action_scheme: Literal["gaussian_argmax", "gumbel_softmax"] | None = Field(
        None, description="discrete relaxation: the paper's Gaussian noise + argmax, or Gumbel-softmax"
    )
    exploration_std: float | None = Field(None, ge=0, description="std of the Gaussian exploration noise")
    actor_net: list[int] | None = Field(None, description="hidden widths of the shared actor")
    critic_net: list[int] | None = Field(None, description="hidden widths of the central critic")
    bc_pretrain_steps: int | None = Field(
        None,
        ge=0,
        description="behaviour-cloning gradient steps on the bc_source's labels before RL (the MADDPG "
        "family: on its warm-up buffer; the benchmark's ppo_bc / dqn_bc: the same; training/pretrain.py)",
    )
    # the values of sb3_mapf.maddpg.labels.BC_SOURCES (spelled out: this module does not import torch)
    bc_source: Literal["guide", "teacher"] | None = Field(
        None, description="what behaviour cloning imitates: the observation's guide one-hot or env.teacher"
    )
    device: str = "auto"
    kwargs: dict[str, Any] = Field(default_factory=dict, description="extra keyword arguments for the class")

    @model_validator(mode="before")
    @classmethod
    def _bc_options_from_kwargs(cls, data: Any) -> Any:
        # Configs written before these were fields give them in algo.kwargs: they move to their field,
        # so the loaded config has one home for each (given in both places, they must agree).
        if not isinstance(data, dict) or not isinstance(data.get("kwargs"), dict):
            return data
        data, extra = dict(data), dict(data["kwargs"])
        for key in ("bc_pretrain_steps", "bc_source"):
            if key not in extra:
                continue
            value = extra.pop(key)
            if data.get(key) is not None and data[key] != value:
                raise ValueError(
                    f"algo.{key} = {data[key]!r} and algo.kwargs.{key} = {value!r} disagree; give one"
                )
            data[key] = value
        data["kwargs"] = extra
        return data

    @field_validator("actor_net", "critic_net")
    @classmethod
    def _positive_widths(cls, value: list[int] | None) -> list[int] | None:
        if value is not None and (not value or any(w < 1 for w in value)):
            raise ValueError(f"must be a non-empty list of positive layer widths, got {value}")
        return value


class CurriculumStage(_Strict):
    """One stage: a map for a number of episodes, the start–target range growing from begin to end."""

    map_name: str

    @field_validator("map_name")
    @classmethod
    def _known_map(cls, value: str) -> str:
        return _check_map(value)

    episodes: int = Field(ge=1, description="episodes (per env copy, summed over copies) spent on this stage")
    range_begin: tuple[float, float] | None = Field(None, description="start–target range at stage start")
    range_end: tuple[float, float] | None = Field(None, description="range at stage end (default: begin)")
    # strict: 2.5 or "8" agents is a mistake to name, not a value to round (pydantic would take 8.0)
    n_agents: int | None = Field(
        None,
        ge=1,
        le=MAX_AGENTS,
        strict=True,
        description="agents per env copy in this stage (default: env.n_agents); a change of team size ends "
        "learn() at the stage boundary and goes on with a new vec env (needs a critic that fits any N)",
    )

    @field_validator("range_begin", "range_end")
    @classmethod
    def _valid_ranges(cls, value: tuple[float, float] | None) -> tuple[float, float] | None:
        return _check_range(value)

    @model_validator(mode="after")
    def _end_needs_begin(self) -> CurriculumStage:
        if self.range_end is not None and self.range_begin is None:
            raise ValueError("range_end is set but range_begin is not; give both or only range_begin")
        return self


class CurriculumConfig(_Strict):
    """Map/range schedule by episode count (paper §5 Case 2: env1 → env5, 1000 episodes each)."""

    enabled: bool = False
    stages: list[CurriculumStage] = Field(default_factory=list)
    growth_steps: int = Field(10, ge=1, description="range updates per stage (each is one env_method call)")
    stop_at_end: bool = Field(
        False,
        description="end training when the stages' episodes are all played (the paper counts its budget in "
        "episodes); train.total_timesteps stays an upper bound",
    )

    @model_validator(mode="after")
    def _stages_when_enabled(self) -> CurriculumConfig:
        if self.enabled and not self.stages:
            raise ValueError("curriculum.enabled is true but curriculum.stages is empty")
        return self


class TrainConfig(_Strict):
    """The training loop."""

    total_timesteps: int = Field(100_000, ge=1, description="as counted by the algorithm's learn()")
    n_envs: int = Field(4, ge=1, description="env copies (each holds env.n_agents agents)")
    num_cpus: int = Field(0, ge=0, description="worker processes for the copies (0 = in-process)")
    seed: int = 0
    checkpoint_freq: int = Field(0, ge=0, description="save every this many learn() steps (0 = never)")
    log_interval: int = Field(10, ge=1, description="episodes between logger dumps")
    loggers: list[Literal["stdout", "csv", "tensorboard", "log", "json"]] = ["stdout", "csv", "tensorboard"]
    progress_bar: bool = False
    verbose: int = Field(1, ge=0, le=2)
    torch_threads: int | None = Field(
        None, ge=1, description="torch CPU threads while training (1 is fastest on small, shared CPUs)"
    )


class EvalConfig(_Strict):
    """Evaluation after training (``sb3-mapf train``) and the defaults of ``sb3-mapf evaluate``."""

    enabled: bool = True
    maps: list[str] = Field(default_factory=lambda: ["env1", "env2", "env3", "env4", "env5"], min_length=1)
    agents: list[int] = Field(default_factory=lambda: [3], min_length=1)
    episodes: int = Field(100, ge=1)
    seed: int = 12345
    start_target_range: tuple[float, float] | None = None
    deterministic: bool = True
    scenarios: dict[str, str] = Field(
        default_factory=dict,
        description="map -> MovingAI .scen (path or shipped name): that map's first episodes are the "
        "file's blocks of K agents, the rest seeded random instances",
    )

    @field_validator("maps")
    @classmethod
    def _known_maps(cls, value: list[str]) -> list[str]:
        return [_check_map(name) for name in value]

    @model_validator(mode="after")
    def _scenarios_fit(self) -> EvalConfig:
        from sb3_mapf.envs.scenario import load_scenario

        for map_name, scen in self.scenarios.items():
            if map_name not in self.maps:
                raise ValueError(f"scenarios names map {map_name!r}, which is not in maps {self.maps}")
            load_scenario(scen)  # a missing or malformed file fails here, naming file and line
        return self

    @field_validator("start_target_range")
    @classmethod
    def _valid_range(cls, value: tuple[float, float] | None) -> tuple[float, float] | None:
        return _check_range(value)

    @field_validator("agents")
    @classmethod
    def _positive_agents(cls, value: list[int]) -> list[int]:
        if any(n < 1 for n in value):
            raise ValueError(f"agent counts must be >= 1, got {value}")
        return value


class RenderConfig(_Strict):
    """The trajectory picture written after training."""

    enabled: bool = True
    map_name: str = "env1"
    n_agents: int = Field(3, ge=1, le=MAX_AGENTS)
    seed: int = 0
    out: str = "trajectory.png"

    @field_validator("map_name")
    @classmethod
    def _known_map(cls, value: str) -> str:
        return _check_map(value)

    @field_validator("out")
    @classmethod
    def _known_suffix(cls, value: str) -> str:
        if Path(value).suffix.lower() not in (".png", ".gif"):
            raise ValueError(f"must end in .png or .gif, got {value!r}")
        return value


class BenchmarkConfig(_Strict):
    """``sb3-mapf benchmark``: methods compared with the same budget, seeds and evaluation episodes."""

    methods: list[BenchmarkMethod] = Field(
        default_factory=lambda: list(methods.method_names()),
        min_length=1,
        description="registered methods (sb3_mapf.methods.METHODS) and trained models evaluated without "
        "training: pretrained:NAME (sb3_mapf.models) or a model .zip / run directory",
    )
    seeds: list[int] = Field(default_factory=lambda: [0, 1, 2], min_length=1)
    report: Literal["paper", "field"] = Field(
        "paper",
        description="paper: Tables 3-4 per team size beside the paper's; field: per map, success rate and "
        "costs against K with a success-against-K plot (the MovingAI benchmark's form)",
    )
    method_kwargs: dict[MethodName, dict[str, Any]] = Field(
        default_factory=dict,
        description="per learned method, constructor arguments over its registry defaults "
        "(sb3_mapf.methods.METHODS), e.g. {ppo: {learning_rate: 3.0e-4}}",
    )

    @field_validator("method_kwargs")
    @classmethod
    def _learned_only(cls, value: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        untrained = [name for name in value if not methods.get_method(name).needs_training]
        if untrained:
            learned = list(methods.method_names(["learned"]))
            raise ValueError(f"{untrained} take no arguments; method_kwargs is for learned methods {learned}")
        return value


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
