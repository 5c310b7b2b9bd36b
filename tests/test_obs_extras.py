"""The optional observation channels (``obs_extras``): values by hand, the default untouched, the API."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from sb3_mapf.config import EnvConfig
from sb3_mapf.envs import OBS_LAYOUT, mapf_v0
from sb3_mapf.envs import layout as L
from sb3_mapf.envs.maps import GridMap


def cell(dc: int, dr: int) -> int:
    """Index in a 9x9 channel of the cell ``dc`` columns right and ``dr`` rows up of the agent's."""
    return (dr + 4) * 9 + dc + 4


def test_cost_to_go_by_hand() -> None:
    # 3 x 3, the centre blocked; the agent top-left at (0, 2), its target bottom-right at (2, 0).
    # Octile distances to the target, no corner cutting past the block (a diagonal needs both
    # orthogonal neighbours free): (2,0) 0, (1,0) 1, (2,1) 1, (0,0) 2, (2,2) 2, (0,1) 3, (1,2) 3,
    # (0,2) 4. The channel is (d - 4) / 8; the block and the cells outside the map read 1.
    blocked = np.zeros((3, 3), dtype=bool)
    blocked[1, 1] = True
    env = mapf_v0.parallel_env(
        n_agents=1,
        map_name=GridMap(blocked, name="ring"),
        scenario={"starts": [(0, 2)], "targets": [(2, 0)]},
        obs_extras=["cost_to_go"],
    )
    obs, _ = env.reset(seed=0)
    got = obs["agent_0"][env.obs_layout.cost_to_go]
    want = np.ones(81, dtype=np.float32)
    distance = {(2, 0): 0, (1, 0): 1, (2, 1): 1, (0, 0): 2, (2, 2): 2, (0, 1): 3, (1, 2): 3, (0, 2): 4}
    for (col, row), d in distance.items():
        want[cell(col - 0, row - 2)] = (d - 4) / 8
    np.testing.assert_array_equal(got, want)
    # one step east: the agent's centre (1.0, 2.5) is in cell (1, 2), own distance 3
    obs, *_ = env.step({"agent_0": 1})
    got = obs["agent_0"][env.obs_layout.cost_to_go]
    want = np.ones(81, dtype=np.float32)
    for (col, row), d in distance.items():
        want[cell(col - 1, row - 2)] = (d - 3) / 8
    np.testing.assert_array_equal(got, want)


def test_cost_to_go_clips_long_detours() -> None:
    # 3 rows x 9 columns; row 1 is a wall except its last column. The agent at (0, 2) reaches its
    # target (0, 0) right below the wall by 8 east, 2 down and 8 west: 18 (no diagonal past the wall's
    # end, whose corner blocks it). So the target reads (0 - 18) / 8, clipped to -1; (1, 2) is 17 away:
    # -1 / 8; the wall cell between them reads 1.
    blocked = np.zeros((3, 9), dtype=bool)
    blocked[1, :8] = True
    env = mapf_v0.parallel_env(
        n_agents=1,
        map_name=GridMap(blocked, name="hairpin"),
        scenario={"starts": [(0, 2)], "targets": [(0, 0)]},
        obs_extras=["cost_to_go"],
    )
    obs, _ = env.reset(seed=0)
    ctg = obs["agent_0"][env.obs_layout.cost_to_go]
    assert ctg[cell(0, -2)] == -1.0
    assert ctg[cell(1, 0)] == np.float32(-1 / 8)
    assert ctg[cell(0, -1)] == 1.0
    assert ctg[cell(0, 0)] == 0.0


def test_neighbour_motion_by_hand() -> None:
    env = mapf_v0.parallel_env(
        n_agents=2,
        map_name=GridMap(np.zeros((3, 4), dtype=bool), name="open"),
        scenario={"starts": [(0, 0), (3, 0)], "targets": [(0, 2), (3, 2)]},
        obs_extras=["neighbour_motion"],
    )
    obs, _ = env.reset(seed=0)
    where = env.obs_layout.neighbour_motion
    want0, want1 = np.zeros(81, dtype=np.float32), np.zeros(81, dtype=np.float32)
    want0[cell(3, 0)] = 1.0  # no displacement yet: the other agent's own cell
    want1[cell(-3, 0)] = 1.0
    np.testing.assert_array_equal(obs["agent_0"][where], want0)
    np.testing.assert_array_equal(obs["agent_1"][where], want1)
    # agent_1 moves north half a cell to (3.5, 1.0): its previous cell (3, 0) for agent_0, and for
    # agent_1 (now in cell (3, 1)) agent_0's unchanged cell (0, 0), three left and one down
    obs, *_ = env.step({"agent_0": 0, "agent_1": 3})
    want1 = np.zeros(81, dtype=np.float32)
    want1[cell(-3, -1)] = 1.0
    np.testing.assert_array_equal(obs["agent_0"][where], want0)
    np.testing.assert_array_equal(obs["agent_1"][where], want1)


def test_the_default_layout_is_untouched_and_the_extras_come_after_it() -> None:
    plain = mapf_v0.parallel_env(n_agents=4, map_name="env2", guide="yield")
    assert plain.obs_layout is OBS_LAYOUT and plain.observation_space("agent_0").shape == (279,)
    assert OBS_LAYOUT.extras is None and OBS_LAYOUT.cost_to_go is None and OBS_LAYOUT.size == 279
    both = mapf_v0.parallel_env(
        n_agents=4, map_name="env2", guide="yield", obs_extras=["neighbour_motion", "cost_to_go"]
    )
    layout = both.obs_layout
    assert both.obs_extras == ("cost_to_go", "neighbour_motion")  # the layout's order, whatever was asked
    assert layout.cost_to_go == slice(279, 360) and layout.neighbour_motion == slice(360, 441)
    assert layout.extras == slice(279, 441) and layout.size == 441
    assert layout.lattice == OBS_LAYOUT.lattice and layout.expert == OBS_LAYOUT.expert
    space = both.observation_space("agent_0")
    assert space.shape == (441,)
    assert (
        (space.low[279:360] == -1).all() and (space.high[279:441] == 1).all() and (space.low[360:] == 0).all()
    )
    rng = np.random.default_rng(0)
    a, _ = plain.reset(seed=5)
    b, _ = both.reset(seed=5)
    for _ in range(30):
        for agent in plain.agents:
            assert np.array_equal(a[agent], b[agent][:279])  # the paper's values, bit for bit
            assert space.contains(b[agent])
        if not plain.agents:
            break
        acts = {agent: int(rng.integers(9)) for agent in plain.agents}
        a, *_ = plain.step(acts)
        b, *_ = both.step(acts)


@pytest.mark.parametrize("extras", [["cost_to_go"], ["neighbour_motion"], ["cost_to_go", "neighbour_motion"]])
def test_parallel_api_with_extras(extras: list[str]) -> None:
    parallel_api_test(mapf_v0.parallel_env(n_agents=3, map_name="env3", obs_extras=extras), num_cycles=40)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("cost_to_go", "must be a list of names"),
        (["cost"], "unknown ['cost']"),
        (["cost_to_go", "cost_to_go"], "a name twice"),
        ([3], "must be a list of names"),
        (7, "must be a list of names"),
    ],
)
def test_bad_extras_name_the_allowed_ones(value: object, message: str) -> None:
    with pytest.raises(ValueError, match="allowed|cost_to_go") as info:
        mapf_v0.parallel_env(obs_extras=value)
    assert message in str(info.value) and "neighbour_motion" in str(info.value)


def test_the_config_passes_extras_through() -> None:
    assert "obs_extras" not in EnvConfig().env_kwargs()
    kwargs = EnvConfig(obs_extras=["cost_to_go"]).env_kwargs()
    assert kwargs["obs_extras"] == ("cost_to_go",)
    assert mapf_v0.parallel_env(**kwargs).observation_space("agent_0").shape == (360,)
    with pytest.raises(ValueError, match="cost_to_go"):
        EnvConfig(obs_extras=["costs"])


def test_the_extras_table_lists_every_extra() -> None:
    table = L.extras_table()
    assert [line.split()[0] for line in table.splitlines()[3:-1]] == list(L.OBS_EXTRAS)


def test_extras_with_robot_dynamics_follow_the_seen_positions():
    # with position noise the extra channels are built from the positions the robot sees, like the
    # paper's values: the observation is the same as that of a noise-free env placed at those positions
    kwargs = dict(n_agents=3, map_name="env3", obs_extras=("cost_to_go", "neighbour_motion"))
    env = mapf_v0.parallel_env(**kwargs, max_accel=1.0, action_delay=(0, 1), obs_noise=0.6)
    parallel_api_test(env, num_cycles=30)
    env.reset(seed=3)
    obs = env.step({a: 0 for a in env.agents})[0]
    world = env.world
    assert not np.array_equal(world.seen_pos, world.pos)
    true_pos = world.pos
    world.pos = world.seen_pos
    try:
        expected = env._extend(np.stack([obs[a][: OBS_LAYOUT.size] for a in env.agents]))
    finally:
        world.pos = true_pos
    got = np.stack([obs[a] for a in env.agents])
    np.testing.assert_array_equal(got, expected)
    # 0.6 cells of noise moves some robot to another cell: from the true positions they would differ
    assert not np.array_equal(
        got[:, OBS_LAYOUT.size :], env._extend(got[:, : OBS_LAYOUT.size])[:, OBS_LAYOUT.size :]
    )
