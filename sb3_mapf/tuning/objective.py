"""The real objective: train with a trial's reward weights, score on fixed evaluation episodes.

Each trial loads the base config with the user's ``--set`` overrides and the trial's
values (``env.reward.k1=...``), trains it with :func:`sb3_mapf.training.train` in its own
run directory, reporting intermediate scores to the pruner through
:class:`~sb3_mapf.tuning.pruning.TrialEvalCallback`, then evaluates the final policy.

The evaluation does not depend on the weights being tried: the same maps, team sizes,
episodes and seeds for every trial, the env built with the *base* config's reward weights
(they change no dynamics, only the reward, which is not scored), and the score made of
success, collisions and time (:mod:`sb3_mapf.tuning.scoring`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import torch

from sb3_mapf.tuning.identity import EVALUATION_KEYS
from sb3_mapf.tuning.scoring import TaskMetrics, objective_values, scalar_score
from sb3_mapf.tuning.search_space import SearchSpace


def task_metrics(episodes: Sequence[Any]) -> TaskMetrics:
    """Pool evaluation episodes (:class:`sb3_mapf.evaluation.EpisodeRecord`) of all maps and team sizes.

    :param episodes: the episodes (``EvalResult.episodes``)
    :return: success rate over episodes, collision rate over (episode, agent) pairs, mean
        time to target over agents (never-arrived agents charged the episode's time limit)
    """
    if not episodes:
        raise ValueError("task_metrics needs at least one evaluation episode")
    collided = np.concatenate([np.asarray(e.collisions) > 0 for e in episodes])
    times = np.concatenate([e.charged_time for e in episodes])
    return TaskMetrics(
        success_rate=float(np.mean([e.success for e in episodes])),
        collision_rate=float(collided.mean()),
        mean_time=float(times.mean()),
    )


@dataclass(frozen=True)
class EvaluationPlan:
    """The fixed evaluation every trial gets (defaults from the base config's ``eval`` section).

    :param maps: map names
    :param agents: team sizes
    :param episodes: final evaluation episodes per map and team size
    :param seed: episode ``e`` is reset with ``seed + e``
    :param intermediate_episodes: episodes of each intermediate (pruning) evaluation
    :param env_kwargs: env arguments (the base config's, including its reward weights)
    """

    maps: tuple[str, ...]
    agents: tuple[int, ...]
    episodes: int
    seed: int
    intermediate_episodes: int
    env_kwargs: dict[str, Any]

    def run(self, model: Any, episodes: int) -> TaskMetrics:
        """:return: the pooled metrics of ``model`` on ``episodes`` episodes per map and team size."""
        from sb3_mapf.evaluation import evaluate

        result = evaluate(
            model,
            maps=list(self.maps),
            n_agents=list(self.agents),
            episodes=episodes,
            seed=self.seed,
            **self.env_kwargs,
        )
        return task_metrics(result.episodes)


@dataclass(frozen=True)
class TrainingObjective:
    """``callable(trial)`` that trains with the trial's values and returns its score(s).

    Picklable, so ``--workers`` can send it to worker processes.

    :param base_config: the config file being tuned
    :param space: the search space
    :param overrides: the user's ``--set`` overrides, applied before the trial's values
    :param trials_dir: each trial trains in ``<trials_dir>/trial_<number>``
    :param mode: ``"single"`` or ``"multi"``
    :param evaluations: intermediate evaluations (reports to the pruner) per trial; 0 = none
    :param eval_episodes: final evaluation episodes (default: the config's ``eval.episodes``)
    :param intermediate_episodes: episodes of an intermediate evaluation (default: a quarter
        of the final ones, at least 2), cheaper because the pruner only needs a ranking
    :param eval_seed: evaluation seed (default: the config's ``eval.seed``)
    :param torch_threads: torch intra-op threads per trial where the config's
        ``train.torch_threads`` leaves it open. 1 by default: these networks are
        small, and several threads per process on a shared or busy machine spend their time
        spinning (measured on 2 cores under load: 800 training steps 66 s with 2 threads,
        8 s with 1), the more so with ``--workers``
    """

    base_config: str
    space: SearchSpace
    overrides: tuple[str, ...] = ()
    trials_dir: str = "runs/tune/trials"
    mode: str = "single"
    evaluations: int = 3
    eval_episodes: int | None = None
    intermediate_episodes: int | None = None
    eval_seed: int | None = None
    torch_threads: int = 1

    def plan(self) -> EvaluationPlan:
        """:return: the fixed evaluation, from the base config (with the user's overrides)."""
        from sb3_mapf.config import load_config
        from sb3_mapf.training.train import eval_env_kwargs

        base = load_config(self.base_config, list(self.overrides))
        episodes = self.eval_episodes or base.eval.episodes
        return EvaluationPlan(
            maps=tuple(base.eval.maps),
            agents=tuple(base.eval.agents),
            episodes=episodes,
            seed=base.eval.seed if self.eval_seed is None else self.eval_seed,
            intermediate_episodes=self.intermediate_episodes or max(2, episodes // 4),
            env_kwargs=eval_env_kwargs(base),
        )

    def evaluation_settings(self) -> dict[str, int]:
        """:return: what every trial is scored on, by :data:`~sb3_mapf.tuning.identity.EVALUATION_KEYS`
        (part of the study's identity, and recorded with each trial)."""
        plan = self.plan()
        values = {
            "eval_episodes": plan.episodes,
            "intermediate_episodes": plan.intermediate_episodes,
            "eval_seed": plan.seed,
            "evaluations": self.evaluations,
        }
        return {key: values[key] for key in EVALUATION_KEYS}

    def __call__(self, trial: optuna.Trial) -> float | tuple[float, float]:
        from sb3_mapf.config import load_config
        from sb3_mapf.training import train
        from sb3_mapf.tuning.pruning import TrialDiverged, TrialEvalCallback, parameters_finite

        values = self.space.suggest(trial)
        config = load_config(self.base_config, [*self.overrides, *self.space.overrides(values)])
        # Several trials (and workers) print at once: keep training quiet, the runner reports.
        config.train.progress_bar = False
        config.train.verbose = 0
        config.train.loggers = [name for name in config.train.loggers if name != "stdout"]
        if config.train.torch_threads is None:
            config.train.torch_threads = self.torch_threads
        torch.set_num_threads(config.train.torch_threads)  # for the evaluations too
        plan = self.plan()
        total = config.train.total_timesteps
        callback = TrialEvalCallback(
            trial,
            evaluate=lambda model: scalar_score(plan.run(model, plan.intermediate_episodes)),
            eval_freq=total // (self.evaluations + 1) if self.evaluations else 0,
            report=self.mode == "single",
            max_reports=self.evaluations,
        )
        run_dir = Path(self.trials_dir) / f"trial_{trial.number:04d}"
        model = train(config, run_dir, callbacks=[callback])
        callback.raise_if_pruned()
        if not parameters_finite(model):
            raise TrialDiverged(f"policy parameters are non-finite after {model.num_timesteps} timesteps")
        metrics = plan.run(model, plan.episodes)
        for key, value in {**metrics.as_dict(), **self.evaluation_settings()}.items():
            trial.set_user_attr(key, value)
        trial.set_user_attr("run_dir", str(run_dir))
        if not metrics.is_finite():
            raise TrialDiverged(f"evaluation metrics are not finite: {metrics}")
        return objective_values(metrics, self.mode)
