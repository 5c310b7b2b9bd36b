"""An SB3 callback that evaluates a trial during training and lets Optuna's pruner stop it.

Modelled on rl-baselines3-zoo's ``TrialEvalCallback``: every ``eval_freq`` timesteps it
scores the current policy, reports the score with ``trial.report`` and asks
``trial.should_prune``. Raising :class:`optuna.TrialPruned` inside ``learn`` would leave
the training loop half-way through a rollout, so the callback stops training by returning
``False`` and the objective raises after ``learn`` returns (:meth:`raise_if_pruned`).
It also watches the policy's parameters: a trial whose weights became NaN/inf is stopped
with :class:`TrialDiverged`, which the study records as a failed trial.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import optuna
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback


class TrialDiverged(RuntimeError):
    """Training produced non-finite parameters or a non-finite evaluation score."""


def parameters_finite(model: BaseAlgorithm) -> bool:
    """:return: whether every parameter of the model's policy (actor and critics) is finite."""
    return all(bool(torch.isfinite(p).all()) for p in model.policy.parameters())


class TrialEvalCallback(BaseCallback):
    """Report intermediate scores of a trial to Optuna and stop pruned or diverged trials.

    :param trial: the running trial
    :param evaluate: returns the score of a model (higher is better), e.g. a few fixed
        evaluation episodes turned into :func:`sb3_mapf.tuning.scoring.scalar_score`
    :param eval_freq: evaluate every this many timesteps (``model.num_timesteps``, i.e.
        agent-steps); 0 disables intermediate evaluation (divergence is then checked at the end only)
    :param report: report to the pruner; must be ``False`` for a multi-objective study, where
        Optuna supports no pruning
    :param max_reports: stop evaluating after this many reports (``None``: no limit); the
        objective uses it so that no intermediate evaluation duplicates the final one
    :param verbose: 1 prints each report
    """

    def __init__(
        self,
        trial: optuna.Trial,
        evaluate: Callable[[BaseAlgorithm], float],
        eval_freq: int,
        report: bool = True,
        max_reports: int | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose=verbose)
        if eval_freq < 0:
            raise ValueError(f"eval_freq must be >= 0, got {eval_freq}")
        self.trial = trial
        self.evaluate = evaluate
        self.eval_freq = eval_freq
        self.report = report
        self.max_reports = max_reports
        self.is_pruned = False
        self.last_score: float | None = None
        self.n_reports = 0
        self._next_eval = eval_freq

    def _on_step(self) -> bool:
        if self.eval_freq == 0 or self.num_timesteps < self._next_eval:
            return True
        while self._next_eval <= self.num_timesteps:
            self._next_eval += self.eval_freq
        if not parameters_finite(self.model):
            raise TrialDiverged(f"policy parameters became non-finite after {self.num_timesteps} timesteps")
        if not self.report or (self.max_reports is not None and self.n_reports >= self.max_reports):
            return True
        score = float(self.evaluate(self.model))
        if not math.isfinite(score):
            raise TrialDiverged(f"evaluation score {score} after {self.num_timesteps} timesteps")
        self.last_score = score
        self.n_reports += 1
        self.trial.report(score, step=self.num_timesteps)
        if self.verbose:
            print(f"trial {self.trial.number}: score {score:.6f} at {self.num_timesteps} timesteps")
        if self.trial.should_prune():
            self.is_pruned = True
            return False
        return True

    def raise_if_pruned(self) -> None:
        """Raise :class:`optuna.TrialPruned` if the pruner stopped this trial; call after ``learn``."""
        if self.is_pruned:
            raise optuna.TrialPruned(
                f"trial {self.trial.number} pruned at {self.num_timesteps} timesteps "
                f"(score {self.last_score})"
            )
