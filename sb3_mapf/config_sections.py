"""The sections of an experiment config: env, algo, train, curriculum, eval, render, benchmark.

Each is a strict pydantic model (unknown keys are errors that name the allowed ones); the whole
experiment, loading and overrides are :mod:`sb3_mapf.config`. Named choices (guides, shields, teachers,
action schemes, methods, ...) are validated against their registries (:mod:`sb3_mapf.config_choices`),
and defaults shared with other layers come from where they live (:mod:`sb3_mapf.defaults`,
:class:`~sb3_mapf.envs.rewards.RewardWeights`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model, field_validator, model_validator

from sb3_mapf import methods
from sb3_mapf.config_choices import (
    ActionSchemeName,
    AlgorithmName,
    ArrivalName,
    BcSourceName,
    BenchmarkMethod,
    GuideName,
    MethodName,
    ObsExtraName,
    PhysicsName,
    PolicyName,
    ShieldName,
    TeacherName,
)
from sb3_mapf.defaults import GAMMA
from sb3_mapf.envs.dynamics import check_action_delay
from sb3_mapf.envs.options import FLAT_ARGUMENTS, PhysicsOptions
from sb3_mapf.envs.rewards import RewardWeights

__all__ = [
    "MAX_AGENTS",
    "REMOVED_ALGO_OPTIONS",
    "AlgoConfig",
    "BenchmarkConfig",
    "CurriculumConfig",
    "CurriculumStage",
    "EnvConfig",
    "EvalConfig",
    "RenderConfig",
    "RewardConfig",
    "TrainConfig",
]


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
    # The world's physics (sb3_mapf.envs.physics.PHYSICS): "rigid" (walls per axis, overlapping moves
    # undone) or "mpe" (the multi-agent particle environment's forces, damping and soft contacts).
    physics: PhysicsName = "rigid"
    dt: float | None = Field(None, gt=0)
    max_speed: float | None = Field(None, gt=0)
    agent_radius: float | None = Field(None, gt=0)
    goal_tolerance: float | None = Field(None, gt=0)
    cell_size: float | None = Field(None, gt=0)
    start_target_range: tuple[float, float] | None = None
    # The learner's gamma for the terminal completion at success (see sb3_mapf.envs.rewards):
    # set algo.gamma and this together; null turns the completion off (plain Eq. 19). Unlike the
    # fields above, null is a value here, so the default is spelled out (the env's, the paper's gamma).
    success_discount: float | None = Field(GAMMA, ge=0, lt=1)
    # What the observation's expert one-hot (and the reward's expert term) shows: the blind A*
    # move (the paper) or that move made safe against the agents in view (sb3_mapf.envs.world).
    guide: GuideName = "astar"
    # A centralized teacher for training (sb3_mapf.planners.teacher): its action per agent, from the
    # whole world state, goes into info["teacher_action"], never into the observation. Evaluation
    # envs are built without it. Used by algo.kwargs bc_source: teacher / teacher_rollout_prob.
    # The names are sb3_mapf.planners.teacher.TEACHERS.
    teacher: TeacherName | None = None
    # Optional observation channels after the paper's 279 values (sb3_mapf.envs.layout.OBS_EXTRAS):
    # cost_to_go, neighbour_motion. Empty: the paper's observation.
    obs_extras: list[ObsExtraName] = Field(default_factory=list)
    # Robot dynamics (sb3_mapf.envs.dynamics; null/0: the kinematic world): acceleration limit per
    # axis in cells/step^2 (x cell_size / dt^2 = m/s^2), actuation delay in steps (an int or [lo, hi]
    # drawn per agent and episode), std of the observed positions' noise in cells.
    max_accel: float | None = Field(None, gt=0)
    action_delay: Annotated[int, Field(ge=0)] | tuple[int, int] = 0
    obs_noise: float = Field(0.0, ge=0, allow_inf_nan=False)
    # A safety shield (sb3_mapf.envs.mapf_v0 SHIELDS): "yield" executes the actions made safe by
    # the yield rule (decentralized, so evaluation keeps it); info["executed_action"]. "pibt": PIBT
    # grid moves run centre to centre (rigid physics, no dynamics or noise). Null: none.
    shield: ShieldName | None = None
    # When a robot's own episode ends (sb3_mapf.envs.options.ARRIVALS): "team" (with the team's, Eq. 19
    # paid on target too), or the paper's termination, the robot done for learning at its arrival and
    # then "parked" (it executes stop) or "acting" (it keeps executing its actions).
    arrival: ArrivalName = "team"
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
        if self.arrival != "team":
            kwargs["arrival"] = self.arrival
        kwargs["reward_weights"] = RewardWeights(**self.reward.model_dump())
        kwargs.update(replace)
        if self.physics != "rigid":  # only then, so that configs without it build the env they always built
            group = {
                f: kwargs.pop(k) for k, (g, f) in FLAT_ARGUMENTS.items() if g == "physics" and k in kwargs
            }
            kwargs["physics"] = PhysicsOptions(model=self.physics, **group)
        return kwargs


#: Constructor options of the MADDPG family that were removed, and why (a config naming one is refused).
REMOVED_ALGO_OPTIONS = {
    "gumbel_temperature": "removed (no config or measurement set it); the Gumbel-softmax samples use "
    "temperature 1, GumbelSoftmax's default",
}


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
    action_scheme: ActionSchemeName | None = Field(
        None,
        description="discrete relaxation (sb3_mapf.maddpg.action_schemes.ACTION_SCHEMES): the paper's "
        "gaussian_argmax (Gaussian noise + argmax) or gumbel_softmax (the algorithm's default)",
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
    bc_source: BcSourceName | None = Field(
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
        for key, why in REMOVED_ALGO_OPTIONS.items():
            if key in extra:
                raise ValueError(f"algo.kwargs.{key} = {extra[key]!r}: {why}")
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
