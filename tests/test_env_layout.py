"""The observation layout: its names, its bounds, the table in observation.py, and the kernels' use of it."""

from __future__ import annotations

import importlib

import numpy as np

from sb3_mapf.envs import OBS_LAYOUT, constants, mapf_v0, observation
from sb3_mapf.envs import layout as L


def test_every_part_has_its_slice() -> None:
    # By hand, from the paper's order: 2 position, 2 velocity, 2 target vector, 1 distance,
    # 9 expert, 1 path to go, 2 commanded direction, 1 on target, 8 rays, 2 x 4 neighbours.
    want = {
        "personal": (0, 36), "position": (0, 2), "velocity": (2, 4), "target_vector": (4, 6),
        "target_distance": (6, 7), "expert": (7, 16), "path_to_go": (16, 17), "commanded_direction": (17, 19),
        "on_target": (19, 20), "rays": (20, 28), "neighbour_1": (28, 32), "neighbour_2": (32, 36),
        "neighbours": (28, 36), "lattice": (36, 279), "lattice_obstacles": (36, 117),
        "lattice_agents": (117, 198), "lattice_target": (198, 279),
    }  # fmt: skip
    got = {k: (v.start, v.stop) for k, v in OBS_LAYOUT._asdict().items() if isinstance(v, slice)}
    assert got == want
    assert OBS_LAYOUT.lattice_shape == (3, 9, 9) and L.OBS_SIZE == 279 and L.PERSONAL_SIZE == 36
    env = mapf_v0.parallel_env()
    assert env.obs_layout is OBS_LAYOUT and env.obs_layout.expert == slice(7, 16)


def test_bounds_come_from_the_parts() -> None:
    low, high = L.observation_bounds()
    want_low, want_high = np.zeros(279, np.float32), np.ones(279, np.float32)
    want_low[2:6] = -1.0  # velocity, vector to target
    want_high[16] = np.inf  # path to go / diagonal exceeds 1 on winding maps
    want_low[17:19] = -1.0  # commanded direction
    for base in (28, 32):  # neighbour offsets in [-1, 1], relative velocities in [-2, 2]
        want_low[base : base + 2] = -1.0
        want_low[base + 2 : base + 4], want_high[base + 2 : base + 4] = -2.0, 2.0
    assert np.array_equal(low, want_low) and np.array_equal(high, want_high)
    space = mapf_v0.parallel_env().observation_space("agent_0")
    assert np.array_equal(space.low, want_low) and np.array_equal(space.high, want_high)


def test_the_observation_table_is_the_layout() -> None:
    assert L.personal_table() in observation.__doc__
    rows = [line.split()[:2] for line in L.personal_table().splitlines()[3:-1]]
    assert rows[4] == ["7-15", "expert"] and rows[-1] == ["32-35", "neighbour_2"] and len(rows) == 11


def test_the_kernels_write_where_the_layout_says() -> None:
    """The compiled kernels agree with the layout (numba bakes the offsets in), and the expert
    one-hot at ``OBS_LAYOUT.expert`` is the guide's action, the on-target flag at ``on_target``."""
    for name in constants.KERNEL_SOURCES:
        if name.endswith(("kernels.py", "extras.py")):
            module = importlib.import_module("sb3_mapf.envs." + name[:-3].replace("/", "."))
            assert module.compiled_stamp() == constants.KERNEL_STAMP, name
    env = mapf_v0.parallel_env(n_agents=4, map_name="env2", guide="yield")
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        guide = env._expert
        for i, a in enumerate(env.agents):
            one_hot = obs[a][OBS_LAYOUT.expert]
            assert one_hot.sum() == 1.0 and int(np.argmax(one_hot)) == guide[i]
            assert obs[a][OBS_LAYOUT.on_target][0] == float(env.world.on_target[i])
            assert np.allclose(obs[a][OBS_LAYOUT.velocity], env.world.vel[i] / env.max_speed)
        obs, *_ = env.step(dict(zip(env.agents, guide.tolist(), strict=True)))
