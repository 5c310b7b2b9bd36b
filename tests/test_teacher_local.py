"""The per-robot teacher ``pibt-local``: each robot labelled from its own cell, never a team re-centring.

Hand-checked cases on tiny open maps (env frame: ``(col, row)``, action ``N`` is ``+row``; the
default ``max_speed`` 0.5 makes a grid move two env steps), a safety invariant on random maps, and
the config and env entry points.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf import make_env
from sb3_mapf.config import ConfigError, load_config
from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.actions import ACTION_NAMES, N_ACTIONS
from sb3_mapf.envs.guides.yield_guide import yield_actions
from sb3_mapf.envs.maps import parse_map, random_map
from sb3_mapf.planners.teacher import TEACHERS, LocalPIBT, make_teacher


def _open_map(width: int, height: int):
    rows = "\n".join(["." * width] * height)
    text = f"type octile\nheight {height}\nwidth {width}\nmap\n{rows}\n"
    return parse_map(text, name=f"open-{width}x{height}")


def _env(width: int, height: int, starts, targets) -> mapf_v0.MAPFParallelEnv:
    scenario = {"starts": starts, "targets": targets}
    grid = _open_map(width, height)
    return make_env("mapf_v0", n_agents=len(starts), map_name=grid, teacher="pibt-local", scenario=scenario)


def _labels(infos: dict, agents: list[str]) -> list[str]:
    return [ACTION_NAMES[infos[a]["teacher_action"]] for a in agents]


def _follow(env: mapf_v0.MAPFParallelEnv) -> tuple[list[list[str]], dict]:
    """Every agent executes its label until the episode ends; the joint labels of every step."""
    _, infos = env.reset(seed=0)
    steps = []
    while env.agents:
        steps.append(_labels(infos, env.possible_agents))
        acts = {a: infos[a]["teacher_action"] for a in env.agents}
        _, _, term, _, infos = env.step(acts)
    assert all(term.values())
    return steps, infos


def test_registered_and_built_by_name():
    assert "pibt-local" in TEACHERS
    teacher = make_teacher("pibt-local", seed=3)
    assert isinstance(teacher, LocalPIBT) and teacher.seed == 3 and teacher.recentre_steps == 0
    env = make_env("mapf_v0", n_agents=3, teacher="pibt-local")
    assert isinstance(env._teacher, LocalPIBT)


def test_single_robot_runs_its_shortest_path():
    """Alone in a 5x3 room, from (0, 1) to (4, 1): four cells east, two env steps each, all E (the
    odd steps end on a cell border: the robot is in transit and keeps going)."""
    steps, infos = _follow(_env(5, 3, [(0, 1)], [(4, 1)]))
    assert steps == [["E"]] * 8
    assert infos["agent_0"]["collisions"] == 0


def test_robot_in_transit_keeps_going():
    """A learner's wrong move W from (1, 1) with the target (3, 1) east: at (1.0, 1.5) the robot is
    half-way into cell (0, 1), so it finishes that move (W) before it turns back (E). Taken from
    its floor cell (1, 1) instead, the label would be E."""
    env = _env(5, 3, [(1, 1)], [(3, 1)])
    _, infos = env.reset(seed=0)
    assert _labels(infos, ["agent_0"]) == ["E"]
    _, _, _, _, infos = env.step({"agent_0": ACTION_NAMES.index("W")})
    np.testing.assert_allclose(env.world.pos, [[1.0, 1.5]])
    assert _labels(infos, ["agent_0"]) == ["W"]
    _, _, _, _, infos = env.step({"agent_0": infos["agent_0"]["teacher_action"]})
    np.testing.assert_allclose(env.world.pos, [[0.5, 1.5]])
    assert _labels(infos, ["agent_0"]) == ["E"]


def test_crossing_robots_yield_by_priority():
    """Two robots whose shortest paths meet in the centre of a 3x3 room at the same grid step:
    agent_0 (0, 1) -> (2, 1) east, agent_1 (1, 0) -> (1, 2) north. PIBT's base ranks are i / (N + 1),
    so agent_1 (1/3) goes first and agent_0 (0) waits one grid step (2 env steps), then follows it
    into the centre as it leaves: agent_1 arrives after 4 steps, agent_0 after 6."""
    steps, infos = _follow(_env(3, 3, [(0, 1), (1, 0)], [(2, 1), (1, 2)]))
    assert steps == [["stop", "N"]] * 2 + [["E", "N"]] * 2 + [["E", "stop"]] * 2
    assert sum(infos[a]["collisions"] for a in infos) == 0


@pytest.mark.parametrize("teacher", TEACHERS)
def test_no_team_recentring(teacher):
    """agent_0 is pushed off its cell centre by a diagonal move, agent_1 (far away, centred) waits a
    step. The tracking teachers re-centre agent_0 and tell agent_1 to wait; pibt-local labels
    agent_1 from its own cell (W, towards its target) and sends agent_0 on from where it is: at
    (0.854, 0.854), homed on (0, 0), next cell (0, 1), NW ends at (0.5, 1.207), 0.29 from that centre,
    N at (0.854, 1.354), 0.38 from it."""
    scenario = {"starts": [(0, 0), (6, 1)], "targets": [(0, 2), (3, 1)]}
    env = make_env("mapf_v0", n_agents=2, map_name=_open_map(7, 3), teacher=teacher, scenario=scenario)
    _, infos = env.reset(seed=0)
    assert _labels(infos, env.possible_agents) == ["N", "W"]
    _, _, _, _, infos = env.step({"agent_0": ACTION_NAMES.index("NE"), "agent_1": 0})
    labels = _labels(infos, env.possible_agents)
    if teacher == "pibt-local":
        assert labels == ["NW", "W"] and env._teacher.recentre_steps == 0
    else:
        assert labels[1] == "stop" and env._teacher.recentre_steps == 1


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n_agents=st.integers(2, 8),
    density=st.floats(0.0, 0.25),
    size=st.tuples(st.integers(5, 9), st.integers(5, 9)),
    detour=st.integers(0, 6),
)
def test_following_the_labels_never_collides(seed, n_agents, density, size, detour):
    """From any collision-free state (a learner's ``detour`` random moves behind the yield shield
    leave robots off their centres and mid-move), a team that follows pibt-local never collides;
    every label is a valid action and none is a re-centring one."""
    grid = random_map(size[0], size[1], density, seed=seed)
    if len(grid.free_cells) < 2 * n_agents + 2:
        return
    env = make_env("mapf_v0", n_agents=n_agents, map_name=grid, max_steps=detour + 30, teacher="pibt-local")
    _, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for t in range(detour + 30):
        labels = [infos[a]["teacher_action"] for a in env.possible_agents]
        assert all(isinstance(v, int) and 0 <= v < N_ACTIONS for v in labels)
        if t < detour:  # random moves made safe by the yield rule (what the env's shield executes)
            acts = yield_actions(env.world, rng.integers(N_ACTIONS, size=n_agents)).tolist()
        else:
            acts = labels
        _, _, _, _, infos = env.step(dict(zip(env.possible_agents, acts, strict=True)))
        assert sum(infos[a]["collisions"] for a in env.possible_agents) == 0, (t, detour)
        if not env.agents:
            break
    assert env._teacher.recentre_steps == 0


def test_seeded_episodes_repeat():
    env = make_env("mapf_v0", n_agents=6, map_name="env2", teacher="pibt-local")
    runs = []
    for _ in range(2):
        _, infos = env.reset(seed=7)
        labels = []
        for _ in range(20):
            labels.append([infos[a]["teacher_action"] for a in env.possible_agents])
            _, _, _, _, infos = env.step({a: infos[a]["teacher_action"] for a in env.agents})
        runs.append(labels)
    assert runs[0] == runs[1]


def test_config_and_env_name_the_teachers():
    config = load_config(overrides=["env.teacher=pibt-local"])
    assert config.env.env_kwargs()["teacher"] == "pibt-local"
    with pytest.raises(ConfigError, match="env.teacher = 'pibt-locl'.*'pibt', 'lacam' or 'pibt-local'"):
        load_config(overrides=["env.teacher=pibt-locl"])
    allowed = "allowed: None, 'pibt', 'lacam', 'pibt-local'"
    with pytest.raises(ValueError, match=f"unknown teacher 'pibt-locl'; {allowed}"):
        make_env("mapf_v0", teacher="pibt-locl")


def test_asked_before_reset_or_for_another_team():
    teacher = LocalPIBT()
    with pytest.raises(RuntimeError, match="call reset"):
        teacher({"agent_0": np.zeros(3)})
    small = mapf_v0.parallel_env(n_agents=2)
    small.reset(seed=0)
    teacher.reset(small, 0)
    large = mapf_v0.parallel_env(n_agents=3)
    large.reset(seed=0)
    with pytest.raises(RuntimeError, match="reset for 2 agents, asked about 3"):
        teacher.act(large.world)
    with pytest.raises(TypeError, match="needs a mapf_v0 env"):
        teacher.reset(object(), 0)
