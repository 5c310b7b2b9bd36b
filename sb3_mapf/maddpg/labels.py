"""Where imitation labels come from: the label sources of ``bc_source`` and the teacher's labels in infos.

One home for what the MADDPG family (:class:`~sb3_mapf.maddpg.matd3.MATD3`) and the behaviour-cloning
pretraining of the shared SB3 learners (:mod:`sb3_mapf.training.pretrain`) both read, so that
``bc_source`` means the same everywhere: ``"guide"`` is the observation's guide one-hot
(``env.obs_layout.expert``), ``"teacher"`` the centralized planner's ``info["teacher_action"]`` that
``make_vec_env(..., teacher=...)`` writes (the infos of a step label the observation that step returns, the
reset's infos the first one).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["BC_SOURCES", "check_teacher_options", "reset_infos", "teacher_from_infos"]

#: The values of ``bc_source``.
BC_SOURCES = ("guide", "teacher")


def check_teacher_options(bc_source: str, teacher_rollout_prob: Any) -> None:
    """Validate ``bc_source`` and ``teacher_rollout_prob`` (a probability, a pair or a schedule)."""
    if bc_source not in BC_SOURCES:
        raise ValueError(f"bc_source must be one of {list(BC_SOURCES)}, got {bc_source!r}")
    if callable(teacher_rollout_prob):
        return
    values = teacher_rollout_prob
    if not isinstance(values, list | tuple):
        values = [values]
    try:
        ok = len(values) in (1, 2) and all(0.0 <= float(v) <= 1.0 for v in values)
    except (TypeError, ValueError):
        ok = False
    if not ok or any(isinstance(v, bool) for v in values):
        raise ValueError(
            "teacher_rollout_prob must be a probability in [0, 1], a pair (start, end) of them (linear "
            f"over training) or a schedule progress_remaining -> probability, got {teacher_rollout_prob!r}"
        )


def reset_infos(env: Any) -> list[dict[str, Any]]:
    """The infos of the last reset: SB3 wrappers such as ``VecMonitor`` keep their own, never-filled
    ``reset_infos``, so the first wrapped env down the chain that has a teacher label is asked."""
    while env is not None:
        infos = getattr(env, "reset_infos", None) or []
        if any("teacher_action" in info for info in infos):
            return list(infos)
        env = getattr(env, "venv", None)
    return []


def teacher_from_infos(infos: list[dict[str, Any]], n: int) -> np.ndarray:
    """``info["teacher_action"]`` per slot (-1 where an info has none)."""
    if len(infos) != n:
        infos = [{}] * n
    return np.array([int(info.get("teacher_action", -1)) for info in infos], dtype=np.int64)
