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


class CurriculumSchedule:
    """Pure schedule: total episodes seen → :class:`CurriculumSetting`.

    :param stages: the stages in order
    :param growth_steps: number of range increments per stage
    """

    def __init__(self, stages: Sequence[CurriculumStage], growth_steps: int = 10) -> None:
        if not stages:
            raise ValueError("a curriculum needs at least one stage")
        if growth_steps < 1:
            raise ValueError(f"growth_steps must be >= 1, got {growth_steps}")
        self.stages = list(stages)
        self.growth_steps = growth_steps
        # boundaries[k] = episodes seen when stage k starts
        self.boundaries = np.concatenate([[0], np.cumsum([s.episodes for s in self.stages])]).astype(int)

    @classmethod
    def from_config(cls, config: CurriculumConfig) -> CurriculumSchedule:
        return cls(config.stages, config.growth_steps)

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
        if stage.range_begin is None:
            return CurriculumSetting(k, stage.map_name, None)
        begin = np.asarray(stage.range_begin, dtype=float)
        end = np.asarray(stage.range_end if stage.range_end is not None else stage.range_begin, dtype=float)
        progress = min(1.0, (episodes - self.boundaries[k]) / stage.episodes)
        level = np.floor(progress * self.growth_steps) / self.growth_steps
        lo, hi = begin + (end - begin) * level
        return CurriculumSetting(k, stage.map_name, (round(float(lo), 6), round(float(hi), 6)))


class CurriculumCallback(BaseCallback):
    """Moves the training envs through a :class:`CurriculumSchedule` by episode count.

    Works with any SB3 algorithm whose vec env implements ``env_method`` (ours does, also with
    ``num_cpus > 1``). Logs ``curriculum/stage``, ``curriculum/map``, ``curriculum/episodes``
    and ``curriculum/range_lo``/``range_hi``. Its state (episodes seen) goes into
    checkpoints through :meth:`state_dict` / :meth:`load_state_dict`.

    :param schedule: the schedule, or a :class:`~sb3_mapf.config.CurriculumConfig`
    :param n_agents: agents per env copy; by default read from the vec env (``venv.n_agents``)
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
        self.n_agents = n_agents
        self.episodes = 0
        self.current: CurriculumSetting | None = None
        #: (episodes seen, setting) for every change sent to the envs
        self.history: list[tuple[int, CurriculumSetting]] = []

    # ------------------------------------------------------------------ state

    def state_dict(self) -> dict[str, Any]:
        return {"episodes": int(self.episodes)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.episodes = int(state["episodes"])
        self.current = None  # re-send the setting at the next step / training start

    # ------------------------------------------------------------------ SB3 hooks

    def _on_training_start(self) -> None:
        if self.n_agents is None:
            self.n_agents = int(getattr(self.training_env, "n_agents", 1))
        self._apply(self.schedule.setting(self.episodes))

    def _on_step(self) -> bool:
        dones = np.asarray(self.locals.get("dones", ()), dtype=bool)
        if dones.size:
            n = self.n_agents or 1
            if dones.size % n:
                raise ValueError(f"{dones.size} vec-env slots is not a multiple of n_agents={n}")
            # all agents of a copy end together; any() is robust to a slot that lags a step
            self.episodes += int(dones.reshape(-1, n).any(axis=1).sum())
        setting = self.schedule.setting(self.episodes)
        if setting != self.current:
            self._apply(setting)
        # recorded every step (a dict write) so that every logged row carries the stage
        self.logger.record("curriculum/episodes", self.episodes)
        self.logger.record("curriculum/stage", setting.stage)
        self.logger.record("curriculum/map", setting.map_name)
        if setting.start_target_range is not None:
            self.logger.record("curriculum/range_lo", setting.start_target_range[0])
            self.logger.record("curriculum/range_hi", setting.start_target_range[1])
        if self.stop_at_end and self.episodes >= self.schedule.total_episodes:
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
