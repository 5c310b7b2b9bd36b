"""Joint replay buffer: whole env copies per time step, for a central critic.

SB3's :class:`~stable_baselines3.common.buffers.ReplayBuffer` samples one random vec-env slot per row,
which would tear apart the N agents of one env copy. :class:`JointReplayBuffer` stores, per env copy
and time step, the N observations, actions, rewards, next observations, dones and time-outs, and
samples joint transitions of shape ``(batch, N, ...)``. Slot ``copy * N + agent`` of the vec env
(SuperSuit's order) is agent ``agent`` of copy ``copy``.

Memory:

* ``optimize_memory_usage=True`` stores each observation once (the next observation of row ``t`` is the
  observation of row ``t + 1``, as in SB3). Unlike SB3 this keeps time-outs correct: the true next
  observation of the (rare) episode-ending rows is kept aside in ``final_observations``.
* ``obs_segments`` stores parts of the observation in compact dtypes. An integer segment stores
  ``round(x / scale)`` and is **checked exact on every insert**; if a value is not representable the
  segment is promoted to float32 (``strict=False``, with a warning; already stored values are exact) or
  a :class:`ValueError` is raised (``strict=True``). A ``float16`` segment is lossy (relative error
  <= 2**-11, values must be finite and |x| <= 65504) and is only used when asked for.

Teacher labels (``teacher=True``): the env's ``info["teacher_action"]`` of step ``t`` is the
centralized teacher's action at the state *after* the step, so row ``t`` stores it as the label of
its next observation: a state the learner's own rollout visited, labelled by the teacher (DAgger
data, no alignment needed). SuperSuit merges the reset's infos into the step that ends an episode,
so there the label belongs to the new episode's first observation, not to the stored next
observation: such rows, and rows without a label, are masked (``teacher_mask`` 0).
"""

from __future__ import annotations

# ruff: noqa: NPY002 - SB3 seeds the global numpy RNG (set_random_seed); we draw from it so `seed=` reproduces runs
import io
import pathlib
import warnings
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, ReplayBuffer
from stable_baselines3.common.save_util import open_path
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env import VecNormalize

from sb3_mapf.envs.memory_budget import check_fits
from sb3_mapf.plain_data import PlainDataError, decode, encode
from sb3_mapf.plain_npz import read_npz, write_npz

__all__ = [
    "JointReplayBuffer",
    "JointReplaySamples",
    "JointTeacherSamples",
    "ObsSegment",
    "action_vector_dim",
]

#: Version of the ``.npz`` layout written by :meth:`JointReplayBuffer.save`.
BUFFER_FORMAT = 1


class ObsSegment(NamedTuple):
    """Storage of ``obs[start:stop]``: as ``dtype`` after dividing by ``scale``."""

    start: int
    stop: int
    dtype: str = "float32"
    scale: float = 1.0


#: The classes a saved buffer's state may rebuild (:mod:`sb3_mapf.plain_data`), by their names in the
#: file: a buffer holds arrays, numbers and its observation segments, nothing else.
BUFFER_STATE_CLASSES: dict[str, type] = {"sb3_mapf.maddpg.buffers:ObsSegment": ObsSegment}


class JointReplaySamples(NamedTuple):
    """A batch of joint transitions.

    Shapes: observations ``(batch, N, obs_dim)``, actions ``(batch, N, action_dim)``, the rest ``(batch, N)``.

    ``dones`` are already masked by time-outs (1 only for true terminations).
    """

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor


class JointTeacherSamples(NamedTuple):
    """A batch of joint transitions of a buffer built with ``teacher=True``: the fields of
    :class:`JointReplaySamples`, then ``teacher_actions`` (int64 ``(batch, N)``, the teacher's actions at
    ``next_observations``) and ``teacher_mask`` (float ``(batch, N)``, 1 where that label is valid)."""

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    teacher_actions: th.Tensor
    teacher_mask: th.Tensor


def action_vector_dim(action_space: spaces.Space) -> int:
    """Size of the action vector the critic sees: ``n`` for ``Discrete(n)``, ``shape[0]`` for a flat Box."""
    if isinstance(action_space, spaces.Discrete):
        return int(action_space.n)
    if isinstance(action_space, spaces.Box) and len(action_space.shape) == 1:
        return int(action_space.shape[0])
    raise ValueError(f"Unsupported action space {action_space}: use Discrete or a flat Box")


def _validate_segments(segments: Sequence[ObsSegment], obs_dim: int) -> list[ObsSegment]:
    segments = [ObsSegment(*s) for s in segments]
    pos = 0
    for seg in sorted(segments, key=lambda s: s.start):
        if seg.start != pos or seg.stop <= seg.start:
            raise ValueError(f"obs_segments must tile 0..{obs_dim} without gaps or overlaps, got {segments}")
        if np.dtype(seg.dtype).kind not in "uif":
            raise ValueError(f"obs segment dtype must be numeric, got {seg.dtype!r}")
        if not seg.scale > 0:
            raise ValueError(f"obs segment scale must be > 0, got {seg.scale!r}")
        pos = seg.stop
    if pos != obs_dim:
        raise ValueError(f"obs_segments cover 0..{pos}, the observation has {obs_dim} values")
    return sorted(segments, key=lambda s: s.start)


class JointReplayBuffer(ReplayBuffer):
    """Replay buffer of joint transitions (all N agents of one env copy at one time step).

    It subclasses SB3's ``ReplayBuffer`` (so SB3's off-policy loop accepts it) but allocates its own arrays
    (SB3's per-slot arrays are not built). It is saved as an ``.npz`` of its arrays and settings
    (:meth:`save`, :meth:`load`; no pickle, so loading a file runs no code), which is what
    ``MATD3.save_replay_buffer`` / ``load_replay_buffer`` use.

    :param buffer_size: capacity in **joint transitions** (one env copy, one time step)
    :param observation_space: one agent's observation space (flat Box)
    :param action_space: one agent's action space (Discrete or flat Box)
    :param device: torch device of the sampled tensors
    :param n_envs: vec-env slots (``n_copies * n_agents``), as SB3 passes it
    :param optimize_memory_usage: store each observation once (see module docstring)
    :param handle_timeout_termination: bootstrap through time-outs (``info["TimeLimit.truncated"]``)
    :param n_agents: agents per env copy
    :param obs_segments: compact storage of observation parts (``None``: one float32 segment)
    :param strict: raise instead of promoting a segment to float32 when a value is not exactly storable
    :param teacher: also store ``info["teacher_action"]`` as the label of each row's next observation
        (see the module docstring)
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        *,
        n_agents: int = 1,
        obs_segments: Sequence[ObsSegment] | None = None,
        strict: bool = False,
        teacher: bool = False,
    ):
        if not (isinstance(observation_space, spaces.Box) and len(observation_space.shape) == 1):
            raise ValueError(f"JointReplayBuffer needs a flat Box observation space, got {observation_space}")
        if n_agents < 1 or n_envs % n_agents != 0:
            raise ValueError(f"n_envs={n_envs} slots is not a multiple of n_agents={n_agents}")
        n_copies = n_envs // n_agents
        # BaseBuffer, not ReplayBuffer.__init__: that would allocate SB3's per-slot arrays
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_copies)
        self.buffer_size = max(buffer_size // n_copies, 1)  # rows; each row holds n_copies joint transitions
        self.n_agents = n_agents
        self.n_copies = n_copies
        self.obs_dim = int(observation_space.shape[0])
        self.action_dim = action_vector_dim(action_space)
        self.optimize_memory_usage = optimize_memory_usage
        self.handle_timeout_termination = handle_timeout_termination
        self.strict = strict
        self.obs_segments = _validate_segments(obs_segments or [ObsSegment(0, self.obs_dim)], self.obs_dim)

        shape = (self.buffer_size, n_copies, n_agents)
        # numpy's zeros are lazy: a buffer too large would fail (or swap) only when its rows fill up
        seg_bytes = sum((s.stop - s.start) * np.dtype(s.dtype).itemsize for s in self.obs_segments)
        per_slot = seg_bytes * (1 if optimize_memory_usage else 2) + 4 * self.action_dim + 12 + 3 * teacher
        need = int(np.prod(shape, dtype=np.int64)) * per_slot
        check_fits(need, f"a replay buffer of buffer_size={buffer_size}", "lower buffer_size (agent-steps)")
        self.observations = [np.zeros((*shape, s.stop - s.start), dtype=s.dtype) for s in self.obs_segments]
        self.next_observations = (
            None
            if optimize_memory_usage
            else [np.zeros((*shape, s.stop - s.start), dtype=s.dtype) for s in self.obs_segments]
        )
        # true next observation of episode-ending (row, copy) pairs when next obs are not stored
        self.final_observations: dict[tuple[int, int], list[np.ndarray]] = {}
        self.actions = np.zeros((*shape, self.action_dim), dtype=np.float32)
        self.rewards = np.zeros(shape, dtype=np.float32)
        self.dones = np.zeros(shape, dtype=np.float32)
        self.timeouts = np.zeros(shape, dtype=np.float32)
        self.teacher = bool(teacher)
        if self.teacher:
            self.teacher_actions = np.zeros(shape, dtype=np.int16)
            self.teacher_mask = np.zeros(shape, dtype=bool)

    # -- encoding ----------------------------------------------------------------------------------
    def _encode(self, obs: np.ndarray) -> list[np.ndarray]:
        """Split ``(..., obs_dim)`` float observations into the stored segment arrays (checked exact)."""
        parts = []
        for k, seg in enumerate(self.obs_segments):
            x = obs[..., seg.start : seg.stop]
            dtype = np.dtype(seg.dtype)
            if dtype.kind in "ui":
                q = np.rint(x / seg.scale)
                info = np.iinfo(dtype)
                if not (np.array_equal(q * seg.scale, x) and q.min() >= info.min and q.max() <= info.max):
                    self._promote(k, x)
                    parts.append(x.astype(np.float32))
                    continue
                parts.append(q.astype(dtype))
            elif dtype == np.float16:
                if not np.all(np.isfinite(x)) or np.abs(x).max(initial=0.0) > 65504:
                    self._promote(k, x)
                    parts.append(x.astype(np.float32))
                    continue
                parts.append((x / seg.scale).astype(dtype))
            else:
                parts.append((x / seg.scale).astype(dtype) if seg.scale != 1.0 else x.astype(dtype))
        return parts

    def _promote(self, k: int, x: np.ndarray) -> None:
        seg = self.obs_segments[k]
        msg = (
            f"observation values {seg.start}..{seg.stop} are not exactly storable as {seg.dtype} with scale "
            f"{seg.scale} (e.g. {x.ravel()[:5]})"
        )
        if self.strict:
            raise ValueError(msg + "; pass obs_segments=None to store float32")
        warnings.warn(
            msg + "; storing that part as float32 from now on (stored values stay exact)", stacklevel=3
        )
        self.obs_segments[k] = ObsSegment(seg.start, seg.stop, "float32", 1.0)
        stores = [self.observations] + (
            [self.next_observations] if self.next_observations is not None else []
        )
        for store in stores:
            store[k] = store[k].astype(np.float32) * np.float32(seg.scale)
        for key, parts in self.final_observations.items():
            parts = list(parts)
            parts[k] = parts[k].astype(np.float32) * np.float32(seg.scale)
            self.final_observations[key] = parts

    def _decode(self, parts: Sequence[np.ndarray]) -> np.ndarray:
        out = np.empty((*parts[0].shape[:-1], self.obs_dim), dtype=np.float32)
        for seg, part in zip(self.obs_segments, parts, strict=True):
            out[..., seg.start : seg.stop] = part
            if seg.scale != 1.0:
                out[..., seg.start : seg.stop] *= np.float32(seg.scale)
        return out

    def bytes_per_transition(self) -> float:
        """Bytes stored per joint transition (all N agents), amortised (final observations not counted)."""
        arrays = list(self.observations) + [self.actions, self.rewards, self.dones, self.timeouts]
        if self.teacher:
            arrays += [self.teacher_actions, self.teacher_mask]
        if self.next_observations is not None:
            arrays += list(self.next_observations)
        return sum(a.nbytes for a in arrays) / (self.buffer_size * self.n_copies)

    # -- SB3 buffer API ----------------------------------------------------------------------------
    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Add one vec-env step: ``obs``/``next_obs`` ``(slots, obs_dim)``, ``action`` ``(slots, A)``."""
        c, n = self.n_copies, self.n_agents
        # encode both at once: a segment promoted to float32 must be promoted for both
        both = np.stack([np.asarray(obs, dtype=np.float32), np.asarray(next_obs, dtype=np.float32)])
        parts = self._encode(both.reshape(2, c, n, self.obs_dim))
        obs_parts, next_parts = [p[0] for p in parts], [p[1] for p in parts]
        # a robot's own end in the team's episode (mapf_v0 arrival): d = 1 at its arrival, never a time-out
        own = np.array([bool(info.get("agent_done", False)) for info in infos]).reshape(c, n)
        team_done = np.asarray(done, dtype=np.float32).reshape(c, n)
        done = np.maximum(team_done, own)
        for k, part in enumerate(obs_parts):
            self.observations[k][self.pos] = part
        if self.optimize_memory_usage:
            nxt = (self.pos + 1) % self.buffer_size
            for k, part in enumerate(next_parts):
                self.observations[k][nxt] = part
            # the row we write now is no longer anybody's episode end
            for copy in range(c):
                self.final_observations.pop((self.pos, copy), None)
            for copy in np.flatnonzero(team_done.any(axis=1)):
                self.final_observations[(self.pos, int(copy))] = [p[copy].copy() for p in next_parts]
        else:
            for k, part in enumerate(next_parts):
                self.next_observations[k][self.pos] = part
        self.actions[self.pos] = np.asarray(action, dtype=np.float32).reshape(c, n, self.action_dim)
        self.rewards[self.pos] = np.asarray(reward, dtype=np.float32).reshape(c, n)
        self.dones[self.pos] = done
        if self.handle_timeout_termination:
            timeouts = [info.get("TimeLimit.truncated", False) for info in infos]
            self.timeouts[self.pos] = np.asarray(timeouts, dtype=np.float32).reshape(c, n) * (1.0 - own)
        if self.teacher:
            labels = np.array([info.get("teacher_action", -1) for info in infos], dtype=np.int64)
            labels = labels.reshape(c, n)
            valid = (labels >= 0) & (team_done == 0)  # an episode's end carries the next episode's label
            self.teacher_actions[self.pos] = np.where(valid, labels, 0)
            self.teacher_mask[self.pos] = valid
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True
            self.pos = 0

    def sample(
        self, batch_size: int, env: VecNormalize | None = None
    ) -> JointReplaySamples | JointTeacherSamples:
        """Sample ``batch_size`` joint transitions uniformly (rows and copies with replacement)."""
        if env is not None:
            raise ValueError("VecNormalize is not supported by JointReplayBuffer")
        upper = self.buffer_size if self.full else self.pos
        if upper == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        if not self.optimize_memory_usage:
            batch_inds = np.random.randint(0, upper, size=batch_size)
        elif self.full:  # row `pos` has no valid next observation (it is the oldest row's overwritten obs)
            batch_inds = (
                np.random.randint(1, self.buffer_size, size=batch_size) + self.pos
            ) % self.buffer_size
        else:
            batch_inds = np.random.randint(0, self.pos, size=batch_size)
        return self._get_samples(batch_inds, env=env)

    def _get_samples(
        self, batch_inds: np.ndarray, env: VecNormalize | None = None
    ) -> JointReplaySamples | JointTeacherSamples:
        copy_inds = np.random.randint(0, self.n_copies, size=len(batch_inds))
        obs = self._decode([p[batch_inds, copy_inds] for p in self.observations])
        if self.optimize_memory_usage:
            nxt = (batch_inds + 1) % self.buffer_size
            next_obs = self._decode([p[nxt, copy_inds] for p in self.observations])
            ends = np.flatnonzero(self.dones[batch_inds, copy_inds].any(axis=1))
            for j in ends:
                parts = self.final_observations.get((int(batch_inds[j]), int(copy_inds[j])))
                if parts is not None:
                    next_obs[j] = self._decode(parts)
        else:
            next_obs = self._decode([p[batch_inds, copy_inds] for p in self.next_observations])
        dones = self.dones[batch_inds, copy_inds] * (1.0 - self.timeouts[batch_inds, copy_inds])
        data = (
            obs,
            self.actions[batch_inds, copy_inds],
            next_obs,
            dones,
            self.rewards[batch_inds, copy_inds],
        )
        tensors = [self.to_torch(d) for d in data]
        if self.teacher:
            labels = self.teacher_actions[batch_inds, copy_inds].astype(np.int64)
            labels = th.as_tensor(labels, device=self.device)
            tensors += [labels, self.to_torch(self.teacher_mask[batch_inds, copy_inds].astype(np.float32))]
            return JointTeacherSamples(*tensors)
        return JointReplaySamples(*tensors)

    # -- episodes cut short ------------------------------------------------------------------------
    def truncate_last_trajectory(self) -> None:
        """End the episodes still open at the newest row as time-outs (as SB3's HER buffer does on load).

        For when the envs start new episodes instead of continuing the stored ones (a resumed run
        whose env state could not be saved): each open episode ends there and is bootstrapped from
        its last next observation. With ``optimize_memory_usage`` that observation sits in the
        following row, which the first new step overwrites, so it is kept aside in
        ``final_observations`` as for a real episode end.
        """
        if not (self.full or self.pos > 0):
            return
        last = (self.pos - 1) % self.buffer_size
        if self.optimize_memory_usage:
            for copy in range(self.n_copies):
                if not self.dones[last, copy].all():  # the team's episode is open (some robot's d is 0)
                    stored = [p[self.pos, copy].copy() for p in self.observations]
                    self.final_observations[(last, copy)] = stored
        open_rows = self.dones[last] == 0
        self.timeouts[last][open_rows] = 1.0
        self.dones[last][open_rows] = 1.0

    # -- files -------------------------------------------------------------------------------------
    def save(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """Write the buffer (arrays, position, settings, spaces) as an ``.npz`` that holds no code.

        :param path: a file name (``.npz`` is added when it has no suffix, as SB3 adds ``.pkl``) or an
            open binary file
        """
        state = {k: v for k, v in self.__dict__.items() if k != "device"}
        tree, arrays = encode(state, classes=BUFFER_STATE_CLASSES)
        file = open_path(path, "w", verbose=0, suffix="npz")
        try:
            write_npz(file, {"format": BUFFER_FORMAT, "class": type(self).__name__, "state": tree}, arrays)
        finally:
            if isinstance(path, str | pathlib.Path):
                file.close()

    @classmethod
    def load(
        cls, path: str | pathlib.Path | io.BufferedIOBase, device: th.device | str = "auto"
    ) -> JointReplayBuffer:
        """Read a buffer written by :meth:`save` (``np.load(allow_pickle=False)``: nothing in it can run).

        :raises ValueError: naming the file, for a file that is not such a buffer
        """
        file = open_path(path, "r", verbose=0, suffix="npz")
        name = str(getattr(file, "name", path))
        try:
            tree, arrays = read_npz(file, name)
            if not isinstance(tree, dict) or tree.get("format") != BUFFER_FORMAT:
                raise PlainDataError(f"not a replay buffer of format {BUFFER_FORMAT}")
            state = decode(tree["state"], arrays, classes=BUFFER_STATE_CLASSES)
            buffer = cls.__new__(cls)
            buffer.teacher = False  # files written before teacher labels existed have none
            buffer.__dict__.update(state)
            buffer._check_loaded()
        except (PlainDataError, KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"{name}: not a JointReplayBuffer file ({exc})") from None
        finally:
            if isinstance(path, str | pathlib.Path):
                file.close()
        buffer.device = get_device(device)
        return buffer

    def _check_loaded(self) -> None:
        shape = (self.buffer_size, self.n_copies, self.n_agents)
        stores = list(self.observations) + list(self.next_observations or [])
        widths = [s.stop - s.start for s in self.obs_segments]
        if [a.shape for a in self.observations] != [(*shape, w) for w in widths] or any(
            a.shape[:3] != shape for a in stores
        ):
            raise PlainDataError("observation arrays do not match the buffer's size and segments")
        for name in ("rewards", "dones", "timeouts"):
            if getattr(self, name).shape != shape:
                raise PlainDataError(f"{name} has shape {getattr(self, name).shape}, expected {shape}")
        if self.actions.shape != (*shape, self.action_dim) or not 0 <= self.pos < self.buffer_size:
            raise PlainDataError("actions or position do not match the buffer's size")
        if self.teacher and (self.teacher_actions.shape != shape or self.teacher_mask.shape != shape):
            raise PlainDataError(f"teacher labels do not have the buffer's shape {shape}")
