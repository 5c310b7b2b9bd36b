"""Maps: MovingAI parsing, errors with file and line, built-ins, random generator."""

from __future__ import annotations

import numpy as np
import pytest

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
        ("type octile\nheigth 2\nwidth 2\nmap\n..\n..\n", "line 2: expected a header line"),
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
