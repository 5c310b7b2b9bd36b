"""Action schemes: how the shared actor's outputs become actions for the env, the buffer and the critic.

The critic of MADDPG/MATD3 needs a differentiable action vector, so every action space needs a rule for
exploring, storing, relaxing and smoothing actions. One class per rule (a new scheme is one subclass):

* :class:`BoxActions` (any flat ``Box``): the tanh output in [-1, 1] is the action vector, scaled to the
  action bounds when executed; Gaussian (or an SB3 ``ActionNoise``) exploration.
* :class:`GaussianArgmax` (``Discrete(n)``, ``action_scheme="gaussian_argmax"``, the paper's Eq. 18):
  tanh outputs in [-1, 1]^n; exploration adds Gaussian noise, the argmax is executed and the noisy
  vector is stored for the critic.
* :class:`GumbelSoftmax` (``Discrete(n)``, ``action_scheme="gumbel_softmax"``): the actor outputs
  logits; exploration samples a hard Gumbel-softmax one-hot, the actor update uses the straight-through
  estimator, and target actions are argmax one-hots.

Arrays are ``(..., action_dim)`` action vectors; env actions are ints (Discrete) or ``(..., dim)``
floats (Box). NumPy draws use the global RNG, which SB3's ``set_random_seed`` seeds.
"""

from __future__ import annotations

# ruff: noqa: NPY002 - SB3 seeds the global numpy RNG (set_random_seed); we draw from it so `seed=` reproduces runs
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.noise import ActionNoise

from sb3_mapf.maddpg.buffers import action_vector_dim

__all__ = [
    "ACTION_SCHEMES",
    "ActionScheme",
    "BoxActions",
    "GaussianArgmax",
    "GumbelSoftmax",
    "action_scheme_class",
]

_BELOW_ONE = float(np.nextafter(np.float32(1.0), np.float32(0.0)))  # the largest float32 below 1

#: The relaxations of Discrete actions by their ``action_scheme`` name (filled by the subclasses).
ACTION_SCHEMES: dict[str, type[ActionScheme]] = {}


class ActionScheme(ABC):
    """The actions of one action space and relaxation; the defaults are those of tanh vectors in [-1, 1].

    Subclasses passing ``name="..."`` in their class statement become choices of ``action_scheme``.

    :param action_space: one agent's action space
    :param exploration_std: std of the Gaussian exploration noise on the actor's outputs
    :param temperature: temperature of Gumbel-softmax samples
    :param target_noise: std of the target policy smoothing noise (TD3); 0: none
    :param target_noise_clip: clip of that noise
    """

    #: The actor ends with tanh (outputs in [-1, 1]); ``False``: it outputs logits.
    squash: ClassVar[bool] = True

    def __init_subclass__(cls, name: str | None = None, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if name is not None:
            ACTION_SCHEMES[name] = cls

    def __init__(
        self,
        action_space: spaces.Space,
        exploration_std: float = 0.1,
        temperature: float = 1.0,
        target_noise: float = 0.0,
        target_noise_clip: float = 0.0,
    ) -> None:
        self.action_space = action_space
        self.action_dim = action_vector_dim(action_space)
        self.exploration_std = exploration_std
        self.temperature = temperature
        self.target_noise = target_noise
        self.target_noise_clip = target_noise_clip

    @staticmethod
    @abstractmethod
    def greedy(actor_out: th.Tensor) -> th.Tensor:
        """The executed action of the noise-free actor output (``predict``)."""

    @abstractmethod
    def to_env(self, vectors: np.ndarray) -> np.ndarray:
        """The env actions of stored action vectors."""

    @abstractmethod
    def encode(self, actions: np.ndarray) -> np.ndarray:
        """Action vectors to store for given env actions (e.g. a guide's), whose :meth:`to_env` they are."""

    def random(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Warm-up: ``n`` uniformly random (env actions, action vectors)."""
        vectors = np.random.uniform(-1.0, 1.0, size=(n, self.action_dim)).astype(np.float32)
        return self.to_env(vectors), vectors

    def explore(
        self, actor_out: np.ndarray, action_noise: ActionNoise | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rollouts: (env actions, action vectors) from the actor outputs of one row per slot."""
        noise = self._exploration_noise(actor_out.shape, action_noise)
        vectors = np.clip(actor_out + noise, -1.0, 1.0).astype(np.float32)
        return self.to_env(vectors), vectors

    def _exploration_noise(self, shape: tuple[int, ...], action_noise: ActionNoise | None) -> np.ndarray:
        return np.random.normal(0, self.exploration_std, shape)

    def relax(self, actor_out: th.Tensor) -> th.Tensor:
        """The critic's action vector of the current actor, differentiable (the actor update)."""
        return actor_out

    def target(self, actor_out: th.Tensor) -> th.Tensor:
        """The critic's action vector of the target actor (TD targets), with TD3's target smoothing."""
        if self.target_noise > 0:
            noise = (
                th.randn_like(actor_out)
                .mul_(self.target_noise)
                .clamp_(-self.target_noise_clip, self.target_noise_clip)
            )
            actor_out = (actor_out + noise).clamp(-1.0, 1.0)
        return actor_out

    def bc_loss(self, actor_out: th.Tensor, expert_actions: th.Tensor) -> th.Tensor:
        """Behaviour-cloning loss of the actor outputs to a guide's env actions, mean over rows."""
        raise ValueError(f"behaviour cloning needs a Discrete action space, got {self.action_space}")


class BoxActions(ActionScheme):
    """Box actions: the tanh vector, scaled to ``[low, high]`` when executed (as SB3's TD3)."""

    @staticmethod
    def greedy(actor_out: th.Tensor) -> th.Tensor:
        return actor_out

    def to_env(self, vectors: np.ndarray) -> np.ndarray:
        low, high = self.action_space.low, self.action_space.high  # type: ignore[attr-defined]
        return low + (0.5 * (vectors + 1.0) * (high - low))  # SB3's BasePolicy.unscale_action

    def encode(self, actions: np.ndarray) -> np.ndarray:
        low, high = self.action_space.low, self.action_space.high  # type: ignore[attr-defined]
        return (2.0 * ((np.asarray(actions) - low) / (high - low)) - 1.0).astype(np.float32)

    def _exploration_noise(self, shape: tuple[int, ...], action_noise: ActionNoise | None) -> np.ndarray:
        return action_noise() if action_noise is not None else super()._exploration_noise(shape, None)


class _DiscreteActions(ActionScheme):
    """Discrete actions: the argmax of the vector is executed; behaviour cloning is a cross-entropy."""

    @staticmethod
    def greedy(actor_out: th.Tensor) -> th.Tensor:
        return actor_out.argmax(dim=-1)

    def to_env(self, vectors: np.ndarray) -> np.ndarray:
        return np.argmax(vectors, axis=-1)

    def _one_hot(self, actions: np.ndarray) -> np.ndarray:
        return np.eye(self.action_dim, dtype=np.float32)[actions]

    def bc_loss(self, actor_out: th.Tensor, expert_actions: th.Tensor) -> th.Tensor:
        """Cross-entropy of the actor outputs (as logits) to the guide's actions."""
        return F.cross_entropy(actor_out.reshape(-1, actor_out.shape[-1]), expert_actions.reshape(-1))


class GaussianArgmax(_DiscreteActions, name="gaussian_argmax"):
    """The paper's scheme: a noisy tanh vector stored for the critic, its argmax executed."""

    def encode(self, actions: np.ndarray) -> np.ndarray:
        """A vector in [-1, 1]^n with the executed argmax: ``2 * one_hot - 1`` plus exploration noise."""
        one_hot = self._one_hot(actions)
        noise = np.random.normal(0, self.exploration_std, one_hot.shape)
        # the other entries stay below 1 (a large noise would tie them with the action's 1)
        vectors = np.clip(2.0 * one_hot - 1.0 + noise, -1, _BELOW_ONE)
        vectors[np.arange(len(actions)), actions] = 1.0
        return vectors.astype(np.float32)


class GumbelSoftmax(_DiscreteActions, name="gumbel_softmax"):
    """Logits; hard Gumbel-softmax one-hots explored and relaxed (straight-through), argmax targets."""

    squash = False

    def random(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        actions = np.random.randint(0, self.action_dim, size=n)
        return actions, self._one_hot(actions)

    def explore(
        self, actor_out: np.ndarray, action_noise: ActionNoise | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        gumbel = -np.log(-np.log(np.random.uniform(1e-10, 1.0, size=actor_out.shape)))
        actions = np.argmax(actor_out / self.temperature + gumbel, axis=-1)
        return actions, self._one_hot(actions)

    def encode(self, actions: np.ndarray) -> np.ndarray:
        return self._one_hot(actions)

    def relax(self, actor_out: th.Tensor) -> th.Tensor:
        return F.gumbel_softmax(actor_out, tau=self.temperature, hard=True)

    def target(self, actor_out: th.Tensor) -> th.Tensor:
        return F.one_hot(actor_out.argmax(dim=-1), self.action_dim).to(actor_out.dtype)


def action_scheme_class(action_scheme: str, action_space: spaces.Space) -> type[ActionScheme]:
    """The scheme of an action space: :class:`BoxActions` for a Box, ``ACTION_SCHEMES[action_scheme]`` else.

    :param action_scheme: a key of :data:`ACTION_SCHEMES` (checked for Box spaces too, where it is unused)
    :param action_space: one agent's action space (Discrete or flat Box)
    """
    if action_scheme not in ACTION_SCHEMES:
        raise ValueError(f"action_scheme must be one of {tuple(ACTION_SCHEMES)}, got {action_scheme!r}")
    action_vector_dim(action_space)  # a clear error for other spaces
    return BoxActions if isinstance(action_space, spaces.Box) else ACTION_SCHEMES[action_scheme]
