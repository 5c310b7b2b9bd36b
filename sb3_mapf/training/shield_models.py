"""The model files of the ``pibt`` shield's learners: a fresh shield model, and the run directory it is
saved in, whose config records the shield and the observation so ``sb3-mapf evaluate RUN_DIR`` acts
as it was trained (:func:`sb3_mapf.training.train.method_env_kwargs`).

Both trainers use them: :mod:`sb3_mapf.training.shield_imitation` and :mod:`sb3_mapf.training.shield_rl`
(whose ``--init greedy`` starts from :func:`greedy_prior_model`). Only the shared actor is trained; the
MADDPG critic beside it stays as built.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "CRITIC_NET",
    "SHIELD_EXTRAS",
    "greedy_prior_model",
    "new_shield_model",
    "save_shield_run",
    "shield_env_kwargs",
]

#: Hidden widths of the (untrained) critic of a shield model: small, it only has to exist.
CRITIC_NET = (64, 64)
#: The observation channels the shield learners read besides the paper's 279 values (the greedy prior
#: and the ordering targets read cost_to_go).
SHIELD_EXTRAS = ("cost_to_go",)


def shield_env_kwargs(extras: Sequence[str], **more: Any) -> dict[str, Any]:
    """The ``mapf_v0`` arguments a shield learner trains and acts with: the pibt shield, the observation
    channels ``extras``, the step limit from each episode's longest path; ``more`` on top (``guide``)."""
    return {"shield": "pibt", "obs_extras": list(extras), "max_steps": "auto", **more}


def _override(key: str, value: Any) -> str:
    """One ``--set``-style override, a list written as YAML's ``[a, b]``."""
    shown = f"[{', '.join(map(str, value))}]" if isinstance(value, list | tuple) else value
    return f"{key}={shown}"


def new_shield_model(
    map_name: str, n_agents: int, extras: Sequence[str], actor_net: Sequence[int], seed: int,
    policy_kwargs: dict[str, Any] | None = None, **algo_kwargs: Any,
) -> tuple[Any, Any]:  # fmt: skip
    """A fresh MADDPG model for ``mapf_v0`` behind the pibt shield, and the vec env it was built on.

    :param map_name: the env's map (a generated one for training)
    :param n_agents: robots of that env (the untrained critic's team)
    :param extras: the observation's optional channels
    :param actor_net: hidden widths of the shared actor
    :param policy_kwargs: more policy keyword arguments (``actor_arch``, ...)
    :param algo_kwargs: more MADDPG keyword arguments (``learning_rate``, ...)
    :return: ``(model, venv)``; close the venv when done
    """
    from sb3_mapf import MADDPG, make_vec_env

    venv = make_vec_env("mapf_v0", n_envs=1, seed=seed, n_agents=n_agents, map_name=map_name,
                        **shield_env_kwargs(extras))  # fmt: skip
    kwargs = dict(net_arch=dict(pi=list(actor_net), qf=list(CRITIC_NET)), **(policy_kwargs or {}))
    # the replay buffer is never filled: one slot, or a model of a large team (whose joint rows grow with
    # it) would not load again on a machine with less memory than a full buffer's
    model = MADDPG("MlpPolicy", venv, seed=seed, device="cpu", buffer_size=1, policy_kwargs=kwargs,
                   **algo_kwargs)  # fmt: skip
    return model, venv


def save_shield_run(
    model: Any, out_dir: Path, map_name: str, n_agents: int, extras: Sequence[str], actor_net: Sequence[int],
    policy_kwargs: dict[str, Any] | None = None,
) -> Path:  # fmt: skip
    """Save ``model`` as ``out_dir/model.zip`` with a ``config.yaml`` that records its shield and channels.

    :param policy_kwargs: the policy keyword arguments beyond ``net_arch`` it was built with (recorded as
        ``algo.kwargs.policy_kwargs``)
    :return: ``out_dir``
    """
    from sb3_mapf.config import load_config, save_config

    out_dir.mkdir(parents=True, exist_ok=True)
    model.save(out_dir / "model.zip")
    settings = {
        **{f"env.{k}": v for k, v in shield_env_kwargs(extras).items()},
        "env.map_name": map_name, "env.n_agents": n_agents,
        "algo.name": "maddpg", "algo.actor_net": actor_net, "algo.critic_net": CRITIC_NET,
        **{f"algo.kwargs.policy_kwargs.{k}": v for k, v in (policy_kwargs or {}).items()},
    }  # fmt: skip
    overrides = [_override(key, value) for key, value in settings.items()]
    save_config(load_config(None, overrides), out_dir / "config.yaml")
    return out_dir


def greedy_prior_model(
    out_dir: Path, map_name: str, actor_net: Sequence[int] = (128, 128), seed: int = 0
) -> Path:
    """Write a fresh shield model whose actor is the greedy rule (``greedy_prior``, residual zero).

    :param out_dir: the run directory to write ``model.zip`` and ``config.yaml`` into
    :param map_name: a generated map (the config's; the actor does not depend on it)
    :param actor_net: hidden widths of the residual MLP
    :return: ``out_dir``, which :func:`sb3_mapf.load` reads
    """
    extras = list(SHIELD_EXTRAS)
    policy_kwargs = dict(actor_arch="greedy_prior", obs_extras=extras)
    model, venv = new_shield_model(map_name, 8, extras, actor_net, seed, policy_kwargs)
    save_shield_run(model, out_dir, map_name, 8, extras, actor_net, policy_kwargs)
    venv.close()
    return out_dir
