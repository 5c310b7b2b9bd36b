"""Train a MADDPG/MATD3 team from an :class:`~sb3_mapf.config.ExperimentConfig`.

:func:`train` is a library function without global state (the tuner calls it once per
trial with its own callbacks); :func:`run_experiment` is what ``sb3-mapf train`` does:
train, then the config's final evaluation and trajectory picture.

A run directory holds::

    config.yaml            the resolved config (load_config reads it back)
    progress.csv           the SB3 logger's metrics (plots: sb3-mapf plot RUN_DIR)
    events.out.tfevents.*  the same for tensorboard
    .lock                  held while a process trains or evaluates here (one run per directory)
    checkpoints/           crash-safe checkpoints step_<T>/ (model, buffer, RNG/env/curriculum state,
                           manifest); train(..., resume=True) continues from the newest good one
    model.zip              the final model
    curriculum.json        the final curriculum state
    eval.md, eval_*.csv, eval.json, trajectory.png   (run_experiment, when the config asks)

**Growing teams.** When the curriculum reaches a stage with another ``n_agents`` (agents per env
copy), the callback ends ``learn()``; :func:`train` closes the vec env, builds the stage's (seeded
with ``train.seed + num_timesteps``, so a resumed run builds the same one), moves the model onto it
with an empty replay buffer (:mod:`sb3_mapf.training.team_change`) and calls ``learn()`` again with
``reset_num_timesteps=False``, until ``train.total_timesteps`` or the curriculum's end
(``stop_at_end``). ``total_timesteps`` counts agent-steps over all stages (one vec step of a stage
adds ``n_envs * n_agents``), so a bigger team spends the budget faster in vec steps. A resumed run
builds the env of the team its checkpoint holds (the curriculum state's ``n_agents``).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import configure

from sb3_mapf.config import AlgoConfig, ExperimentConfig, load_config, save_config
from sb3_mapf.defaults import default_net_arch
from sb3_mapf.methods import algorithm_class
from sb3_mapf.training.checkpoint_callback import CheckpointCallback
from sb3_mapf.training.checkpoints import latest_checkpoint
from sb3_mapf.training.curriculum import CurriculumCallback, CurriculumSchedule, CurriculumSetting
from sb3_mapf.training.resume import resume_model
from sb3_mapf.training.resume_config import apply_resume_settings, check_resume_config
from sb3_mapf.training.run_dir import hold_run_dir
from sb3_mapf.training.team_change import change_team, check_team_change
from sb3_mapf.vec_env import get_n_agents

__all__ = [
    "algo_kwargs",
    "build_model",
    "curriculum_schedule",
    "make_training_env",
    "run_experiment",
    "train",
]


def algo_kwargs(algo: AlgoConfig) -> dict[str, Any]:
    """Constructor keyword arguments of the algorithm class from the config (unset values omitted)."""
    kwargs: dict[str, Any] = {}
    for key in (
        "learning_rate",
        "buffer_size",
        "learning_starts",
        "batch_size",
        "tau",
        "gamma",
        "gradient_steps",
    ):
        value = getattr(algo, key)
        if value is not None:
            kwargs[key] = value
    if algo.train_freq is not None:
        kwargs["train_freq"] = algo.train_freq
    if algo.exploration_std is not None:
        kwargs["exploration_std"] = algo.exploration_std
    if algo.action_scheme is not None:
        kwargs["action_scheme"] = algo.action_scheme
    for key in ("bc_pretrain_steps", "bc_source"):  # the MADDPG family's own; ppo_bc / dqn_bc read them too
        if getattr(algo, key) is not None:
            kwargs[key] = getattr(algo, key)
    policy_kwargs: dict[str, Any] = {}
    if algo.actor_net is not None or algo.critic_net is not None:
        policy_kwargs["net_arch"] = default_net_arch(algo.actor_net, algo.critic_net)
    extra = dict(algo.kwargs)
    policy_kwargs.update(extra.pop("policy_kwargs", {}))
    if policy_kwargs:
        kwargs["policy_kwargs"] = policy_kwargs
    kwargs.update(extra)
    return kwargs


def curriculum_schedule(config: ExperimentConfig) -> CurriculumSchedule:
    """The config's curriculum, stages without ``n_agents`` playing ``env.n_agents``."""
    return CurriculumSchedule.from_config(config.curriculum, n_agents=config.env.n_agents)


def make_training_env(
    config: ExperimentConfig, seed: int | None = None, setting: CurriculumSetting | None = None
) -> Any:
    """The parameter-shared training vec env.

    :param seed: seed of the copies (default ``train.seed``)
    :param setting: the curriculum setting to start on (map, range, team); default: the curriculum's
        first stage if enabled, else the env section as it is
    """
    from sb3_mapf import make_vec_env

    replace: dict[str, Any] = {}
    if setting is None and config.curriculum.enabled:
        setting = curriculum_schedule(config).setting(0)
    if setting is not None:
        replace["map_name"] = setting.map_name
        if setting.start_target_range is not None:
            replace["start_target_range"] = setting.start_target_range
        if setting.n_agents is not None:
            replace["n_agents"] = setting.n_agents
    return make_vec_env(
        "mapf_v0",
        n_envs=config.train.n_envs,
        seed=config.train.seed if seed is None else seed,
        num_cpus=config.train.num_cpus,
        monitor=True,
        **config.env.env_kwargs(**replace),
    )


def build_model(config: ExperimentConfig, venv: Any) -> BaseAlgorithm:
    """A fresh MADDPG/MATD3 model on ``venv`` as the config describes (``algo.policy`` is one of the
    algorithm's policy aliases)."""
    return algorithm_class(config.algo.name)(
        config.algo.policy,
        venv,
        seed=config.train.seed,
        verbose=config.train.verbose,
        device=config.algo.device,
        **algo_kwargs(config.algo),
    )


def train(
    config: ExperimentConfig,
    run_dir: str | Path,
    callbacks: list[BaseCallback] | None = None,
    resume: bool = False,
    build: Callable[[ExperimentConfig, Any], BaseAlgorithm] = build_model,
    overwrite: bool = False,
    trust_pickle: bool = False,
) -> BaseAlgorithm:
    """Train as the config says and write the run directory (see the module docstring).

    The run directory is locked while training (:mod:`sb3_mapf.training.run_dir`).

    :param config: the validated experiment config
    :param run_dir: the run directory (created)
    :param callbacks: extra SB3 callbacks (e.g. the tuner's pruning eval callback), run after ours
    :param resume: continue from the newest good checkpoint in ``run_dir/checkpoints`` (see
        :mod:`sb3_mapf.training.checkpoints`) instead of starting a new model; ``config`` may differ
        from the saved one only in :data:`~sb3_mapf.training.resume_config.RESUMABLE` settings
    :param overwrite: a fresh run deletes a previous run's files in ``run_dir`` first (without it, a
        directory holding a run is refused)
    :param trust_pickle: let ``resume`` load a checkpoint of an older version, whose state and buffer
        are pickles (unpickling runs whatever code the files hold: only for checkpoints you wrote)
    :param build: makes the new model from the config and the training vec env (default
        :func:`build_model`; the benchmark passes its shared SB3 learners here)
    :return: the trained model (its env is closed)
    :raises RunDirError: the directory is locked by another training, or holds a run (fresh run)
    :raises ConfigError: ``resume`` with a setting changed that a resumed run cannot apply
    """
    run_dir = Path(run_dir)
    with hold_run_dir(run_dir, resume=resume, overwrite=overwrite, extra=(config.render.out,)):
        saved_config = run_dir / "config.yaml"
        if resume and saved_config.is_file():
            check_resume_config(load_config(saved_config), config)
        if not resume:
            save_config(config, saved_config)
        threads = th.get_num_threads()
        if config.train.torch_threads is not None:
            th.set_num_threads(config.train.torch_threads)
        venv = make_training_env(
            config, setting=_resumed_setting(config, run_dir, trust_pickle) if resume else None
        )
        try:
            restored = None
            if resume:
                cls = algorithm_class(config.algo.name)
                restored = resume_model(config, run_dir, venv, cls, trust_pickle=trust_pickle)
                apply_resume_settings(restored.model, config)
                save_config(config, saved_config)  # now it describes the run (the applied changes)
            model = restored.model if restored is not None else build(config, venv)
            if len(set(config.team_sizes())) > 1:
                check_team_change(model)  # now, not after the first stage's training
            model.set_logger(configure(str(run_dir), list(config.train.loggers)))
            if restored is not None:
                restored.continue_log(model.logger)
            ours: list[BaseCallback] = []
            curriculum = None
            if config.curriculum.enabled:
                curriculum = CurriculumCallback(
                    curriculum_schedule(config),
                    verbose=config.train.verbose,
                    stop_at_end=config.curriculum.stop_at_end,
                )
                ours.append(curriculum)
            stateful = {"curriculum": curriculum} if curriculum is not None else {}
            if restored is not None:
                restored.restore_callbacks(stateful)
            # always present: with checkpoint_freq = 0 it only saves on SIGINT/SIGTERM
            checkpoints = CheckpointCallback(
                config.train.checkpoint_freq, run_dir / "checkpoints", stateful, resume=restored
            )
            ours.append(checkpoints)
            start = time.perf_counter()
            callback = CallbackList(ours + list(callbacks or []))
            first = True
            try:
                while True:
                    if curriculum is not None:  # a team change: the stage's env, after learn() or a resume
                        venv = _team_for_stage(config, model, venv, curriculum.setting())
                    model.learn(
                        total_timesteps=max(config.train.total_timesteps - model.num_timesteps, 0),
                        callback=callback,
                        log_interval=config.train.log_interval,
                        progress_bar=config.train.progress_bar,
                        reset_num_timesteps=first and restored is None,
                    )
                    first = False
                    done = model.num_timesteps >= config.train.total_timesteps
                    if curriculum is None or not curriculum.team_change or done:
                        break
            except Exception:
                # a crash (a bug, a full disk, a bad map mid-curriculum) keeps what was learned: resume
                # continues from here (SIGINT/SIGTERM are KeyboardInterrupts and save on their own)
                saved = checkpoints.save_after_crash()
                if saved is not None:
                    print(
                        f"training failed; wrote a checkpoint to resume from: {saved.path}", file=sys.stderr
                    )
                raise
            wall = time.perf_counter() - start
            model.save(run_dir / "model.zip")
            info = {"num_timesteps": int(model.num_timesteps), "wall_time_s": round(wall, 2)}
            if curriculum is not None:
                (run_dir / "curriculum.json").write_text(json.dumps(curriculum.state_dict()))
                info["curriculum"] = curriculum.state_dict()
            (run_dir / "train_info.json").write_text(json.dumps(info, indent=1))
        finally:
            venv.close()
            th.set_num_threads(threads)
    return model


def _resumed_setting(config: ExperimentConfig, run_dir: Path, trust_pickle: bool) -> CurriculumSetting | None:
    """The curriculum setting of a run's newest checkpoint, with the team its env and buffer hold (which
    differs from the schedule's when it was written at a team change, before the new env was built)."""
    checkpoint = latest_checkpoint(run_dir / "checkpoints", verbose=0)
    if checkpoint is None or not config.curriculum.enabled:
        return None  # resume_model says what is missing
    saved = checkpoint.load_state(trust_pickle)["callbacks"].get("curriculum", {})
    setting = curriculum_schedule(config).setting(int(saved.get("episodes", 0)))
    n_agents = saved.get("n_agents", setting.n_agents)  # absent in checkpoints of one team
    return dataclasses.replace(setting, n_agents=n_agents)


def _team_for_stage(
    config: ExperimentConfig, model: BaseAlgorithm, venv: Any, setting: CurriculumSetting
) -> Any:
    """``venv``, or, when the stage plays another team size, the stage's new vec env with the model on it."""
    if setting.n_agents is None or setting.n_agents == get_n_agents(venv):
        return venv
    # seeded by the step count: a resumed run that reaches the change builds the same env
    new = make_training_env(config, seed=config.train.seed + int(model.num_timesteps), setting=setting)
    try:
        change_team(model, new)
    except BaseException:
        new.close()  # the caller still holds (and closes) the old one
        raise
    venv.close()
    return new


def eval_env_kwargs(config: ExperimentConfig) -> dict[str, Any]:
    """Env arguments for evaluation: the training env's, without map/team size, with the eval range."""
    kwargs = config.env.env_kwargs()
    kwargs.pop("map_name")
    kwargs.pop("n_agents")
    if config.eval.start_target_range is not None:
        kwargs["start_target_range"] = tuple(config.eval.start_target_range)
    return kwargs


def trained_env(spec: str) -> dict[str, Any]:
    """The settings of :data:`~sb3_mapf.methods.METHOD_ENV_KEYS` in the config the model ``spec`` was
    trained with (its guide, observation channels and shield), so that it acts as it learned; ``{}`` when
    no config is known (the benchmark then checks its observation shape against the env's).

    :param spec: ``pretrained:NAME``, a model file or a run directory
    :raises ValueError: the model's config does not load (it names the file and the field)
    """
    from sb3_mapf.methods import METHOD_ENV_KEYS
    from sb3_mapf.models.loading import trained_config

    config = trained_config(spec)
    if config is None:
        return {}
    env = load_config(config).env
    # a tuple, not the config's list: what a method acts with cannot be edited by whoever reads it
    return {k: tuple(v) if isinstance(v, list) else v for k in METHOD_ENV_KEYS for v in [getattr(env, k)]}


def method_env(method: str) -> dict[str, Any]:
    """The env settings method ``method`` fixes for itself: a registered method's
    :attr:`~sb3_mapf.methods.Method.env` (``cs-pibt``: its shield), a trained model's :func:`trained_env`.

    :param method: a registered method, or a trained model's spec (``pretrained:NAME``, a model file or
        a run directory)
    """
    from sb3_mapf.methods import METHODS

    return dict(METHODS[method].env) if method in METHODS else trained_env(method)


def method_env_kwargs(config: ExperimentConfig, method: str) -> dict[str, Any]:
    """The env arguments method ``method`` is evaluated with: :func:`eval_env_kwargs` with
    :func:`method_env` on top; the episodes (starts, targets, limits) stay the config's.

    :param method: as for :func:`method_env`
    """
    return {**eval_env_kwargs(config), **method_env(method)}


def evaluate_with_config(policy: Any, config: ExperimentConfig, method: str) -> Any:
    """Evaluate a model or policy on the episodes the config's ``eval`` section names, with the env
    settings the method fixes for itself (:func:`method_env_kwargs`)."""
    from sb3_mapf.evaluation.evaluation import evaluate

    return evaluate(
        policy,
        maps=config.eval.maps,
        n_agents=config.eval.agents,
        episodes=config.eval.episodes,
        seed=config.eval.seed,
        deterministic=config.eval.deterministic,
        method=method,
        scenarios=config.eval.scenarios,
        **method_env_kwargs(config, method),
    )


def run_experiment(
    config: ExperimentConfig,
    run_dir: str | Path,
    resume: bool = False,
    overwrite: bool = False,
    trust_pickle: bool = False,
) -> dict[str, Any]:
    """``sb3-mapf train``: :func:`train`, then the final evaluation and picture if the config enables them.

    The run directory stays locked until the evaluation and picture are written.

    :param resume: continue the run in ``run_dir`` from its newest good checkpoint
    :param overwrite: delete a previous run's files in ``run_dir`` first (fresh runs)
    :param trust_pickle: see :func:`train`

    :return: paths of what was written (``model``, the eval tables, ``picture``) and the eval result
    """
    from sb3_mapf.evaluation.plots import render_trajectory

    run_dir = Path(run_dir)
    with hold_run_dir(run_dir, resume=resume, overwrite=overwrite, extra=(config.render.out,)):
        model = train(config, run_dir, resume=resume, trust_pickle=trust_pickle)
        out: dict[str, Any] = {"model": run_dir / "model.zip"}
        if config.eval.enabled:
            result = evaluate_with_config(model, config, method=config.algo.name)
            out.update(result.write(run_dir, stem="eval"))
            out["result"] = result
        if config.render.enabled:
            kwargs = eval_env_kwargs(config)
            out["picture"] = render_trajectory(
                model,
                run_dir / config.render.out,
                map_name=config.render.map_name,
                n_agents=config.render.n_agents,
                seed=config.render.seed,
                **kwargs,
            )
    return out
