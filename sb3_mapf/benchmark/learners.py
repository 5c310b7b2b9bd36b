"""A learned method of the benchmark: its experiment config, and the shared SB3 learners (PPO, DQN).

A method the config trains (the MADDPG family) is exactly what ``sb3-mapf train`` builds from the config's
``algo`` section, with what the registry entry names on top (``ddpg``: the independent critic;
``maddpg_argmax``: the paper's action scheme; :mod:`sb3_mapf.methods`). A shared learner (SB3 PPO / DQN)
gets the MADDPG family's discount, widths, warm-up and replay size where they apply, and a pretrained one
(``ppo_bc``, ``dqn_bc``) its behaviour-cloning budget (:func:`shared_pretraining`).
"""

from __future__ import annotations

from typing import Any

from sb3_mapf.config import AlgoConfig, ExperimentConfig
from sb3_mapf.defaults import ACTOR_NET, GAMMA
from sb3_mapf.methods import METHODS, get_method, method_names

__all__ = [
    "PRETRAIN_KEYS",
    "build_shared_learner",
    "method_config",
    "shared_pretraining",
    "unpretrained_method",
]


def method_config(config: ExperimentConfig, method: str, seed: int) -> ExperimentConfig:
    """The experiment config of one learned method and seed: the budget, env and evaluation unchanged.

    A method the config trains (the MADDPG family) gets its algorithm in the ``algo`` section, and what
    its registry entry names: a policy alias (``ddpg``: ``IndependentPolicy``; ``maddpg`` and ``matd3``
    name none and keep ``algo.policy``) and arguments (``maddpg_argmax``: ``action_scheme``); so
    ``maddpg`` is what ``sb3-mapf train`` builds from the same config. ``benchmark.method_kwargs[method]``
    goes on top: arguments that are ``algo`` fields set them, the others go to ``algo.kwargs``.

    :raises ValueError: for a method that is not learned (naming it and the learned ones); for
        ``method_kwargs`` that contradict what the method's name fixes (``maddpg_argmax`` with another
        ``action_scheme``)
    """
    entry = get_method(method)
    if not entry.needs_training:
        learned = ", ".join(method_names(["learned"]))
        raise ValueError(f"{method!r} is a {entry.kind} method, not a learned one; learned: {learned}")
    cfg = config.model_copy(deep=True)
    cfg.train.seed = seed
    cfg.name = f"{method}_seed{seed}"
    cfg.eval.enabled = cfg.render.enabled = False
    cfg.train.loggers = [f for f in cfg.train.loggers if f != "stdout"]  # one line per run is enough
    if entry.trainer == "config":
        cfg.algo.name = entry.algorithm_name
        if entry.policy is not None:
            cfg.algo.policy = entry.policy
        given = config.benchmark.method_kwargs.get(method, {})
        fixed = {k: v for k, v in entry.algo_kwargs.items() if k in given and given[k] != v}
        if fixed:
            raise ValueError(
                f"benchmark.method_kwargs.{method} sets {dict((k, given[k]) for k in fixed)}, but {method!r} "
                f"is the method with {dict(fixed)} ({entry.label}); list the method without it instead"
            )
        for key, value in {**entry.algo_kwargs, **given}.items():
            if key in AlgoConfig.model_fields:
                setattr(cfg.algo, key, value)
            else:
                cfg.algo.kwargs[key] = value
    else:
        # The checkpoints hold an off-policy MADDPG-family run; a shared SB3 learner is not resumed.
        cfg.train.checkpoint_freq = 0
    return cfg


#: A shared learner's pretraining options (:func:`sb3_mapf.training.pretrain.bc_pretrain`), in the
#: MADDPG family's words where it has them: gradient steps, label source, share of label-driven
#: rollout actions; ``bc_states`` agent-steps of labelled rollouts, ``bc_batch_size`` agent-states.
PRETRAIN_KEYS = ("bc_pretrain_steps", "bc_source", "warmup_expert_prob", "bc_states", "bc_batch_size")
#: MADDPG-family guidance inside its RL updates, which a shared learner does not have.
_RL_GUIDANCE = ("bc_coef", "teacher_rollout_prob", "expert_action_slice")


def _maddpg_default(name: str) -> Any:
    """The MADDPG family's default of a constructor argument (its signature is the one home)."""
    import inspect

    from sb3_mapf.maddpg import MATD3

    return inspect.signature(MATD3.__init__).parameters[name].default


def shared_pretraining(config: ExperimentConfig, method: str) -> dict[str, Any] | None:
    """The pretraining of a shared learner: ``bc_pretrain``'s arguments, or ``None`` (not pretrained).

    A pretrained method (``Method.pretrained``: ``ppo_bc``, ``dqn_bc``) gets the MADDPG family's budget
    from the config's ``algo`` section when it has one (``bc_pretrain_steps > 0``): the same gradient
    steps, ``bc_source`` and ``warmup_expert_prob`` (MATD3's defaults for those unset), on as many
    labelled agent-steps as MATD3's warm-up (``learning_starts``), in batches of as many agent-states
    (``batch_size`` joint transitions × N); otherwise its registry defaults (the recipe's budget).
    ``benchmark.method_kwargs[method]`` goes on top.

    :raises ValueError: pretraining options for a method that is not pretrained, or MADDPG-family options
        a shared learner does not have (each named, with what is allowed)
    """
    from sb3_mapf.training.train import algo_kwargs

    entry = get_method(method)
    if not (entry.needs_training and entry.trainer == "shared"):
        return None  # the MADDPG family pretrains inside its learn (algo.bc_pretrain_steps)
    given = config.benchmark.method_kwargs.get(method, {})
    unsupported = [key for key in given if key in _RL_GUIDANCE]
    if unsupported:
        raise ValueError(
            f"benchmark.method_kwargs.{method}: {unsupported} guide the MADDPG family's RL updates; a shared "
            f"SB3 learner is only pretrained (a method with pretraining, options {list(PRETRAIN_KEYS)})"
        )
    asked = [key for key in given if key in PRETRAIN_KEYS]
    if not entry.pretrained:
        if asked:
            pretrained = [n for n, m in METHODS.items() if m.pretrained and m.algorithm == entry.algorithm]
            raise ValueError(
                f"benchmark.method_kwargs.{method}: {asked} pretrain a learner, and {method!r} is the one "
                f"without pretraining (its label says so); the pretrained one is {pretrained}"
            )
        return None
    spec = {key: entry.algo_kwargs[key] for key in PRETRAIN_KEYS if key in entry.algo_kwargs}
    family = algo_kwargs(config.algo)
    if family.get("bc_pretrain_steps", 0) > 0:
        spec = {key: family.get(key, _maddpg_default(key)) for key in PRETRAIN_KEYS[:3]}
    spec.setdefault("bc_source", _maddpg_default("bc_source"))
    spec.setdefault("warmup_expert_prob", _maddpg_default("warmup_expert_prob"))
    spec["bc_states"] = family.get("learning_starts", _maddpg_default("learning_starts"))
    spec["bc_batch_size"] = family.get("batch_size", _maddpg_default("batch_size")) * config.env.n_agents
    spec.update({key: given[key] for key in asked})
    return spec


def unpretrained_method(method: str) -> str | None:
    """The registry's shared learner that a pretrained one is pretrained from (``ppo_bc`` → ``ppo``).

    Its ``benchmark.method_kwargs`` apply to the pretrained one too (under the pretrained one's own),
    so that the two differ in the pretraining and nothing else.
    """
    entry = get_method(method)
    if not entry.pretrained:
        return None
    for name, other in METHODS.items():
        if other.trainer == "shared" and not other.pretrained and other.algorithm == entry.algorithm:
            return name
    return None


def build_shared_learner(config: ExperimentConfig, venv: Any, method: str) -> Any:
    """An SB3 learner with parameter sharing on the training vec env: one network for all agents.

    The usual PettingZoo + SB3 recipe through SuperSuit (every vec-env slot is an agent, no central
    critic), with the MADDPG family's discount, network widths, warm-up and replay size where they
    apply, the registry's arguments for the method, and ``benchmark.method_kwargs[method]`` on top
    (for a pretrained method: those of :func:`unpretrained_method`, then its own). A pretrained method
    is behaviour-cloned before it is returned (:func:`shared_pretraining`).

    :param config: the method's config (:func:`method_config`)
    :param venv: the training vec env
    :param method: a learned method with ``trainer="shared"``
    """
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from sb3_mapf.training.pretrain import bc_pretrain

    entry = get_method(method)
    pretraining = shared_pretraining(config, method)
    cls = entry.algorithm_class()
    actor = config.algo.actor_net or list(ACTOR_NET)
    shared: dict[str, Any] = {"gamma": GAMMA if config.algo.gamma is None else config.algo.gamma}
    if issubclass(cls, OffPolicyAlgorithm):
        net: Any = actor
        if config.algo.learning_starts is not None:
            shared["learning_starts"] = config.algo.learning_starts
        if config.algo.buffer_size is not None:
            # the MADDPG family stores one joint transition per env step, a shared learner one per agent
            shared["buffer_size"] = config.algo.buffer_size * config.env.n_agents
    else:
        net = {"pi": actor, "vf": config.algo.critic_net or actor}
    base = unpretrained_method(method)
    kwargs = {
        **entry.algo_kwargs,
        **shared,
        "policy_kwargs": {"net_arch": net},
        **(config.benchmark.method_kwargs.get(base, {}) if base is not None else {}),
        **config.benchmark.method_kwargs.get(method, {}),
    }
    kwargs = {key: value for key, value in kwargs.items() if key not in PRETRAIN_KEYS}
    model = cls(entry.policy, venv, seed=config.train.seed, verbose=0, device="cpu", **kwargs)
    if pretraining is not None:
        bc_pretrain(
            model,
            pretraining["bc_pretrain_steps"],
            source=pretraining["bc_source"],
            n_states=pretraining["bc_states"],
            label_prob=pretraining["warmup_expert_prob"],
            batch_size=pretraining["bc_batch_size"],
        )
    return model
