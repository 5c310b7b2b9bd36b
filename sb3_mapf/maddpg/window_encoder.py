"""The convolutional encoder of the shared actor's ``"cnn"`` architecture: the 9x9 maps as image channels.

A ``mapf_v0`` observation is a personal vector followed by 9x9 window maps (the paper's three lattice
maps, then any optional 9x9 channel of ``obs_extras``; :mod:`sb3_mapf.envs.layout`). The default actor
reads them as one flat vector, so it has to learn separately what "an agent one cell east" means at
every place of the window. :class:`WindowEncoder` reshapes the maps into ``(channels, 9, 9)``, runs a few
small 3x3 convolutions over them (the same weights at every cell) and concatenates the flattened
feature maps with the personal vector; the actor's MLP head (``net_arch``) follows.

Which values are maps comes from the layout, never from offsets written here: the observation size
names the layout (:func:`window_layout`), and every part of it that is one window is a channel.
"""

from __future__ import annotations

import itertools

import torch as th
from torch import nn

from sb3_mapf.envs.layout import (
    EXTRA_PARTS,
    LATTICE_PARTS,
    OBS_EXTRAS,
    WINDOW_CELLS,
    WINDOW_SIZE,
    ObsLayout,
    obs_layout,
)

__all__ = ["ACTOR_ARCHS", "CONV_CHANNELS", "WindowEncoder", "check_actor_arch", "window_layout"]

#: Architectures of :class:`~sb3_mapf.maddpg.policies.SharedActor`: ``"mlp"`` (the flat observation into
#: the MLP, the default), ``"cnn"`` (:class:`WindowEncoder`, then the MLP) and ``"greedy_prior"`` (the
#: MLP's scores added to the greedy rule's, :class:`~sb3_mapf.maddpg.greedy_prior.GreedyPrior`).
ACTOR_ARCHS: tuple[str, ...] = ("mlp", "cnn", "greedy_prior")
#: Output channels of the encoder's 3x3 convolutions (padding 1, so every map stays 9x9).
CONV_CHANNELS: tuple[int, ...] = (32, 32)


def check_actor_arch(arch: object) -> str:
    """``arch`` if it is one of :data:`ACTOR_ARCHS`.

    :raises ValueError: naming the bad value and the allowed ones
    """
    if not isinstance(arch, str) or arch not in ACTOR_ARCHS:
        raise ValueError(f"actor_arch must be one of {list(ACTOR_ARCHS)}, got {arch!r}")
    return arch


def window_layout(obs_dim: int) -> ObsLayout:
    """The ``mapf_v0`` layout whose observations have ``obs_dim`` values.

    Two layouts of the same size differ only in which optional 9x9 channels they hold, which the
    encoder reads alike (one channel each), so the first one found is as good as any.

    :raises ValueError: when no layout has that size (naming the sizes there are)
    """
    sizes = {}
    for k in range(len(OBS_EXTRAS) + 1):
        for extras in itertools.combinations(OBS_EXTRAS, k):
            layout = obs_layout(extras)
            sizes.setdefault(layout.size, (layout, extras))
    if obs_dim not in sizes:
        allowed = ", ".join(f"{size} ({'+'.join(e) or 'paper'})" for size, (_, e) in sorted(sizes.items()))
        raise ValueError(
            f"actor_arch 'cnn' needs a mapf_v0 observation; {obs_dim} values match no layout"
            f" (sizes: {allowed})"
        )
    return sizes[obs_dim][0]


class WindowEncoder(nn.Module):
    """``obs (B, obs_dim) -> features (B, out_dim)``: convolutions over the 9x9 maps, personal values beside.

    :param obs_dim: observation size of one agent (must be a ``mapf_v0`` layout's, :func:`window_layout`)
    :param activation_fn: activation after each convolution
    :param channels: output channels of each 3x3 convolution
    """

    def __init__(
        self,
        obs_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        channels: tuple[int, ...] = CONV_CHANNELS,
    ):
        super().__init__()
        layout = window_layout(obs_dim)
        maps, flat = [], []
        for part in LATTICE_PARTS + EXTRA_PARTS:
            where = getattr(layout, part.name)
            if where is not None:
                # every optional channel today is one window; one that is not would join the vector
                (maps if part.size == WINDOW_CELLS else flat).append(where)
        flat.insert(0, layout.personal)
        self.obs_dim = obs_dim
        self.n_maps = len(maps)
        # index buffers, not slices: extras need not follow the lattice contiguously in every layout
        self.register_buffer("map_index", _indices(maps), persistent=False)
        self.register_buffer("flat_index", _indices(flat), persistent=False)
        layers: list[nn.Module] = []
        in_channels = self.n_maps
        for out_channels in channels:
            layers += [nn.Conv2d(in_channels, out_channels, 3, padding=1), activation_fn()]
            in_channels = out_channels
        self.conv = nn.Sequential(*layers, nn.Flatten())
        #: features per observation: the flattened feature maps and the personal values
        self.out_dim = in_channels * WINDOW_CELLS + len(self.flat_index)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        maps = obs[:, self.map_index].reshape(-1, self.n_maps, WINDOW_SIZE, WINDOW_SIZE)
        return th.cat([self.conv(maps), obs[:, self.flat_index]], dim=-1)


def _indices(slices: list[slice]) -> th.Tensor:
    return th.cat([th.arange(s.start, s.stop) for s in slices]) if slices else th.zeros(0, dtype=th.long)
