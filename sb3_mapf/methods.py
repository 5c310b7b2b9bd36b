"""The registry of methods: every name that a config, the CLI or the benchmark accepts, in one place.

In the spirit of SB3's ``policy_aliases``, :data:`METHODS` maps a name to a small frozen
:class:`Method` that says what it is and how to get it:

* ``kind="scripted"`` / ``"planner"``: a policy built by ``factory(seed)``, no training. The policy is
  a callable ``obs_dict -> action_dict`` that may define ``reset(env, seed)`` (called after every
  ``env.reset``), as :mod:`sb3_mapf.evaluation` expects.
* ``kind="learned"``: an SB3 algorithm class, the policy alias passed to it and extra constructor
  arguments (e.g. the action scheme). ``trainer="config"`` methods (the MADDPG family) train from the
  config's ``algo`` section; ``trainer="shared"`` ones (SB3 PPO/DQN) are parameter-shared SB3
  learners on the same vec env (:mod:`sb3_mapf.benchmark.learners`).

One meaning per name: a method named after an algorithm (``maddpg``, ``matd3``) is exactly what
``sb3-mapf train`` builds from the same config (its ``algo.policy``, ``algo.action_scheme``, ...); a
variant fixes only what its name says (``ddpg``/``td3``: the independent critic; ``maddpg_argmax`` /
``maddpg_gumbel``: the action scheme) and takes the rest from the config.
* ``kind="model"``: a model trained already, evaluated as it is: a shipped one, ``"pretrained:NAME"``
  (:mod:`sb3_mapf.models`, the registry of shipped files), or a model file (``.zip``) or run directory.
  These are not entries of :data:`METHODS` (the files are the registry); :func:`get_method` makes the
  entry of such a name (:func:`model_method`), loaded by :func:`sb3_mapf.load` as everywhere.

Classes and factories are named by ``"module:attribute"`` strings and imported only when used, so
``import sb3_mapf.config`` does not pay for torch, and a method may live in a package that is
installed later; a planner is one entry, e.g.::

    "pibt": Method("PIBT (planner)", "planner", factory="sb3_mapf.planners.pibt:make_policy")

Everything else derives from this table: the allowed values of ``algo.name``, ``algo.policy`` and
``benchmark.methods``, the CLI's choices, the benchmark's labels. Adding a method is adding one entry.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from functools import partial
from types import MappingProxyType
from typing import Any

__all__ = [
    "KINDS",
    "METHODS",
    "METHOD_ENV_KEYS",
    "MODEL_CHOICES",
    "MODEL_LABEL",
    "POLICY_KINDS",
    "TRAINERS",
    "Method",
    "algorithm_class",
    "algorithm_names",
    "format_choices",
    "get_method",
    "is_model_name",
    "make_planner_policy",
    "method_names",
    "model_method",
    "planner_methods",
    "policy_names",
    "resolve",
]

#: What a method is: a scripted rule, a classical planner, a learned model to train, or a trained model.
KINDS = ("scripted", "planner", "learned", "model")
#: Kinds that are a policy without a model file (built by their factory).
POLICY_KINDS = ("scripted", "planner")
#: How a learned method trains: from the config's ``algo`` section, or as a shared SB3 learner.
TRAINERS = ("config", "shared")
#: The env settings a method may fix for itself (:attr:`Method.env`): what its policy sees (guide,
#: observation channels) and the shield its actions go through; never the episodes.
METHOD_ENV_KEYS = ("guide", "obs_extras", "shield")


def resolve(target: str | Callable[..., Any]) -> Any:
    """Import ``"package.module:attribute"`` (a callable is returned as is).

    :param target: the dotted path, or the object itself
    :raises ValueError: for a malformed path, a missing module or attribute (the message names it)
    """
    if not isinstance(target, str):
        return target
    module_name, sep, attribute = target.partition(":")
    if not sep or not module_name or not attribute:
        raise ValueError(f"{target!r} is not a 'package.module:attribute' path")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"cannot import {module_name!r} for {target!r}: {exc}") from exc
    try:
        return getattr(module, attribute)
    except AttributeError:
        raise ValueError(f"module {module_name!r} has no {attribute!r} (from {target!r})") from None


@dataclass(frozen=True)
class Method:
    """One entry of :data:`METHODS`.

    :param label: the name in tables and on the results page
    :param kind: ``"scripted"``, ``"planner"``, ``"learned"`` or ``"model"``
    :param factory: scripted / planner: ``make_policy(seed) -> policy``, or its ``"module:attribute"``;
        model: ``load(seed) -> model`` (the trained model, loaded)
    :param algorithm: learned: the SB3 algorithm class as ``"module:Class"`` (or the class)
    :param policy: learned: the policy alias passed to the algorithm (one of its ``policy_aliases``);
        ``None`` (``trainer="config"`` only): the config's ``algo.policy``
    :param algo_kwargs: learned: constructor arguments that make this method (``action_scheme`` of the
        MADDPG family; budget-sized defaults of the shared SB3 learners, and a pretrained one's
        pretraining budget when the config gives none), under the config's own
    :param trainer: learned: ``"config"`` (trained by :func:`sb3_mapf.training.train` from the
        config's ``algo`` section) or ``"shared"`` (a parameter-shared SB3 learner)
    :param deterministic: the policy does not depend on its seed, so the benchmark evaluates it once
    :param pretrained: a shared learner behaviour-cloned on the config's labels before it learns, with the
        MADDPG family's pretraining budget (:mod:`sb3_mapf.training.pretrain`; how much:
        :func:`sb3_mapf.benchmark.learners.shared_pretraining`)
    :param env: ``mapf_v0`` settings the method acts under, over the config's env wherever it is
        evaluated (:func:`sb3_mapf.training.train.method_env_kwargs`): ``cs-pibt`` is the A* expert's move
        under ``{"shield": "pibt"}``. A trained model's entry fixes none: it acts with the observation
        settings and the shield of the config it was trained with, which the training layer reads
        (:func:`sb3_mapf.training.train.method_env`). The episodes (starts, targets, limits) stay
        the config's, so every method still plays the same ones.
    """

    label: str
    kind: str
    factory: str | Callable[[int], Any] | None = None
    algorithm: str | type | None = None
    policy: str | None = "MlpPolicy"
    algo_kwargs: Mapping[str, Any] = field(default_factory=dict)
    trainer: str = "config"
    deterministic: bool = False
    pretrained: bool = False
    env: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"method kind must be one of {list(KINDS)}, got {self.kind!r}")
        if self.kind == "learned":
            if self.algorithm is None or self.factory is not None:
                raise ValueError(f"a learned method needs an algorithm and no factory: {self.label!r}")
            if self.trainer not in TRAINERS:
                raise ValueError(f"trainer must be one of {list(TRAINERS)}, got {self.trainer!r}")
            if self.policy is None and self.trainer != "config":
                raise ValueError(f"a shared learner needs a policy alias: {self.label!r}")
        elif self.factory is None or self.algorithm is not None:
            raise ValueError(f"a {self.kind} method needs a factory and no algorithm: {self.label!r}")
        if self.pretrained and not (self.kind == "learned" and self.trainer == "shared"):
            # the MADDPG family pretrains itself (its bc_pretrain_steps); a policy has nothing to train
            raise ValueError(f"only a shared learner is pretrained by the benchmark: {self.label!r}")
        # frozen all the way down: an entry's arguments cannot be edited by whoever reads them
        object.__setattr__(self, "algo_kwargs", MappingProxyType(dict(self.algo_kwargs)))
        unknown = sorted(set(self.env) - set(METHOD_ENV_KEYS))
        if unknown:
            raise ValueError(
                f"method {self.label!r}: env settings {unknown} are not ones a method may fix; allowed: "
                f"{list(METHOD_ENV_KEYS)}"
            )
        object.__setattr__(self, "env", MappingProxyType(dict(self.env)))

    @property
    def needs_training(self) -> bool:
        """Whether the method is a model to train (``kind == "learned"``), not a policy to build."""
        return self.kind == "learned"

    @property
    def algorithm_name(self) -> str:
        """The algorithm's name in configs: its class name in lower case (``"maddpg"``, ``"ppo"``)."""
        if self.algorithm is None:
            raise ValueError(f"{self.label!r} is a {self.kind} method, it has no algorithm")
        if isinstance(self.algorithm, str):
            return self.algorithm.rpartition(":")[2].lower()
        return self.algorithm.__name__.lower()

    def algorithm_class(self) -> type:
        """The SB3 algorithm class (imported now)."""
        if self.algorithm is None:
            raise ValueError(f"{self.label!r} is a {self.kind} method, it has no algorithm")
        return resolve(self.algorithm)

    def make_policy(self, seed: int = 0) -> Any:
        """A fresh policy of a scripted or planner method, or the loaded model of a ``"model"`` one.

        :param seed: seed of a stochastic policy (the random one); deterministic ones ignore it
        """
        if self.factory is None:
            raise ValueError(f"{self.label!r} is a learned method: train or load a model instead")
        return resolve(self.factory)(seed)


_MADDPG = "sb3_mapf.maddpg:MADDPG"
_MATD3 = "sb3_mapf.maddpg:MATD3"
_SCRIPTED = "sb3_mapf.benchmark.scripted"
_PPO = "stable_baselines3:PPO"
_DQN = "stable_baselines3:DQN"
# SB3 settings for short budgets on small vec envs (SB3's own defaults: PPO n_steps=2048 per
# slot, DQN a 1M-transition buffer of ~2 GB here); benchmark.method_kwargs override them.
_PPO_KWARGS = {"n_steps": 256, "batch_size": 256, "n_epochs": 5, "ent_coef": 0.01}
_DQN_KWARGS = {
    "buffer_size": 200_000,
    "learning_starts": 1000,
    "batch_size": 256,
    "train_freq": 4,
    "exploration_fraction": 0.2,
    "target_update_interval": 1000,
}
# A pretrained learner's budget when the config's MADDPG family has none (configs/recipe.yaml's: 500
# gradient steps, rollouts 80 % label-driven); a config with algo.bc_pretrain_steps gives its own.
_RECIPE_PRETRAINING = {"bc_pretrain_steps": 500, "warmup_expert_prob": 0.8}


def _maddpg_family(
    label: str, algorithm: str, policy: str | None = None, action_scheme: str | None = None
) -> Method:
    # Only what the name says is fixed: the config's algo section gives the rest (policy and scheme too).
    kwargs = {} if action_scheme is None else {"action_scheme": action_scheme}
    return Method(label, "learned", algorithm=algorithm, policy=policy, algo_kwargs=kwargs)


#: name -> method, in the order of tables and of the default ``benchmark.methods``.
METHODS: dict[str, Method] = {
    "astar": Method(
        "A* expert (scripted)", "scripted", factory=f"{_SCRIPTED}:astar_policy", deterministic=True
    ),
    "yield": Method(
        "yield guide (scripted)", "scripted", factory=f"{_SCRIPTED}:yield_policy", deterministic=True
    ),
    "random": Method("random", "scripted", factory=f"{_SCRIPTED}:RandomPolicy"),
    "local-astar": Method(
        "local A* expert (scripted)",
        "scripted",
        factory=f"{_SCRIPTED}:local_astar_policy",
        deterministic=True,
    ),
    "ppo": Method(
        "PPO, shared (SuperSuit)", "learned", algorithm=_PPO, trainer="shared", algo_kwargs=_PPO_KWARGS
    ),
    "dqn": Method(
        "DQN, shared (SuperSuit)", "learned", algorithm=_DQN, trainer="shared", algo_kwargs=_DQN_KWARGS
    ),
    # The same learners behaviour-cloned first on the labels the MADDPG family imitates (guide or
    # teacher), so that the table compares algorithms, not who got the guidance.
    "ppo_bc": Method(
        "PPO, shared, BC-pretrained",
        "learned",
        algorithm=_PPO,
        trainer="shared",
        algo_kwargs={**_PPO_KWARGS, **_RECIPE_PRETRAINING},
        pretrained=True,
    ),
    "dqn_bc": Method(
        "DQN, shared, BC-pretrained",
        "learned",
        algorithm=_DQN,
        trainer="shared",
        algo_kwargs={**_DQN_KWARGS, **_RECIPE_PRETRAINING},
        pretrained=True,
    ),
    # Independent: exactly MADDPG / MATD3 except that each agent's critic sees only its own
    # observation and action, so the comparison is "central critic or not" and nothing else.
    "ddpg": _maddpg_family("DDPG, independent critic", _MADDPG, policy="IndependentPolicy"),
    "td3": _maddpg_family("TD3, independent critics", _MATD3, policy="IndependentPolicy"),
    # What `sb3-mapf train` builds from algo.name: maddpg / matd3 (policy and scheme: the config's).
    "maddpg": _maddpg_family("MADDPG", _MADDPG),
    # MADDPG with the action scheme fixed by the name, to compare the two in one benchmark.
    "maddpg_argmax": _maddpg_family("MADDPG (paper scheme)", _MADDPG, action_scheme="gaussian_argmax"),
    "maddpg_gumbel": _maddpg_family("MADDPG Gumbel-softmax", _MADDPG, action_scheme="gumbel_softmax"),
    "matd3": _maddpg_family("MATD3", _MATD3),
    # Centralized planners (the ceiling: full knowledge of map and team) and a classical
    # decentralized robotics baseline; sb3_mapf.planners documents how each acts in the world.
    "pibt": Method("PIBT (centralized planner)", "planner", factory="sb3_mapf.planners:pibt_policy"),
    "lacam": Method("LaCAM (centralized planner)", "planner", factory="sb3_mapf.planners:lacam_policy"),
    "orca": Method("ORCA (decentralized, RVO2)", "planner", factory="sb3_mapf.planners:orca_policy"),
    # CS-PIBT with greedy preferences (Veerapaneni et al. 2024): each robot's A* move first, the rest by
    # cost-to-go, and PIBT among neighbours within 2 cells picks moves that never collide; the baseline
    # that learned preferences behind the same shield must beat (sb3_mapf.envs.guides.pibt_shield).
    "cs-pibt": Method(
        "CS-PIBT, greedy preferences (pibt shield)",
        "scripted",
        factory=f"{_SCRIPTED}:astar_policy",
        deterministic=True,
        env={"shield": "pibt"},
    ),
}


def format_choices(values: Iterable[str]) -> str:
    """``'a', 'b' or 'c'``: the allowed values as pydantic words them for a ``Literal``."""
    quoted = [repr(v) for v in values]
    return quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]


def get_method(name: str) -> Method:
    """The registry entry of ``name``, or the entry of a trained model (:func:`model_method`).

    :raises ValueError: for an unknown name, naming it and the allowed ones; for an unknown shipped
        model or a missing model file (:func:`model_method`)
    """
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        pass
    if is_model_name(name):
        return model_method(name)
    raise ValueError(f"unknown method {name!r}; allowed: {', '.join(METHODS)}, or {MODEL_CHOICES}") from None


#: What :func:`model_method` accepts, for error messages.
MODEL_CHOICES = "a trained model: pretrained:NAME (a shipped model) or a model file (.zip) / run directory"
#: A trained model's label in tables: it is learned, and named by what was loaded.
MODEL_LABEL = "learned ({})"


def is_model_name(name: object) -> bool:
    """Whether ``name`` names a trained model rather than a registry entry: ``"pretrained:NAME"``, or a
    path (it ends in ``.zip`` or has a ``/``)."""
    from sb3_mapf import models

    if not isinstance(name, str):
        return False
    return models.is_pretrained(name) or name.endswith(".zip") or "/" in name


def model_method(name: str) -> Method:
    """The entry of a trained model, evaluated as it is (``kind="model"``, no training).

    Its factory loads the model with :func:`sb3_mapf.load` (the shipped file after its SHA-256 check,
    or the file, or a run directory's ``model.zip``; the algorithm is the one the file records). The
    model does not depend on the seed (``deterministic``): the benchmark evaluates it once.

    :param name: ``"pretrained:NAME"``, a model ``.zip`` or a run directory
    :raises ValueError: an unknown shipped model (listing the names there are), a missing file
    """
    from sb3_mapf.models.loading import find_model

    try:
        find_model(name)  # UnknownModelError (a ValueError) lists the names; checked now, loaded later
    except FileNotFoundError as exc:
        raise ValueError(str(exc)) from None
    return Method(
        MODEL_LABEL.format(name),
        "model",
        factory=partial(_trained_model, name),
        deterministic=True,
    )


def _trained_model(name: str, seed: int = 0) -> Any:
    # the factory's (seed) -> policy shape around the one loader; evaluation acts on the CPU, as the CLI's
    from sb3_mapf.models.loading import load

    return load(name, device="cpu", acting_only=True)


def method_names(kinds: Iterable[str] = KINDS) -> tuple[str, ...]:
    """The registered names of the given kinds, in registry order.

    :param kinds: e.g. ``POLICY_KINDS`` for the methods that need no model file
    """
    kinds = tuple(kinds)
    return tuple(name for name, method in METHODS.items() if method.kind in kinds)


def _config_trained() -> list[Method]:
    return [m for m in METHODS.values() if m.kind == "learned" and m.trainer == "config"]


def algorithm_names() -> tuple[str, ...]:
    """The values of ``algo.name``: the algorithms that train from the config (``maddpg``, ``matd3``)."""
    return tuple(dict.fromkeys(m.algorithm_name for m in _config_trained()))


def policy_names() -> tuple[str, ...]:
    """The values of ``algo.policy``: the policy aliases of the algorithms that train from the config
    (``MlpPolicy``, ``IndependentPolicy``, ``KNearestPolicy``, ...), the methods' own first."""
    trained = _config_trained()
    names = [m.policy for m in trained if m.policy is not None]
    for method in trained:  # the classes' aliases are the one list of what they accept
        names.extend(method.algorithm_class().policy_aliases)
    return tuple(dict.fromkeys(names))


def algorithm_class(name: str) -> type:
    """The class of an algorithm (``"maddpg"`` → :class:`sb3_mapf.MADDPG`) or of a learned method
    (``"ddpg"`` → :class:`sb3_mapf.MADDPG`, ``"ppo"`` → SB3's ``PPO``).

    :raises ValueError: for a name that is neither, naming it and the allowed ones
    """
    learned = {n: m for n, m in METHODS.items() if m.kind == "learned"}
    for method in learned.values():
        if method.algorithm_name == name:
            return method.algorithm_class()
    if name in learned:
        return learned[name].algorithm_class()
    allowed = dict.fromkeys([*(m.algorithm_name for m in learned.values()), *learned])
    raise ValueError(f"unknown algorithm {name!r}; allowed: {', '.join(allowed)}")


def planner_methods() -> tuple[str, ...]:
    """The names of the planner methods (``kind="planner"``: ``pibt``, ``lacam``, ``orca``)."""
    return method_names(kinds=("planner",))


def make_planner_policy(name: str, seed: int = 0, **kwargs: Any) -> Any:
    """The policy of a planner method of the registry, with extra arguments.

    :param name: a planner method (``"pibt"``, ``"lacam"``, ``"orca"``)
    :param seed: tie-breaking seed of the grid solvers, the jitter seed of ORCA
    :param kwargs: further arguments of :class:`~sb3_mapf.planners.policy.PlannerPolicy` (``time_limit``,
        ``replan_every``, ``window``) or :class:`~sb3_mapf.planners.orca.ORCAPolicy` (``time_horizon``,
        ``margin``, ...)
    :raises ValueError: for a name that is not a planner method, naming the allowed ones
    """
    allowed = planner_methods()
    if name not in allowed:
        raise ValueError(f"unknown planner method {name!r}; allowed: {', '.join(allowed)}")
    return resolve(METHODS[name].factory)(seed, **kwargs)
