"""Maps: MovingAI parsing, errors with file and line, built-ins, random generator."""

from __future__ import annotations

import numpy as np
import pytest
from bench_scripts import load
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.envs import (
    BUILTIN_MAPS,
    GridMap,
    MapFormatError,
    get_map,
    load_map,
    parse_map,
    random_map,
    save_map,
)
from sb3_mapf.envs.maps import (
    MAP_FAMILIES,
    MOVINGAI_DIR,
    MOVINGAI_MAPS,
    generated_map,
    maze_map,
    room_map,
    warehouse_map,
)


def test_parse_orientation_row0_is_last_line():
    gm = parse_map("type octile\nheight 2\nwidth 3\nmap\n@..\n..T\n", source="x.map")
    assert (gm.width, gm.height) == (3, 2)
    # last line "..T" is row 0: (col 2, row 0) blocked; first line "@.." is row 1: (col 0, row 1) blocked
    assert gm.blocked.tolist() == [[False, False, True], [True, False, False]]
    assert gm.is_free(0, 0) and not gm.is_free(2, 0) and not gm.is_free(0, 1) and not gm.is_free(-1, 0)


def test_round_trip(tmp_path):
    gm = random_map(7, 5, 0.3, seed=3)
    path = tmp_path / "r.map"
    save_map(gm, path)
    back = load_map(path)
    assert np.array_equal(back.blocked, gm.blocked) and back.key == gm.key and back.name == "r"


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("type octile\nheight 2\nwidth 2\nmap\n..\n.x\n", "line 6, column 2"),
        ("type octile\nheight 2\nwidth 2\nmap\n...\n..\n", "line 5: grid row has 3 characters"),
        ("type octile\nheight 3\nwidth 2\nmap\n..\n..\n", "expected 3 grid rows"),
        ("type octile\nheigth 2\nwidth 2\nmap\n..\n..\n", "line 2: not a MovingAI map header line"),
        ("type octile\nheight two\nwidth 2\nmap\n..\n..\n", "'height' must be a positive integer"),
        ("type octile\nheight 1\nwidth 2\n", "missing the 'map' line"),
        ("type octile\nheight 1\nwidth 2\nmap\n..\nextra\n", "line 6: text after"),
        ("type octile\nheight 1\nwidth 2\nmap\n@@\n", "no free cell"),
    ],
)
def test_malformed_map_names_file_and_line(tmp_path, text, fragment):
    path = tmp_path / "bad.map"
    path.write_text(text)
    with pytest.raises(MapFormatError, match="bad.map") as info:
        load_map(path)
    assert fragment in str(info.value)


def test_unknown_name_lists_builtins():
    with pytest.raises(ValueError, match="env1, env2, env3, env4, env5, unknown"):
        get_map("env9")
    with pytest.raises(TypeError):
        get_map(3)


@pytest.mark.parametrize("name", BUILTIN_MAPS)
def test_builtin_maps_connected_and_sized(name):
    gm = get_map(name)
    assert 16 <= gm.width <= 24 and 16 <= gm.height <= 24
    labels = gm.components()
    assert labels.max() == 0, "every free cell of a built-in map is reachable from every other"
    assert get_map(name) is gm  # cached


def test_builtins_rise_in_complexity():
    density = [get_map(n).blocked.mean() for n in ("env1", "env2", "env3", "env4", "env5")]
    assert density[0] == 0.0 and density[1] > 0.0
    assert min(density[2:]) > density[1]


def test_random_map_connected_and_seeded():
    a = random_map(12, 9, 0.35, seed=7)
    b = random_map(12, 9, 0.35, seed=7)
    assert np.array_equal(a.blocked, b.blocked)
    assert a.components().max() == 0
    with pytest.raises(ValueError, match="obstacle_density"):
        random_map(5, 5, 1.0)
    with pytest.raises(ValueError, match=">= 1"):
        random_map(0, 5)


def test_gridmap_rejects_bad_array():
    with pytest.raises(ValueError, match="2-D"):
        GridMap(np.zeros(3, dtype=bool))


# ------------------------------------------------------------------------------------ shipped maps, BOM
def test_shipped_movingai_maps_load_by_name_with_their_sizes():
    maps = {n: get_map(n) for n in MOVINGAI_MAPS}
    sizes = {n: (m.width, m.height, int((~m.blocked).sum())) for n, m in maps.items()}
    assert sizes == {
        "empty-32-32": (32, 32, 1024),
        "random-32-32-10": (32, 32, 922),
        "random-32-32-20": (32, 32, 819),
        "random-64-64-10": (64, 64, 3687),
        "Berlin_1_256": (256, 256, 47540),
    }
    assert get_map("random-32-32-10.map").key == load_map(MOVINGAI_DIR / "random-32-32-10.map").key
    assert get_map("random-32-32-10") is get_map("random-32-32-10")


def test_utf8_bom_map_file_loads(tmp_path):
    text = "type octile\nheight 2\nwidth 3\nmap\n@..\n..T\n"
    path = tmp_path / "bom.map"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert np.array_equal(load_map(path).blocked, parse_map(text).blocked)
    assert np.array_equal(parse_map("\ufeff" + text).blocked, parse_map(text).blocked)


# ------------------------------------------------------------------------------------ components
def _reference_components(blocked: np.ndarray) -> np.ndarray:
    """The former pure-Python BFS (the benchmark's peer), kept as the oracle of the compiled labelling."""
    return load("map_components").python_components(blocked)


@settings(max_examples=100, deadline=None)
@given(h=st.integers(1, 15), w=st.integers(1, 15), density=st.floats(0.0, 0.9), seed=st.integers(0, 2**31))
def test_components_equal_the_reference_bfs(h, w, density, seed):
    blocked = np.random.default_rng(seed).random((h, w)) < density
    assert np.array_equal(GridMap(blocked).components(), _reference_components(blocked))


def test_components_do_not_join_corner_touching_cells():
    # The env cannot cut corners, so cells that touch only diagonally are not connected.
    blocked = np.array([[False, True], [True, False]])
    assert GridMap(blocked).components().tolist() == [[0, -1], [-1, 1]]


# ------------------------------------------------------------------------------------ generated families


@settings(max_examples=60, deadline=None)
@given(
    family=st.sampled_from(sorted(MAP_FAMILIES)),
    w=st.integers(1, 48),
    h=st.integers(1, 48),
    param=st.integers(1, 12),
    seed=st.integers(0, 10_000),
)
def test_generated_families_are_connected_and_seeded(family, w, h, param, seed):
    name = f"{family}-{w}-{h}-{param}-s{seed}"
    try:
        gm = get_map(name)
    except ValueError as exc:  # a parameter the family refuses, named in the message
        assert name in str(exc)
        assert (family == "room" and param < 2) or (family == "maze" and min(w, h) < param)
        return
    assert (gm.width, gm.height, gm.name) == (w, h, name)
    assert (~gm.blocked).any() and gm.components().max() == 0, "one connected free region"
    assert np.array_equal(generated_map(name).blocked, gm.blocked), "the name fixes the map"


@settings(max_examples=40, deadline=None)
@given(w=st.integers(2, 40), h=st.integers(2, 40), size=st.integers(2, 9), seed=st.integers(0, 10_000))
def test_room_doors_are_one_cell_wide(w, h, size, seed):
    gm = room_map(w, h, size, seed=seed)
    free = ~gm.blocked
    for c in range(size - 1, w - 1, size):  # a wall column: no two free cells on top of each other
        assert not (free[1:, c] & free[:-1, c]).any()
    for r in range(size - 1, h - 1, size):
        assert not (free[r, 1:] & free[r, :-1]).any()
    if w > size and h > size:
        assert gm.blocked.any() and free.any()


@settings(max_examples=40, deadline=None)
@given(w=st.integers(3, 40), h=st.integers(3, 40), width=st.integers(1, 2), seed=st.integers(0, 10_000))
def test_maze_corridors_are_at_most_their_width(w, h, width, seed):
    free = ~maze_map(w, h, width, seed=seed).blocked
    k = width + 1  # no free (width+1) x (width+1) square anywhere: corridors are `width` wide
    squares = np.ones((h - k + 1, w - k + 1), dtype=bool)
    for dr in range(k):
        for dc in range(k):
            squares &= free[dr : dr + h - k + 1, dc : dc + w - k + 1]
    assert not squares.any()


def test_maze_is_a_tree_without_loops():
    # A perfect maze on an n x m lattice of corridor cells has n*m - 1 openings between them.
    gm = maze_map(21, 15, 1, seed=3)
    free = ~gm.blocked
    cells = int(free[::2, ::2].sum())
    edges = int((free[:, :-1] & free[:, 1:]).sum() + (free[:-1, :] & free[1:, :]).sum())
    assert cells == 11 * 8 and int(free.sum()) == 2 * cells - 1 and edges == 2 * (cells - 1)


def test_warehouse_layout_by_hand():
    gm = warehouse_map(14, 8, shelf_length=3, seed=0, gaps=0.0)
    assert gm.to_movingai().split("\n")[4:12] == [
        "..............",
        "..............",
        "..@@@..@@@....",
        "..@@@..@@@....",
        "..............",
        "..@@@..@@@....",
        "..@@@..@@@....",
        "..............",
    ]


def test_generated_name_errors_are_clear():
    with pytest.raises(ValueError, match="room-8-8-1-s0.*room_size must be an integer >= 2, got 1"):
        get_map("room-8-8-1-s0")
    with pytest.raises(ValueError, match="unknown family 'cave'"):
        get_map("cave-8-8-1-s0")
    with pytest.raises(ValueError, match="families: random, room, maze, warehouse"):
        get_map("room-8-8")
    assert get_map("random-32-32-10-s3").name == "random-32-32-10-s3"
    assert get_map("random-32-32-10-s3").key != get_map("random-32-32-10").key
