"""What the MADDPG family reads of the ``obs_layout`` an env publishes (``mapf_v0``'s ObsLayout).

Named slices of one agent's observation (the guide's one-hot, the position the k-nearest critic measures)
and the replay buffer's compact storage of the lattice maps. Any env without ``obs_layout`` gets
``None``: the algorithm then needs the slices as arguments, and the buffer stores float32.
"""

from __future__ import annotations

from stable_baselines3.common.vec_env import VecEnv

from sb3_mapf.maddpg.buffers import ObsSegment

__all__ = ["auto_obs_segments", "obs_layout_slice"]


def obs_layout_slice(env: VecEnv | None, name: str) -> slice | None:
    """The slice ``name`` of the ``obs_layout`` an env publishes (``mapf_v0``'s ObsLayout), or ``None``.

    :param env: the vec env (``None``, or an env without ``obs_layout``: ``None``)
    :param name: a part of the observation, e.g. ``"lattice"`` or ``"expert"``
    """
    if env is None:
        return None
    try:
        layout = env.get_attr("obs_layout", indices=[0])[0]
    except (AttributeError, TypeError):
        return None
    part = layout.get(name) if isinstance(layout, dict) else getattr(layout, name, None)
    return part if isinstance(part, slice) else None


def auto_obs_segments(env: VecEnv | None, obs_dim: int) -> list[ObsSegment] | None:
    """Compact storage for envs that publish an ``obs_layout`` with a ``lattice`` slice (``mapf_v0``).

    The lattice maps take values in multiples of 0.5 in [0, 127.5] and are stored as ``uint8`` of
    ``2 * x`` (exact: checked on every insert, promoted to float32 otherwise); the rest stays float32.
    Any other env: ``None`` (float32).
    """
    lattice = obs_layout_slice(env, "lattice")
    if lattice is None:
        return None
    start, stop = lattice.start or 0, lattice.stop if lattice.stop is not None else obs_dim
    segments = [ObsSegment(start, stop, "uint8", 0.5)]
    if start > 0:
        segments.insert(0, ObsSegment(0, start, "float32", 1.0))
    if stop < obs_dim:
        segments.append(ObsSegment(stop, obs_dim, "float32", 1.0))
    return segments
