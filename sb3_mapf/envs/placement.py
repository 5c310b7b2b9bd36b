"""Random episodes of the env: start and target cells drawn on a map, and the team it can place.

:func:`place_random` draws distinct starts and distinct targets (start != own target), each start
reachable from its target within the episode's path-length range; a team the map can hold
(:func:`check_capacity`) is placed on every seed.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from sb3_mapf.envs.expert import distance_field, target_field
from sb3_mapf.envs.maps import GridMap

__all__ = ["check_capacity", "place_random"]

# Random targets tried per agent before random placement falls back to the exact matching.
_PLACEMENT_TRIES = 200


def check_capacity(grid_map: GridMap, n_agents: int) -> None:
    """Refuse a team larger than the map can place (distinct starts and targets in regions of >= 2 cells)."""
    labels = grid_map.components()
    sizes = np.bincount(labels[labels >= 0])
    capacity = int(sizes[sizes >= 2].sum())
    if n_agents > capacity:
        raise ValueError(
            f"map {grid_map.name!r} can place at most {capacity} agents (distinct start and target cells "
            f"in connected regions), got n_agents={n_agents}"
        )


def place_random(
    grid_map: GridMap, n_agents: int, rng_range: tuple[float, float] | None, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Random start and target cells: distinct starts, distinct targets, start != own target,
    each start reachable from its target at path length in ``rng_range`` (``None``: any).

    Agent by agent, a random free target and a random start in range. When that greedy draw gets
    stuck (the team fills the map, or the range is tight), the partial draw is completed by an
    exact bipartite matching of targets to starts (augmenting paths over the targets in random
    order), which finds a placement whenever one exists; so a team the constructor could place
    is placed on every seed.

    :raises ValueError: if no placement exists
    """
    lo, hi = rng_range if rng_range is not None else (0.0, math.inf)
    lo = max(lo, 1.0)
    unbounded = lo <= 1.0 and hi == math.inf  # every reachable cell but the target is >= 1 cell away
    w = grid_map.width
    free = ~grid_map.blocked
    start_used = np.zeros_like(free)
    # The candidates are drawn by index into their row-major list (what np.nonzero of a mask
    # lists), kept as sorted flat indices and shrunk as cells are taken: the same draws as masking
    # the whole grid per agent, without two passes over the grid per agent.
    target_pool = np.flatnonzero(free.ravel())
    start_pools = _ComponentPools(grid_map, target_pool) if unbounded else None
    starts: list[tuple[int, int]] = []
    targets: list[tuple[int, int]] = []
    for _ in range(n_agents):
        for _ in range(_PLACEMENT_TRIES):
            k = int(rng.integers(len(target_pool)))
            flat = int(target_pool[k])
            target = (flat % w, flat // w)
            if start_pools is not None:
                # any length: the cells of the target's component but the target itself (the same
                # cells the distance test admits, so the draw is the same, without a field per agent)
                start = start_pools.draw(flat, rng)
            else:
                dist = target_field(grid_map, target).distance
                # isfinite: with hi = inf, "dist <= hi" alone would admit unreachable cells
                sr, sc = np.nonzero(free & ~start_used & (dist >= lo) & (dist <= hi) & np.isfinite(dist))
                start = None
                if len(sr):
                    j = int(rng.integers(len(sr)))
                    start = int(sr[j]) * w + int(sc[j])
                    start_used[sr[j], sc[j]] = True
            if start is not None:
                starts.append((start % w, start // w))
                targets.append(target)
                target_pool = np.delete(target_pool, k)
                break
        else:
            return _complete_by_matching(grid_map, n_agents, lo, hi, rng, starts, targets)
    return np.array(starts, dtype=np.int64), np.array(targets, dtype=np.int64)


class _ComponentPools:
    """The cells not yet a start of each connected component, as sorted flat indices (row-major).

    :param grid_map: the map
    :param free_flat: the flat indices of its free cells, sorted
    """

    def __init__(self, grid_map: GridMap, free_flat: np.ndarray) -> None:
        labels = grid_map.components().ravel()[free_flat]
        order = np.argsort(labels, kind="stable")  # stable: row-major order within a component
        self._labels = labels
        self._sorted_labels = labels[order]
        self._sorted_cells = free_flat[order]
        self._free_flat = free_flat
        self._pools: dict[int, np.ndarray] = {}

    def draw(self, target: int, rng: np.random.Generator) -> int | None:
        """Draw and take a start in the component of the flat cell ``target``, other than ``target``,
        uniformly by one ``rng.integers`` over the candidates in row-major order; ``None`` (no draw)
        when there is none."""
        label = int(self._labels[np.searchsorted(self._free_flat, target)])
        pool = self._pools.get(label)
        if pool is None:
            lo, hi = np.searchsorted(self._sorted_labels, (label, label + 1))
            pool = self._pools[label] = self._sorted_cells[lo:hi].copy()
        skip = int(np.searchsorted(pool, target))
        has_target = skip < len(pool) and int(pool[skip]) == target
        n = len(pool) - int(has_target)
        if n == 0:
            return None
        j = int(rng.integers(n))
        if has_target and j >= skip:
            j += 1
        self._pools[label] = np.delete(pool, j)
        return int(pool[j])


def _complete_by_matching(
    grid_map: GridMap,
    n_agents: int,
    lo: float,
    hi: float,
    rng: np.random.Generator,
    starts: list[tuple[int, int]],
    targets: list[tuple[int, int]],
) -> tuple[np.ndarray, np.ndarray]:
    """Grow the partial placement to ``n_agents`` by augmenting paths (Kuhn's algorithm).

    Targets and starts are the two sides of a bipartite graph (an edge when the path length is
    in ``[lo, hi]``); a placement is a matching. Trying every unmatched target once, each with a
    breadth-first search for an augmenting path, ends with a maximum matching (Berge), whatever
    matching it starts from; so if this fails, no placement exists.
    """
    w = grid_map.width
    t2s = {t[1] * w + t[0]: s[1] * w + s[0] for s, t in zip(starts, targets, strict=True)}
    s2t = {s: t for t, s in t2s.items()}
    free_flat = np.flatnonzero(~grid_map.blocked.ravel())
    adjacency: dict[int, np.ndarray] = {}

    def neighbours(t: int) -> np.ndarray:
        if t not in adjacency:
            # plain Dijkstra: the fallback may look at many targets; keep them out of the field cache
            dist = distance_field(grid_map, (t % w, t // w)).ravel()
            d = dist[free_flat]
            ok = free_flat[(d >= lo) & (d <= hi) & np.isfinite(d)]
            adjacency[t] = rng.permutation(ok)
        return adjacency[t]

    for t in rng.permutation(free_flat).tolist():
        if len(t2s) == n_agents:
            break
        if t in t2s:
            continue
        reached_from: dict[int, int] = {}  # start -> the target whose edge reached it
        seen_targets = {t}
        queue = deque([t])
        found = -1
        while queue and found < 0:
            u = queue.popleft()
            for s in neighbours(u).tolist():
                if s in reached_from:
                    continue
                reached_from[s] = u
                if s not in s2t:
                    found = s
                    break
                v = s2t[s]
                if v not in seen_targets:
                    seen_targets.add(v)
                    queue.append(v)
        s = found
        while s >= 0:  # flip the path: each target on it takes the start it reached
            u = reached_from[s]
            previous = t2s.get(u, -1)
            t2s[u] = s
            s2t[s] = u
            s = previous  # -1 once u is t, the target that was unmatched
    if len(t2s) < n_agents:
        raise ValueError(
            f"cannot place {n_agents} agents on map {grid_map.name!r} with start-target path length in "
            f"[{lo}, {hi}]: at most {len(t2s)} agents fit with distinct starts and distinct targets; "
            "widen start_target_range or use fewer agents"
        )
    out_t = np.array([(t % w, t // w) for t in t2s], dtype=np.int64)
    out_s = np.array([(s % w, s // w) for s in t2s.values()], dtype=np.int64)
    return out_s, out_t
