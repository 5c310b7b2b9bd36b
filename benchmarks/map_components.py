"""Big maps: parsing the ``.map`` text and labelling connected components, against the former BFS.

Run: ``python benchmarks/map_components.py [--sizes 1000 5000] [--peer-max 1000]``. Prints, for a
random map (20 % obstacles) of each size, the seconds to parse its MovingAI text and to label its
components (compiled), next to the pure-Python breadth-first search the labelling replaced (run
only up to ``--peer-max``: it took 102 s at 5000x5000).
"""

from __future__ import annotations

import argparse
import time
from collections import deque

import numpy as np

from sb3_mapf.envs.maps import GridMap, parse_map


def python_components(blocked: np.ndarray) -> np.ndarray:
    """The pure-Python BFS that ``GridMap.components`` used before (the peer)."""
    h, w = blocked.shape
    labels = np.full(blocked.shape, -1, dtype=np.int32)
    current = 0
    for row, col in zip(*np.nonzero(~blocked), strict=True):
        if labels[row, col] >= 0:
            continue
        labels[row, col] = current
        queue = deque([(row, col)])
        while queue:
            r, c = queue.popleft()
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and not blocked[rr, cc] and labels[rr, cc] < 0:
                    labels[rr, cc] = current
                    queue.append((rr, cc))
        current += 1
    return labels


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 1000, 5000])
    parser.add_argument("--peer-max", type=int, default=1000, help="largest size the Python peer runs on")
    args = parser.parse_args()
    GridMap(np.zeros((2, 2), dtype=bool)).components()  # compile (or load the numba cache) first
    print(f"{'size':>11} {'parse s':>8} {'compiled s':>11} {'python s':>9} {'ratio':>7}")
    for size in args.sizes:
        blocked = np.random.default_rng(0).random((size, size)) < 0.2
        text = GridMap(blocked).to_movingai()
        t0 = time.perf_counter()
        grid_map = parse_map(text)
        parse = time.perf_counter() - t0
        t0 = time.perf_counter()
        labels = grid_map.components()
        fast = time.perf_counter() - t0
        if size <= args.peer_max:
            t0 = time.perf_counter()
            reference = python_components(blocked)
            slow = time.perf_counter() - t0
            assert np.array_equal(labels, reference)
            print(f"{size:>5}x{size:<5} {parse:>8.3f} {fast:>11.3f} {slow:>9.2f} {slow / fast:>6.0f}x")
        else:
            print(f"{size:>5}x{size:<5} {parse:>8.3f} {fast:>11.3f} {'-':>9} {'-':>7}")


if __name__ == "__main__":
    main()
