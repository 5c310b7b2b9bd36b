"""MovingAI scenarios: exact loading of the shipped file, clear errors, generation and round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sb3_mapf.cli import main
from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.expert import distance_field
from sb3_mapf.envs.maps import MOVINGAI_DIR, get_map, random_map
from sb3_mapf.envs.scenario import (
    SHIPPED_SCENARIOS,
    Scenario,
    ScenarioError,
    format_scenario,
    generate_scenario,
    load_scenario,
    parse_scenario,
    save_scenario,
)

SCEN = MOVINGAI_DIR / "random-32-32-10-random-1.scen"
MAP = MOVINGAI_DIR / "random-32-32-10.map"
GOOD_LINE = "3\trandom-32-32-10.map\t32\t32\t11\t6\t7\t18\t13.65685425"


def scen_text(*lines: str) -> str:
    return "version 1\n" + "\n".join(lines) + "\n"


def test_first_agents_load_exactly():
    # By hand from the file: line 2 "3 random-32-32-10.map 32 32 11 6 7 18 13.65685425" is start
    # x=11, y=6 (row 6 from the top line), goal x=7, y=18; the env's row is 31 - y.
    env = mapf_v0.parallel_env(map_name="random-32-32-10", scenario="random-32-32-10-random-1", n_agents=4)
    starts, targets = env._scenario
    assert starts.tolist() == [[11, 25], [29, 22], [9, 31], [11, 15]]
    assert targets.tolist() == [[7, 13], [1, 15], [13, 10], [18, 13]]
    env.reset(seed=0)
    assert np.array_equal(env.world.pos, starts + 0.5)
    assert np.array_equal(env.world.target_cells, targets)
    # The cells are free in the file itself: map line 5 + y, character x.
    grid_lines = MAP.read_text().split("\n")[4:36]
    for x, y in ((11, 6), (7, 18), (29, 9), (1, 16), (9, 0), (13, 21), (11, 16), (18, 18)):
        assert grid_lines[y][x] == "."
    # and the frame is not flipped: the file's first blocked cell (x=7 on the top line) is blocked
    assert grid_lines[0][7] == "@" and env.grid_map.blocked[31, 7] and not env.grid_map.blocked[0, 7]


def test_offset_selects_a_later_block_and_path_works():
    whole = load_scenario(SCEN)
    assert len(whole) == 461 and whole.agents[0].line == 2 and whole.agents[-1].line == 462
    env = mapf_v0.parallel_env(map_name=MAP, scenario=SCEN, n_agents=2, scenario_offset=459)
    # the file's last two lines, by hand: "4 ... 16 8 7 21 16.72792206" and "2 ... 14 0 5 0 9.82842712"
    assert env._scenario[0].tolist() == [[16, 23], [14, 31]]
    assert env._scenario[1].tolist() == [[7, 10], [5, 31]]
    assert whole.agents[-1].optimal_length == 9.82842712 and whole.agents[-1].bucket == 2


def test_shipped_lengths_are_the_env_octile_distances_and_buckets():
    """The benchmark's optimal_length is the 8-connected distance without corner cutting (all 461 lines)."""
    gm = get_map("random-32-32-10")
    for agent in load_scenario("random-32-32-10-random-1").agents:
        goal = (agent.goal[0], 31 - agent.goal[1])
        length = distance_field(gm, goal)[31 - agent.start[1], agent.start[0]]
        assert abs(length - agent.optimal_length) < 1e-7
        assert agent.bucket == math.floor(agent.optimal_length / 4)


def test_explicit_dict_scenario_still_works_and_refuses_offset():
    env = mapf_v0.parallel_env(n_agents=1, scenario={"starts": [(0, 0)], "targets": [(3, 4)]})
    env.reset(seed=1)
    assert env.world.target_cells.tolist() == [[3, 4]]
    with pytest.raises(ValueError, match="takes no offset"):
        mapf_v0.parallel_env(
            n_agents=1, scenario={"starts": [(0, 0)], "targets": [(3, 4)]}, scenario_offset=1
        )
    with pytest.raises(ValueError, match="needs a scenario file"):
        mapf_v0.parallel_env(n_agents=1, scenario_offset=2)


def test_reset_option_switches_to_a_file_scenario_and_back():
    env = mapf_v0.parallel_env(map_name="random-32-32-10", n_agents=3)
    env.reset(seed=0, options={"scenario": "random-32-32-10-random-1.scen", "scenario_offset": 1})
    assert env.world.target_cells.tolist() == [[1, 15], [13, 10], [18, 13]]
    env.reset(seed=0, options={"scenario_offset": 2})  # an offset alone moves along the same file
    assert env.world.target_cells.tolist() == [[13, 10], [18, 13], [7, 16]]
    env.reset(
        seed=0,
        options={"scenario": {"starts": [(0, 0), (1, 0), (2, 0)], "targets": [(0, 2), (1, 2), (2, 2)]}},
    )
    assert env.world.target_cells.tolist() == [[0, 2], [1, 2], [2, 2]]
    env.reset(seed=0, options={"scenario": None})
    assert env._scenario is None


@pytest.mark.parametrize(
    ("lines", "kwargs", "fragment"),
    [
        ([GOOD_LINE.replace("\t32\t32\t", "\t32\t31\t")], {}, "line 2: the scenario is for a 32x31 map"),
        ([GOOD_LINE.replace("\t11\t6\t", "\t32\t6\t")], {}, "line 2: start (x=32, y=6) is off the 32x32 map"),
        ([GOOD_LINE.replace("\t7\t18\t", "\t7\t0\t")], {}, "line 2: goal (x=7, y=0) is a blocked cell"),
        (
            [GOOD_LINE, GOOD_LINE.replace("\t7\t18\t", "\t1\t16\t")],
            {"n_agents": 2},
            "line 3: start (x=11, y=6) is also the start on line 2",
        ),
        (
            [GOOD_LINE, GOOD_LINE.replace("\t11\t6\t", "\t29\t9\t")],
            {"n_agents": 2},
            "line 3: goal (x=7, y=18) is also the goal on line 2",
        ),
        (
            [GOOD_LINE],
            {"n_agents": 2},
            "n_agents=2 with scenario_offset=0 needs agents 0..1, but the file has 1",
        ),
        ([GOOD_LINE], {"n_agents": 1, "scenario_offset": 1}, "needs agents 1..1"),
    ],
)
def test_scenario_that_does_not_fit_the_map(tmp_path, lines, kwargs, fragment):
    path = tmp_path / "bad.scen"
    path.write_text(scen_text(*lines))
    kwargs = {"n_agents": 1, **kwargs}
    with pytest.raises(ScenarioError, match="bad.scen") as info:
        mapf_v0.parallel_env(map_name="random-32-32-10", scenario=str(path), **kwargs)
    assert fragment in str(info.value)


def test_unreachable_goal_is_refused():
    blocked = np.zeros((3, 3), dtype=bool)
    blocked[:, 1] = True  # two columns the agent cannot cross between
    gm = get_map("env1").__class__(blocked, name="split")
    scen = parse_scenario(scen_text("0\tsplit.map\t3\t3\t0\t0\t2\t0\t2"), source="s.scen")
    with pytest.raises(ScenarioError, match=r"s.scen, line 2: goal \(x=2, y=0\) cannot be reached"):
        scen.cells(gm, 1)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("", "the scenario file is empty"),
        ("3\tm.map\t32\t32\t1\t1\t2\t2\t1.0\n", "line 1: not a MovingAI scenario"),
        ("version one\n", "line 1: not a MovingAI scenario"),
        ("version 1\n", "no agent line"),
        (
            "version 1\n\n" + GOOD_LINE.replace("\t13.65685425", ""),
            "line 3: expected 9 tab-separated columns",
        ),
        (
            "version 1\n" + GOOD_LINE.replace("\t11\t", "\televen\t"),
            "line 2: column 5 (start_x) must be an integer, got 'eleven'",
        ),
        (
            "version 1\n" + GOOD_LINE.replace("\t6\t", "\t-6\t"),
            "line 2: column 6 (start_y) must be >= 0, got '-6'",
        ),
        ("version 1\n" + GOOD_LINE.replace("13.65685425", "nan"), "column 9 (optimal_length) must be >= 0"),
        ("version 1\n" + GOOD_LINE.replace("\t32\t32", "\t0\t32"), "column 3 (width) must be >= 1"),
        ("version 1\n" + GOOD_LINE.replace("random-32-32-10.map", ""), "column 2 (map) is empty"),
    ],
)
def test_malformed_file_names_file_line_and_value(tmp_path, text, fragment):
    path = tmp_path / "m.scen"
    path.write_text(text)
    with pytest.raises(ScenarioError, match="m.scen") as info:
        load_scenario(path)
    assert fragment in str(info.value)


def test_bom_and_crlf_and_space_separated_lines_load():
    text = "\ufeffversion 1\r\n" + GOOD_LINE + "\r\n" + GOOD_LINE.replace("\t", "  ") + "\r\n"
    scen = parse_scenario(text)
    assert [a.start for a in scen.agents] == [(11, 6), (11, 6)] and scen.agents[1].line == 3


def test_unknown_scenario_names_the_shipped_ones():
    with pytest.raises(FileNotFoundError, match="random-32-32-10-random-1"):
        load_scenario("random-32-32-10-random-9")
    with pytest.raises(TypeError, match="scenario must be"):
        load_scenario(3)
    assert SHIPPED_SCENARIOS == ("random-32-32-10-random-1",)


_COLUMN_VALUES = ["3", "random-32-32-10.map", "32", "32", "11", "6", "7", "18", "13.65685425"]


@st.composite
def malformed_line(draw):
    cols = list(_COLUMN_VALUES)
    kind = draw(st.sampled_from(["drop", "add", "text", "negative", "float_in_int", "empty"]))
    numeric = [k for k in range(9) if k != 1]
    if kind == "drop":
        del cols[draw(st.integers(0, 8))]
    elif kind == "add":
        cols.insert(draw(st.integers(0, 9)), draw(st.sampled_from(["1", "x", "0.5"])))
    elif kind == "text":
        word = draw(st.text(st.characters(categories=["L"]), min_size=1, max_size=6))
        cols[draw(st.sampled_from(numeric))] = word
    elif kind == "negative":
        cols[draw(st.sampled_from(numeric))] = f"-{draw(st.integers(1, 1000))}"
    elif kind == "float_in_int":
        cols[draw(st.sampled_from(numeric[:-1]))] = f"{draw(st.integers(0, 50))}.5"
    else:
        cols[draw(st.integers(0, 8))] = ""
    return "\t".join(cols)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(good_before=st.integers(0, 4), bad=malformed_line(), blank=st.booleans())
def test_malformed_lines_always_give_a_scenario_error_with_the_line(good_before, bad, blank):
    lines = ["version 1", *([GOOD_LINE] * good_before), *([""] if blank else []), bad, GOOD_LINE]
    bad_line = len(lines) - 1  # 1-based number of the malformed line
    with pytest.raises(ScenarioError, match=f"x.scen, line {bad_line}:"):
        parse_scenario("\n".join(lines), source="x.scen")


@settings(max_examples=150, deadline=None)
@given(st.lists(st.text(max_size=40), max_size=4))
def test_arbitrary_text_never_raises_anything_but_scenario_error(lines):
    gm = get_map("random-32-32-10")
    try:
        scen = parse_scenario("version 1\n" + "\n".join(lines), source="f.scen")
        scen.cells(gm, len(scen))
    except ScenarioError as exc:
        assert "f.scen" in str(exc)


@settings(max_examples=30, deadline=None)
@given(
    w=st.integers(2, 12),
    h=st.integers(1, 12),
    density=st.floats(0.0, 0.4),
    map_seed=st.integers(0, 10_000),
    seed=st.integers(0, 10_000),
    data=st.data(),
)
def test_generated_scenarios_are_valid_and_round_trip(tmp_path_factory, w, h, density, map_seed, seed, data):
    gm = random_map(w, h, density, seed=map_seed, name="r")
    free = int((~gm.blocked).sum())
    if free < 2:
        with pytest.raises(ValueError, match="holds at most 0 agents"):
            generate_scenario(gm, 1, seed)
        return
    n = data.draw(st.integers(1, free))
    scen = generate_scenario(gm, n, seed)
    assert len(scen) == n and scen.agents[0].map_file == "r.map"
    starts = [a.start for a in scen.agents]
    goals = [a.goal for a in scen.agents]
    assert (
        len(set(starts)) == n
        and len(set(goals)) == n
        and all(s != g for s, g in zip(starts, goals, strict=True))
    )
    for a in scen.agents:
        exact = distance_field(gm, (a.goal[0], h - 1 - a.goal[1]))[h - 1 - a.start[1], a.start[0]]
        assert a.optimal_length == exact and a.bucket == math.floor(exact / 4)
    path = save_scenario(scen, tmp_path_factory.mktemp("s") / "g.scen")
    back = load_scenario(path)
    assert [(a.start, a.goal, a.bucket, a.width, a.height) for a in back.agents] == [
        (a.start, a.goal, a.bucket, a.width, a.height) for a in scen.agents
    ]
    assert all(
        abs(x.optimal_length - y.optimal_length) < 1e-8 for x, y in zip(back.agents, scen.agents, strict=True)
    )
    # Through the env: the same cells, in the env's frame (row = height - 1 - y).
    env = mapf_v0.parallel_env(n_agents=n, map_name=gm, scenario=str(path), max_steps=5)
    env.reset(seed=0)
    assert env.world.target_cells.tolist() == [[x, h - 1 - y] for x, y in goals]
    assert (env.world.pos - 0.5).astype(int).tolist() == [[x, h - 1 - y] for x, y in starts]


def test_generated_scenario_is_seeded_and_the_format_is_the_benchmarks():
    gm = get_map("random-32-32-10")
    a, b = generate_scenario(gm, 20, seed=5), generate_scenario(gm, 20, seed=5)
    assert format_scenario(a) == format_scenario(b) != format_scenario(generate_scenario(gm, 20, seed=6))
    first = format_scenario(a).split("\n")[1].split("\t")
    assert len(first) == 9 and first[1] == "random-32-32-10.map" and first[2:4] == ["32", "32"]
    assert len(first[8].split(".")[1]) == 8  # 8 decimals like the shipped file


def test_generation_uses_the_largest_region_only():
    blocked = np.ones((3, 7), dtype=bool)
    blocked[1, 0:2] = False  # region of 2 cells
    blocked[1, 3:7] = False  # region of 4 cells
    gm = get_map("env1").__class__(blocked, name="two")
    scen = generate_scenario(gm, 4, seed=0)
    assert {a.start for a in scen.agents} == {(3, 1), (4, 1), (5, 1), (6, 1)}
    with pytest.raises(ValueError, match="largest connected region has 4 free cells"):
        generate_scenario(gm, 5, seed=0)


def test_cli_scen_writes_a_loadable_file(tmp_path, capsys):
    out = tmp_path / "r.scen"
    assert main(["scen", "random-32-32-10", "--agents", "12", "--seed", "4", "--out", str(out)]) == 0
    assert "12 agents" in capsys.readouterr().out
    scen = load_scenario(out)
    assert format_scenario(scen) == format_scenario(generate_scenario(get_map("random-32-32-10"), 12, 4))
    env = mapf_v0.parallel_env(map_name="random-32-32-10", scenario=out, n_agents=12)
    env.reset(seed=0)
    assert main(["scen", "nope", "--agents", "2", "--out", str(tmp_path / "x.scen")]) == 2
    assert "unknown map 'nope'" in capsys.readouterr().err
    assert main(["scen", "env1", "--agents", "2", "--out", str(tmp_path / "x.txt")]) == 2
    assert main(["scen", "env1", "--agents", "0", "--out", str(out)]) == 2
    assert main(["scen", "env1", "--agents", "300", "--out", str(out)]) == 2
    assert "at most 256 agents" in capsys.readouterr().err


def test_scenario_object_is_accepted_directly():
    scen = generate_scenario(get_map("env2"), 3, seed=1)
    assert isinstance(scen, Scenario)
    env = mapf_v0.parallel_env(map_name="env2", scenario=scen, n_agents=3)
    env.reset(seed=0)
    assert env.world.target_cells.tolist() == [[a.goal[0], 15 - a.goal[1]] for a in scen.agents]
