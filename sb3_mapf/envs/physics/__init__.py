"""The physics of the world: the registry of world models, their compiled loops beside it.

A physics is a :class:`~sb3_mapf.envs.world.World` (subclass): the state of the discs and how a step
moves them. ``"rigid"`` is the world of :mod:`sb3_mapf.envs.world` (walls per axis, a move that would
make two discs overlap is undone; :mod:`~sb3_mapf.envs.physics.kernels`, with the acceleration-limited
drives of :mod:`~sb3_mapf.envs.physics.drive_kernels`); ``"mpe"`` is OpenAI's multi-agent particle
environment's engine (:mod:`~sb3_mapf.envs.physics.mpe`: action forces, damping, soft contacts with
discs and walls; :mod:`~sb3_mapf.envs.physics.mpe_kernels`). A new physics is one module with its World
subclass and one entry in :data:`PHYSICS`; ``mapf_v0(physics=PhysicsOptions(model=...))`` picks it.

This package imports no world at import time (the entries are ``"module:Class"`` names), so the
world's modules can import its kernels without a cycle.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["PHYSICS", "world_class"]

#: Physics models of ``mapf_v0`` (``PhysicsOptions.model``) -> their World class, ``"module:Class"``.
PHYSICS: dict[str, str] = {
    "rigid": "sb3_mapf.envs.world:World",
    "mpe": "sb3_mapf.envs.physics.mpe:MPEWorld",
}


def world_class(model: str) -> Any:
    """The World class of the physics ``model`` (one of :data:`PHYSICS`).

    :raises ValueError: naming the model and the allowed ones
    """
    if model not in PHYSICS:
        raise ValueError(f"physics model must be one of {list(PHYSICS)}, got {model!r}")
    module, name = PHYSICS[model].split(":")
    return getattr(importlib.import_module(module), name)
