"""Memory and build time of maps, distance fields and big teams, beside the targets and the old figures.

Each case runs in a fresh Python process (so its RSS is its own) and prints:

- ``map s``: the per-map tables (connected components, allowed moves, ray runs, move bound),
  built from a fresh :class:`~sb3_mapf.envs.maps.GridMap`;
- ``env s``: ``mapf_v0.parallel_env(n_agents=K, ...)`` on that map (the constructor places a team
  once to fail early, so it computes K distance fields);
- ``reset s``: the first ``reset(seed=1)`` (K new targets, so K new fields);
- ``RSS MB`` after the last reset and ``peak MB`` (``VmHWM``) of the process.

Cases: ``random-32-32-10`` (922 free cells) and ``Berlin_1_256`` (256x256, 47 540 free cells) with
256 agents, ``Berlin_1_256`` with 1 024 agents, a generated 1024x1024 random map (20 % obstacles)
with 256 agents, and a generated 100x100 map with 8 agents over 160 resets (where the unbounded
cache grew). The old figures are the ones measured before the fields became compact and the
cache bounded in bytes (kept in ``OLD`` below, with the targets).

Usage: ``python benchmarks/memory.py [--quick] [--maps-dir DIR]`` (``--quick``: tiny maps, a few
seconds, for the smoke test).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: Where the MovingAI files are looked for: the package's copy, then the shared checkout beside the repo.
MAP_DIRS = (ROOT / "sb3_mapf" / "envs" / "maps" / "movingai", ROOT.parent / "shared" / "movingai")

#: (case, map, agents, resets, target, figure measured before the change).
CASES: dict[str, tuple[str, int, int, str, str]] = {
    "32x32": ("random-32-32-10", 256, 1, "-", "-"),
    "berlin-256": ("Berlin_1_256", 256, 1, "-", "19.5 s build+reset, 5.6 GB"),
    "berlin-1024": ("Berlin_1_256", 1024, 1, "env+reset <= 5 s, RSS <= 500 MB", "58 s, 19 GB"),
    "random-1024": ("random:1024", 256, 1, "map <= 2 s", "1000x1000: 12 s, 2.1 GB, +150 MB/target"),
    "resets-100": ("random:100", 8, 160, "bounded", "186 MB -> 1.6 GB over 160 resets"),
}
QUICK: dict[str, tuple[str, int, int, str, str]] = {
    "quick-32": ("random:32", 16, 3, "-", "-"),
    "quick-64": ("random:64", 32, 2, "-", "-"),
}


def _rss_mb() -> tuple[float, float]:
    """(current, peak) resident set size of this process in MB (Linux ``/proc``)."""
    fields = {}
    with open("/proc/self/status") as fh:
        for line in fh:
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                fields[key] = int(value.split()[0]) / 1024.0
    return fields.get("VmRSS", float("nan")), fields.get("VmHWM", float("nan"))


def _find_map(name: str, maps_dir: str | None) -> Path:
    dirs = (Path(maps_dir),) if maps_dir else MAP_DIRS
    for d in dirs:
        if (d / f"{name}.map").is_file():
            return d / f"{name}.map"
    raise SystemExit(f"map {name}.map not found in {[str(d) for d in dirs]}; pass --maps-dir")


def run_case(map_spec: str, n_agents: int, resets: int, maps_dir: str | None) -> dict:
    """Build the map, an env of ``n_agents`` and reset it ``resets`` times; return the figures."""
    from sb3_mapf.envs import mapf_v0
    from sb3_mapf.envs.maps import GridMap, load_map, random_map
    from sb3_mapf.envs.world import map_tables

    gen_s = 0.0
    if map_spec.startswith("random:"):
        side = int(map_spec.split(":")[1])
        t = time.perf_counter()
        gm = random_map(side, side, 0.2, seed=0, name=f"random-{side}")
        gen_s = time.perf_counter() - t
    else:
        gm = load_map(_find_map(map_spec, maps_dir))
    gm = GridMap(gm.blocked, name=gm.name)  # fresh: nothing cached on it yet
    rss0, _ = _rss_mb()
    t = time.perf_counter()
    gm.components()
    map_tables(gm)
    map_s = time.perf_counter() - t
    t = time.perf_counter()
    env = mapf_v0.parallel_env(n_agents=n_agents, map_name=gm, max_steps=10)
    env_s = time.perf_counter() - t
    t = time.perf_counter()
    env.reset(seed=1)  # not the constructor's placement (seed 0): new targets, new fields
    reset_s = time.perf_counter() - t
    rss_first, _ = _rss_mb()
    for seed in range(2, resets + 1):
        env.reset(seed=seed)
    rss, peak = _rss_mb()
    return {
        "free": int((~gm.blocked).sum()),
        "gen_s": gen_s,
        "map_s": map_s,
        "env_s": env_s,
        "reset_s": reset_s,
        "rss_start": rss0,
        "rss_first": rss_first,
        "rss": rss,
        "peak": peak,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny maps only (smoke run)")
    parser.add_argument("--maps-dir", default=None, help="directory of the MovingAI .map files")
    parser.add_argument("--cases", nargs="*", default=None, help="subset of the case names")
    parser.add_argument("--case", default=None, help=argparse.SUPPRESS)  # one case, in a child process
    args = parser.parse_args()
    table = QUICK if args.quick else CASES
    if args.case is not None:
        spec, n, resets, _, _ = {**CASES, **QUICK}[args.case]
        print(json.dumps(run_case(spec, n, resets, args.maps_dir)))
        return
    names = args.cases if args.cases else list(table)
    print(
        f"{'case':12} {'map':16} {'free':>7} {'K':>5} {'resets':>6} {'map s':>6} {'env s':>6} "
        f"{'reset s':>7} {'RSS MB':>7} {'peak MB':>7}  target | before"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    for name in names:
        spec, n, resets, target, old = {**CASES, **QUICK}[name]
        cmd = [sys.executable, __file__, "--case", name]
        if args.maps_dir:
            cmd += ["--maps-dir", args.maps_dir]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
        if proc.returncode != 0:
            print(f"{name:12} FAILED (exit {proc.returncode}): {proc.stderr.strip().splitlines()[-1:]}")
            continue
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        rss = f"{r['rss']:7.0f}" if resets == 1 else f"{r['rss_first']:.0f}->{r['rss']:.0f}"
        print(
            f"{name:12} {spec:16} {r['free']:7d} {n:5d} {resets:6d} {r['map_s']:6.2f} {r['env_s']:6.2f} "
            f"{r['reset_s']:7.2f} {rss:>7} {r['peak']:7.0f}  {target} | {old}"
        )
    print(f"numpy {np.__version__}, one process per case, OMP_NUM_THREADS=1")


if __name__ == "__main__":
    main()
