"""Which agents the critic of each agent sees: its k nearest within a radius (:func:`nearest_agents`).

Used by :class:`~sb3_mapf.maddpg.policies.KNearestCritic`. The selection is an index computation with no
gradient: the distances of every ordered pair are O(N²) arithmetic per row, but they are evaluated for a
chunk of ego agents at a time, so the memory in flight is bounded by ``max_pairs`` plus the ``(B, N, k)``
result, not ``B * N * N``.
"""

from __future__ import annotations

import torch as th

__all__ = ["nearest_agents"]

#: Distances held in memory at once (ego-chunk x candidates x batch rows): about 4 MB of float32.
DEFAULT_MAX_PAIRS = 1 << 20


@th.no_grad()
def nearest_agents(
    positions: th.Tensor,
    k: int,
    radius: float | None = None,
    max_pairs: int = DEFAULT_MAX_PAIRS,
) -> tuple[th.Tensor, th.Tensor]:
    """The ``k`` nearest other agents of every agent of every row, nearest first.

    Order: by Euclidean distance between positions; equal distances keep the ego-relative index order
    ``(j - i) mod N`` (the order the full central critic uses), so the result is deterministic. Slots beyond
    the ``N - 1`` other agents, or holding an agent farther than ``radius``, are "nobody": index 0 and
    ``present`` False.

    :param positions: ``(B, N, P)`` positions (any P >= 1, e.g. the normalised ``(x, y)`` of mapf_v0)
    :param k: neighbours per agent (>= 1; more than ``N - 1`` pads)
    :param radius: keep only neighbours at distance ``<= radius`` (the units of ``positions``);
        ``None``: no limit
    :param max_pairs: at most this many (row, ego, candidate) distances are held at once
    :return: ``index (B, N, k)`` int64 agent indices and ``present (B, N, k)`` bool
    """
    batch, n_agents, _ = positions.shape
    device = positions.device
    index = th.zeros(batch, n_agents, k, dtype=th.long, device=device)
    present = th.zeros(batch, n_agents, k, dtype=th.bool, device=device)
    n_found = min(k, n_agents - 1)
    if n_found == 0:
        return index, present
    # candidates[i, m - 1] = (i + m) mod N, m = 1 .. N - 1: every other agent, in ego-relative order
    ego = th.arange(n_agents, device=device)
    candidates = (ego[:, None] + th.arange(1, n_agents, device=device)[None, :]) % n_agents
    chunk = max(1, max_pairs // max(1, batch * (n_agents - 1)))
    for start in range(0, n_agents, chunk):
        stop = min(n_agents, start + chunk)
        cand = candidates[start:stop]  # (C, N - 1)
        offsets = positions[:, cand] - positions[:, start:stop, None]  # (B, C, N - 1, P)
        dist2 = offsets.square().sum(-1)  # (B, C, N - 1)
        # a stable sort, not topk: ties must resolve the same way every call (topk's order is unspecified)
        order = th.sort(dist2, dim=-1, stable=True).indices[..., :n_found]
        index[:, start:stop, :n_found] = cand.expand(batch, -1, -1).gather(-1, order)
        if radius is None:
            present[:, start:stop, :n_found] = True
        else:
            present[:, start:stop, :n_found] = dist2.gather(-1, order) <= radius * radius
    return index.masked_fill_(~present, 0), present
