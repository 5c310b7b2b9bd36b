"""Digests of the expert's outputs, recorded once from the reference implementation.

``tests/data/expert_reference.json`` holds, for each built-in map and ``random-32-32-10``:

- the SHA-256 of the expert action table (``(H, W)`` int8) and of the 16-cell path table
  (``(H * W, 16)`` int32) of **every** free target, in row-major order of the targets;
- for seeded rollouts (both guides, 1 / 4 / 8 agents, actions half expert, half random): the
  SHA-256 of the stream of observations (float32 bytes), rewards (float64), guide actions
  (int64) and per-step ``info`` flags, plus the ``shortest_path_length`` values.

The file was written by the implementation that stored full float64 neighbour tables and path
tables per field (``python tests/expert_reference.py --write``); the tests recompute the same
digests with the current code and require equality, so any change in behaviour shows.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np

from sb3_mapf.envs import BUILTIN_MAPS, get_map, mapf_v0
from sb3_mapf.envs.expert import build_target_field
from sb3_mapf.envs.maps import GridMap

DATA = Path(__file__).resolve().parent / "data"
REFERENCE = DATA / "expert_reference.json"
MAPS: tuple[str, ...] = (*BUILTIN_MAPS, "random-32-32-10")
GUIDES = ("astar", "yield")
AGENTS = (1, 4, 8)
SEEDS = (0, 1, 2)
STEPS = 120


def reference_map(name: str) -> GridMap:
    """A built-in or shipped MovingAI map (the reference was recorded on the same files)."""
    return get_map(name)


def exhaustive_digests(grid_map: GridMap) -> dict[str, str]:
    """SHA-256 of the action and path tables of every free target (built uncached)."""
    actions = hashlib.sha256()
    paths = hashlib.sha256()
    for col, row in grid_map.free_cells.tolist():
        field = build_target_field(grid_map, (col, row))
        actions.update(np.ascontiguousarray(field.action, dtype=np.int8).tobytes())
        paths.update(np.ascontiguousarray(field.path, dtype=np.int32).tobytes())
    return {"actions": actions.hexdigest(), "paths": paths.hexdigest()}


def rollout_digests(grid_map: GridMap, guide: str, n_agents: int, seed: int) -> dict:
    """Digests of one seeded episode (``STEPS`` steps at most, actions half guide, half random)."""
    env = mapf_v0.parallel_env(n_agents=n_agents, map_name=grid_map, max_steps=STEPS, guide=guide)
    rng = np.random.default_rng(seed + 1000)
    obs, infos = env.reset(seed=seed)
    h_obs, h_rew, h_exp, h_info = (hashlib.sha256() for _ in range(4))
    shortest = [infos[a]["shortest_path_length"] for a in env.possible_agents]

    def record(obs: dict, infos: dict) -> None:
        h_obs.update(np.stack([obs[a] for a in env.possible_agents]).astype(np.float32).tobytes())
        h_exp.update(np.asarray(env._expert, dtype=np.int64).tobytes())
        flags = [
            (infos[a]["on_target"], infos[a]["collisions_agents"], infos[a]["collisions_walls"])
            for a in env.possible_agents
        ]
        h_info.update(repr(flags).encode())

    record(obs, infos)
    steps = 0
    while env.agents:
        expert = env._expert
        acts = {
            a: int(expert[i]) if rng.random() < 0.5 else int(rng.integers(9))
            for i, a in enumerate(env.possible_agents)
        }
        obs, rew, _, _, infos = env.step(acts)
        h_rew.update(np.array([rew[a] for a in env.possible_agents], dtype=np.float64).tobytes())
        record(obs, infos)
        steps += 1
    return {
        "steps": steps,
        "obs": h_obs.hexdigest(),
        "rewards": h_rew.hexdigest(),
        "guide_actions": h_exp.hexdigest(),
        "infos": h_info.hexdigest(),
        "shortest_path_length": shortest,
    }


def rollout_key(name: str, guide: str, n_agents: int, seed: int) -> str:
    return f"{name}/{guide}/{n_agents}/{seed}"


def compute_all() -> dict:
    out: dict = {"exhaustive": {}, "rollouts": {}}
    for name in MAPS:
        gm = reference_map(name)
        out["exhaustive"][name] = exhaustive_digests(gm)
        for guide in GUIDES:
            for n in AGENTS:
                for seed in SEEDS:
                    out["rollouts"][rollout_key(name, guide, n, seed)] = rollout_digests(gm, guide, n, seed)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"overwrite {REFERENCE}")
    args = parser.parse_args()
    result = compute_all()
    if args.write:
        REFERENCE.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
        print(f"wrote {REFERENCE}")
    else:
        want = json.loads(REFERENCE.read_text())
        bad = [k for k in want["rollouts"] if want["rollouts"][k] != result["rollouts"][k]]
        bad += [k for k in want["exhaustive"] if want["exhaustive"][k] != result["exhaustive"][k]]
        print("identical" if not bad else f"differ: {bad}")


if __name__ == "__main__":
    main()
