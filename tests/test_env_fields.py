"""Compact distance fields: identical expert behaviour, a cache bounded in bytes, big maps refused early."""

from __future__ import annotations

import json
import math
import pickle
import re
import subprocess
import sys
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.envs import expert, field_kernels, get_map, mapf_v0, memory_budget, placement, world
from sb3_mapf.envs.expert import FieldCache, build_target_field, count_dtype, field_nbytes
from sb3_mapf.envs.guides.astar import expert_actions
from sb3_mapf.envs.maps import GridMap, random_map
from sb3_mapf.envs.memory_budget import MapTooLargeError

sys.path.insert(0, str(Path(__file__).resolve().parent))
import expert_reference as ref  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def reference() -> dict:
    return json.loads(ref.REFERENCE.read_text())


@pytest.mark.parametrize("name", ref.MAPS)
def test_action_and_path_tables_of_every_target_are_unchanged(name, reference):
    assert ref.exhaustive_digests(ref.reference_map(name)) == reference["exhaustive"][name]


@pytest.mark.parametrize("name", ref.MAPS)
def test_seeded_rollouts_are_bit_identical(name, reference):
    """Observations, rewards, guide actions and info flags are bit-identical to the recorded run.

    ``shortest_path_length`` is now ``straight + diagonal * sqrt 2`` computed once, where the old
    search summed the moves in path order: equal to the last bits or 1 ulp apart.
    """
    gm = ref.reference_map(name)
    for guide in ref.GUIDES:
        for n in ref.AGENTS:
            for seed in ref.SEEDS:
                want = reference["rollouts"][ref.rollout_key(name, guide, n, seed)]
                got = ref.rollout_digests(gm, guide, n, seed)
                for key in ("steps", "obs", "rewards", "guide_actions", "infos"):
                    assert got[key] == want[key], (guide, n, seed, key)
                spl = got["shortest_path_length"]
                np.testing.assert_allclose(spl, want["shortest_path_length"], rtol=1e-15, atol=0)


def test_field_takes_four_bytes_per_free_cell():
    gm = get_map("env5")
    field = build_target_field(gm, tuple(gm.free_cells[0]))
    free = int((~gm.blocked).sum())
    assert field.moves.shape == (free, 2) and field.moves.dtype == np.uint16
    assert field.nbytes == 4 * free == field_nbytes(gm)


def test_distance_is_the_move_counts_length():
    # 3x3 free map, target at the bottom-left corner: the top-right cell is 2 diagonals away,
    # the top-middle one 1 straight + 1 diagonal.
    gm = GridMap(np.zeros((3, 3), bool))
    field = build_target_field(gm, (0, 0))
    index = expert.cell_index(gm)
    assert tuple(field.moves[index[2, 2]]) == (0 + 1, 2 * 16 + 6)  # SW
    assert tuple(field.moves[index[2, 1]]) == (1 + 1, 1 * 16 + 6)  # SW (ties: lowest action: SW < S)
    assert field.distance[2, 2] == 2 * math.sqrt(2)
    assert field.distance[2, 1] == 1 + math.sqrt(2)
    assert field.action[2, 2] == 6  # SW


def test_long_paths_switch_to_uint32_counts():
    """A serpentine whose path exceeds 65 534 moves needs 32-bit counts; its far end is exact."""
    h, w = 363, 363
    blocked = np.zeros((h, w), bool)
    for r in range(1, h, 2):  # walls on odd rows, a gap alternately at the right and left end
        blocked[r, :] = True
        blocked[r, w - 1 if (r // 2) % 2 == 0 else 0] = False
    gm = GridMap(blocked, name="serpentine")
    assert count_dtype(gm) == np.uint32
    dist = build_target_field(gm, (0, 0)).distance
    # Each corridor is w - 1 straight moves, each gap 2 straight moves (no diagonal can cut a gap corner).
    corridors = (h + 1) // 2
    want = corridors * (w - 1) + (corridors - 1) * 2
    assert want > 65534 and dist[np.isfinite(dist)].max() == want


def _two_pass_moves(grid_map: GridMap, moves: np.ndarray) -> np.ndarray:
    """The field's counts with the expert moves recomputed by the separate pass over the finished
    field (``store_moves``, the argmin of ``expert_move`` per cell), the way fields were built before
    the search decided them itself."""
    ref = moves.copy()
    ref[:, 1] = ref[:, 1] >> 4 << 4
    field_kernels.store_moves(ref, expert.cell_index(grid_map), expert.move_mask(grid_map))
    return ref


# Every target of the small maps; a fixed sample of the big ones (every one would take minutes).
FUSED_CASES = [(name, None) for name in ref.MAPS] + [("random-64-64-10", None), ("Berlin_1_256", 200)]


@pytest.mark.parametrize(("name", "sample"), FUSED_CASES)
def test_moves_decided_during_the_search_equal_the_two_pass_argmin(name, sample):
    gm = get_map(name)
    cells = gm.free_cells
    if sample is not None:
        cells = cells[np.random.default_rng(0).choice(len(cells), sample, replace=False)]
    for col, row in cells.tolist():
        moves = build_target_field(gm, (col, row)).moves
        np.testing.assert_array_equal(moves, _two_pass_moves(gm, moves), err_msg=f"{name} {(col, row)}")


@settings(max_examples=40, deadline=None)
@given(
    size=st.tuples(st.integers(1, 12), st.integers(1, 12)),
    density=st.floats(0.0, 0.6),
    seed=st.integers(0, 2**16),
)
def test_moves_decided_during_the_search_equal_the_two_pass_argmin_on_random_maps(size, density, seed):
    gm = random_map(size[0], size[1], density, seed=seed)
    for col, row in gm.free_cells.tolist():
        moves = build_target_field(gm, (col, row)).moves
        np.testing.assert_array_equal(moves, _two_pass_moves(gm, moves))


def _place_by_masks(grid_map: GridMap, n_agents: int, rng: np.random.Generator):
    """Random placement with no range as it was written first: masks of the whole grid and
    ``np.nonzero`` per agent (the reference for the candidate lists of ``place_random``)."""
    labels = grid_map.components()
    free = ~grid_map.blocked
    start_used, target_used = np.zeros_like(free), np.zeros_like(free)
    starts, targets = [], []
    for _ in range(n_agents):
        for _ in range(placement._PLACEMENT_TRIES):
            tr, tc = np.nonzero(free & ~target_used)
            k = int(rng.integers(len(tr)))
            target = (int(tc[k]), int(tr[k]))
            ok = free & ~start_used & (labels == labels[target[1], target[0]])
            ok[target[1], target[0]] = False
            sr, sc = np.nonzero(ok)
            if len(sr):
                j = int(rng.integers(len(sr)))
                starts.append((int(sc[j]), int(sr[j])))
                targets.append(target)
                start_used[sr[j], sc[j]] = True
                target_used[target[1], target[0]] = True
                break
        else:
            return placement._complete_by_matching(grid_map, n_agents, 1.0, math.inf, rng, starts, targets)
    return np.array(starts, dtype=np.int64), np.array(targets, dtype=np.int64)


@settings(max_examples=60, deadline=None)
@given(
    size=st.tuples(st.integers(1, 10), st.integers(1, 10)),
    density=st.floats(0.0, 0.6),
    map_seed=st.integers(0, 2**16),
    seed=st.integers(0, 2**16),
    fill=st.floats(0.0, 0.6),
)
def test_placement_draws_equal_the_whole_grid_masks(size, density, map_seed, seed, fill):
    """The placement's shrinking candidate lists draw the same cells, and leave the generator in the
    same state, as masking the grid per agent (so existing seeds keep their episodes)."""
    gm = random_map(size[0], size[1], density, seed=map_seed)
    n = max(1, int(fill * len(gm.free_cells)))
    rng_new, rng_old = np.random.default_rng(seed), np.random.default_rng(seed)
    try:
        want = _place_by_masks(gm, n, rng_old)
    except ValueError as err:
        with pytest.raises(ValueError, match=re.escape(str(err))):
            placement.place_random(gm, n, None, rng_new)
        return
    got = placement.place_random(gm, n, None, rng_new)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert rng_new.integers(2**62) == rng_old.integers(2**62)


def _model_of(cache_ops, max_bytes, sizes):
    """Reference LRU: key -> bytes, evicting least recent until the new entry fits."""
    store: OrderedDict = OrderedDict()
    for key in cache_ops:
        if key in store:
            store.move_to_end(key)
            continue
        if sizes[key[0]] > max_bytes:
            continue
        while store and sum(store.values()) + sizes[key[0]] > max_bytes:
            store.popitem(last=False)
        store[key] = sizes[key[0]]
    return store


MAPS_FOR_CACHE = [random_map(6, 5, 0.2, seed=1), random_map(9, 7, 0.2, seed=2), random_map(4, 4, 0.0, seed=3)]


@settings(max_examples=60, deadline=None)
@given(
    ops=st.lists(st.tuples(st.integers(0, 2), st.integers(0, 10**6)), min_size=1, max_size=40),
    max_bytes=st.integers(0, 600),
)
def test_cache_respects_its_byte_bound_and_lru_order(ops, max_bytes):
    cache = FieldCache(max_bytes=max_bytes)
    sizes = {m: field_nbytes(gm) for m, gm in enumerate(MAPS_FOR_CACHE)}
    keys = []
    for m, t in ops:
        gm = MAPS_FOR_CACHE[m]
        cell = gm.free_cells[t % len(gm.free_cells)]
        target = (int(cell[0]), int(cell[1]))
        field = cache.get(gm, target)
        keys.append((m, target))
        assert cache.nbytes <= max_bytes
        assert cache.nbytes == sum(f.nbytes for f in cache._store.values())
        np.testing.assert_array_equal(field.moves, build_target_field(gm, target).moves)
    want = _model_of(keys, max_bytes, sizes)
    assert cache.keys() == [(MAPS_FOR_CACHE[m].key, *t) for m, t in want]


def test_max_bytes_from_environment(monkeypatch):
    monkeypatch.setenv(expert.CACHE_ENV_VAR, "1.5")
    assert FieldCache().max_bytes == int(1.5 * 2**20)
    monkeypatch.setenv(expert.CACHE_ENV_VAR, "lots")
    with pytest.raises(ValueError, match="SB3_MAPF_FIELD_CACHE_MB.*'lots'"):
        FieldCache()
    with pytest.raises(ValueError, match="max_bytes must be an integer >= 0, got -1"):
        FieldCache(max_bytes=-1)


def test_fields_in_use_survive_eviction(monkeypatch):
    """Flooding the cache leaves a live world's fields and a held field intact."""
    monkeypatch.setattr(expert.FIELD_CACHE, "_max_bytes", expert.FIELD_CACHE.max_bytes)
    env = mapf_v0.parallel_env(n_agents=4, map_name="env5", guide="yield")
    env.reset(seed=3)
    held = expert.target_field(env.grid_map, tuple(env.world.target_cells[0]))
    held_moves = held.moves.copy()
    before_fields = env.world.field_moves.copy()
    before = (expert_actions(env.world), env.world.path_to_go())
    expert.FIELD_CACHE.max_bytes = 0  # only the live world's reservation (4 fields of env5) is left
    other = get_map("env3")
    for cell in other.free_cells[:50]:
        expert.target_field(other, tuple(cell))
    assert expert.FIELD_CACHE.nbytes <= 4 * field_nbytes(env.grid_map)
    cached = set(expert.FIELD_CACHE.keys())
    assert not any((env.grid_map.key, *map(int, t)) in cached for t in env.world.target_cells)
    np.testing.assert_array_equal(env.world.field_moves, before_fields)
    np.testing.assert_array_equal(expert_actions(env.world), before[0])
    np.testing.assert_array_equal(env.world.path_to_go(), before[1])
    np.testing.assert_array_equal(held.moves, held_moves)
    env.step({a: 0 for a in env.agents})  # still runs


def test_a_team_larger_than_the_bound_computes_each_field_once(monkeypatch):
    gm = random_map(20, 20, 0.1, seed=5, name="team")
    cache = FieldCache(max_bytes=3 * field_nbytes(gm))
    monkeypatch.setattr(expert, "FIELD_CACHE", cache)
    monkeypatch.setattr(world, "FIELD_CACHE", cache)
    env = mapf_v0.parallel_env(n_agents=12, map_name=gm)
    env.reset(seed=1)
    built = cache.misses
    assert cache.nbytes <= cache.max_bytes  # the world took its copies; the cache is back under its bound
    # placing a team with no range needs no field (the constructor's check builds none), so the
    # fields built are the reset team's, each once
    second = env.world.target_cells
    assert built == len({tuple(t) for t in second.tolist()}) == 12


def test_world_pickles_without_its_fields():
    env = mapf_v0.parallel_env(n_agents=3, map_name="env4")
    env.reset(seed=7)
    env.step({a: 1 for a in env.agents})
    blob = pickle.dumps(env)
    assert len(blob) < 20_000
    copy = pickle.loads(blob)
    acts = {a: 3 for a in env.agents}
    o1 = env.step(acts)[0]
    o2 = copy.step(acts)[0]
    for a in o1:
        np.testing.assert_array_equal(o1[a], o2[a])


def test_too_big_map_is_refused_before_any_allocation(monkeypatch):
    monkeypatch.setattr(memory_budget, "available_bytes", lambda: 50 * 2**20)
    gm = GridMap(np.zeros((2000, 1500), bool), name="huge")
    with pytest.raises(MapTooLargeError) as info:
        world.World(gm, 4, 0.5, 0.3, 0.3)
    msg = str(info.value)
    assert "'huge'" in msg and "1500x2000" in msg and "50 MiB are available" in msg
    assert "needs about" in msg
    # nothing was built for the map
    assert gm.key not in world._TABLES
    assert "allowed_moves" not in gm._cache and "move_mask" not in gm._cache


def test_estimate_covers_the_tables():
    gm = random_map(64, 48, 0.2, seed=0)
    tables = world.MapTables(gm)
    per_cell = (tables.nbytes + gm.components().nbytes) / (gm.height * gm.width)
    assert per_cell <= memory_budget.TABLE_BYTES_PER_CELL


def test_ray_runs_match_a_walk_along_the_allowed_moves():
    gm = random_map(13, 11, 0.3, seed=4)
    allowed = expert.allowed_moves(gm)
    runs = world.MapTables(gm).ray_runs
    for r in range(gm.height):
        for c in range(gm.width):
            for a in range(1, 9):
                count, rr, cc = 0, r, c
                while allowed[0, r, c] and count < 5 and allowed[a, rr, cc]:
                    count += 1
                    rr += int(expert.ACTION_OFFSETS[a][1])
                    cc += int(expert.ACTION_OFFSETS[a][0])
                assert runs[r, c, a - 1] == count


def test_memory_benchmark_smoke():
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "memory.py"), "--quick"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "quick-32" in proc.stdout and "quick-64" in proc.stdout and "FAILED" not in proc.stdout
