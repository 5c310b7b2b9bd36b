"""The map curriculum of the paper (§5 Case 2): env1 → env5 by episode count, growing start–target range.

**How episodes are counted.** One episode is one episode of one env *copy*: all agents of a
copy start and end together (the episode ends when all are on target or at the step
limit), so a copy that finishes adds 1, whatever its number of agents. The count is summed
over the ``n_envs`` copies. With the paper's 1000 episodes per stage and 8 copies, each copy
plays about 125 episodes of each map.

**When a change takes effect.** The callback calls
``venv.env_method("configure", map_name=..., start_target_range=...)`` on every copy; the
env applies it at its next ``reset``. SuperSuit resets a finished copy inside the same
``step`` that ended it, so copies whose episode ended at the very step that crossed a stage
boundary play one more episode with the old setting; the others switch at their next
episode. After the last stage the curriculum stays on it with its final range.

**Team size.** A stage may set ``n_agents`` (agents per env copy). A vec env cannot change its
number of slots, so the callback cannot switch teams itself: at the step whose finished episodes
reach a stage with another team size it ends ``learn()`` (:attr:`CurriculumCallback.team_change`
says so), and :func:`sb3_mapf.training.train.train` builds the vec env of the new team and goes on
(:mod:`sb3_mapf.training.team_change`). SB3's loop stops before it stores that step's transition,
so the step is counted in ``num_timesteps`` but not stored (the buffer is replaced anyway); the
copies still mid-episode end there. ``CurriculumSetting.n_agents`` is ``None`` where neither the
stage nor the schedule's default gives a size (the env keeps its own).

**Range growth.** Within a stage the range moves linearly from ``range_begin`` to
``range_end`` in ``growth_steps`` equal increments (each increment is one ``env_method``
call). Ranges grow across stages by giving later stages larger ranges.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_mapf.config import CurriculumConfig, CurriculumStage

__all__ = ["CurriculumCallback", "CurriculumSchedule", "CurriculumSetting"]


@dataclass(frozen=True)
class CurriculumSetting:
    """What the envs should run: a stage index, its map and the current start–target range."""

    stage: int
    map_name: str
    start_target_range: tuple[float, float] | None
    #: agents per env copy (``None``: the env's own)
    n_agents: int | None = None


class CurriculumSchedule:
    """Pure schedule: total episodes seen → :class:`CurriculumSetting`.

    :param stages: the stages in order
    :param growth_steps: number of range increments per stage
    :param n_agents: agents per env copy of the stages that give none (the config's ``env.n_agents``);
        ``None``: such stages leave the team as it is
    """

    def __init__(
        self, stages: Sequence[CurriculumStage], growth_steps: int = 10, n_agents: int | None = None
    ) -> None:
        if not stages:
            raise ValueError("a curriculum needs at least one stage")
        if growth_steps < 1:
            raise ValueError(f"growth_steps must be >= 1, got {growth_steps}")
        if n_agents is not None and (
            isinstance(n_agents, bool) or not isinstance(n_agents, int) or n_agents < 1
        ):
            raise ValueError(f"n_agents must be a positive integer or None, got {n_agents!r}")
        self.stages = list(stages)
        self.growth_steps = growth_steps
        self.n_agents = n_agents
        # boundaries[k] = episodes seen when stage k starts
        self.boundaries = np.concatenate([[0], np.cumsum([s.episodes for s in self.stages])]).astype(int)

    @classmethod
    def from_config(cls, config: CurriculumConfig, n_agents: int | None = None) -> CurriculumSchedule:
        """The schedule of a config section (``n_agents``: the default team, ``env.n_agents``)."""
        return cls(config.stages, config.growth_steps, n_agents)

    @property
    def total_episodes(self) -> int:
        return int(self.boundaries[-1])

    def setting(self, episodes: int) -> CurriculumSetting:
        """The setting after ``episodes`` finished episodes."""
        if episodes < 0:
            raise ValueError(f"episodes must be >= 0, got {episodes}")
        k = int(np.searchsorted(self.boundaries, episodes, side="right")) - 1
        k = min(k, len(self.stages) - 1)
        stage = self.stages[k]
        n_agents = stage.n_agents if stage.n_agents is not None else self.n_agents
        if stage.range_begin is None:
            return CurriculumSetting(k, stage.map_name, None, n_agents)
        begin = np.asarray(stage.range_begin, dtype=float)
        end = np.asarray(stage.range_end if stage.range_end is not None else stage.range_begin, dtype=float)
        progress = min(1.0, (episodes - self.boundaries[k]) / stage.episodes)
        level = np.floor(progress * self.growth_steps) / self.growth_steps
        lo, hi = begin + (end - begin) * level
        return CurriculumSetting(k, stage.map_name, (round(float(lo), 6), round(float(hi), 6)), n_agents)


class CurriculumCallback(BaseCallback):
    """Moves the training envs through a :class:`CurriculumSchedule` by episode count.

    Works with any SB3 algorithm whose vec env implements ``env_method`` (ours does, also with
    ``num_cpus > 1``). Logs ``curriculum/stage``, ``curriculum/map``, ``curriculum/episodes``,
    ``curriculum/n_agents`` (agents per env copy of the env in play) and
    ``curriculum/range_lo``/``range_hi``. Its state (episodes seen, and the team size of the env in
    play) goes into checkpoints through :meth:`state_dict` / :meth:`load_state_dict`.

    A stage with another team size than the env in play ends ``learn()`` (see the module docstring);
    :attr:`team_change` is then True until the next ``learn()``.

    :param schedule: the schedule, or a :class:`~sb3_mapf.config.CurriculumConfig`
    :param n_agents: agents per env copy; by default read from the vec env (``venv.n_agents``) at
        every ``learn()``
    :param verbose: 1 prints every stage change
    :param stop_at_end: end ``learn()`` once the schedule's episodes are all played; by default the
        ``stop_at_end`` of a :class:`~sb3_mapf.config.CurriculumConfig`, else False
    """

    def __init__(
        self,
        schedule: CurriculumSchedule | CurriculumConfig,
        n_agents: int | None = None,
        verbose: int = 0,
        stop_at_end: bool | None = None,
    ) -> None:
        super().__init__(verbose)
        if stop_at_end is None:
            stop_at_end = bool(getattr(schedule, "stop_at_end", False))
        self.stop_at_end = stop_at_end
        self.schedule = (
            schedule if isinstance(schedule, CurriculumSchedule) else CurriculumSchedule.from_config(schedule)
        )
        self._given_n_agents = n_agents
        self.n_agents = n_agents
        self.episodes = 0
        self.current: CurriculumSetting | None = None
        #: (episodes seen, setting) for every change sent to the envs
        self.history: list[tuple[int, CurriculumSetting]] = []
        #: the last ``learn()`` ended because the schedule reached a stage with another team size
        self.team_change = False

    # ------------------------------------------------------------------ state

    def state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = {"episodes": int(self.episodes)}
        if self.n_agents is not None:  # which team the checkpointed env and buffer hold
            state["n_agents"] = int(self.n_agents)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.episodes = int(state["episodes"])
        self.current = None  # re-send the setting at the next step / training start

    def setting(self) -> CurriculumSetting:
        """The schedule's setting after the episodes seen so far."""
        return self.schedule.setting(self.episodes)

    # ------------------------------------------------------------------ SB3 hooks

    def _on_training_start(self) -> None:
        # read at every learn(): train() continues with a vec env of another team after a team change
        self.n_agents = self._given_n_agents or int(getattr(self.training_env, "n_agents", 1))
        self.team_change = False
        self.current = None
        setting = self.setting()
        finished = self.stop_at_end and self.episodes >= self.schedule.total_episodes
        # (a last stage whose episodes all end in the step that reaches it needs no env of its own)
        if not finished and setting.n_agents is not None and setting.n_agents != self.n_agents:
            raise ValueError(
                f"the curriculum's stage {setting.stage} plays {setting.n_agents} agents per env copy, the "
                f"training env has {self.n_agents}: build the env for the stage being played "
                "(sb3_mapf.training.train does)"
            )
        self._apply(setting)

    def _on_step(self) -> bool:
        dones = np.asarray(self.locals.get("dones", ()), dtype=bool)
        if dones.size:
            n = self.n_agents or 1
            if dones.size % n:
                raise ValueError(f"{dones.size} vec-env slots is not a multiple of n_agents={n}")
            # all agents of a copy end together; any() is robust to a slot that lags a step
            self.episodes += int(dones.reshape(-1, n).any(axis=1).sum())
        setting = self.setting()
        finished = self.stop_at_end and self.episodes >= self.schedule.total_episodes
        # (a last stage whose episodes all end in the step that reaches it needs no env of its own)
        if not finished and setting.n_agents is not None and setting.n_agents != self.n_agents:
            # this vec env cannot hold the next stage's team: learn() ends, train() goes on with a new one
            self.team_change = True
            if self.verbose:
                print(
                    f"curriculum: stage {setting.stage} ({setting.map_name}) after {self.episodes} episodes "
                    f"changes the team from {self.n_agents} to {setting.n_agents} agents per env copy"
                )
            return False
        if setting != self.current:
            self._apply(setting)
        # recorded every step (a dict write) so that every logged row carries the stage
        self.logger.record("curriculum/episodes", self.episodes)
        self.logger.record("curriculum/stage", setting.stage)
        self.logger.record("curriculum/map", setting.map_name)
        self.logger.record("curriculum/n_agents", self.n_agents)
        if setting.start_target_range is not None:
            self.logger.record("curriculum/range_lo", setting.start_target_range[0])
            self.logger.record("curriculum/range_hi", setting.start_target_range[1])
        if finished:
            if self.verbose:
                print(f"curriculum: all {self.schedule.total_episodes} episodes played, training ends")
            return False
        return True

    def _apply(self, setting: CurriculumSetting) -> None:
        kwargs: dict[str, Any] = {"map_name": setting.map_name}
        if setting.start_target_range is not None:
            kwargs["start_target_range"] = setting.start_target_range
        self.training_env.env_method("configure", **kwargs)
        if self.verbose and (self.current is None or setting.stage != self.current.stage):
            print(f"curriculum: stage {setting.stage} ({setting.map_name}) after {self.episodes} episodes")
        self.current = setting
        self.history.append((self.episodes, setting))
