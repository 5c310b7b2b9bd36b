"""The MuJoCo validation: the MJCF of a map, the robots' dynamics and contacts, the wrapper env, the CLI."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.cli import main
from sb3_mapf.envs.maps import GridMap
from sb3_mapf.validation.mjcf import Box, wall_boxes

mujoco = pytest.importorskip("mujoco", reason="the optional mujoco extra is not installed")

from sb3_mapf.validation.mujoco_env import MujocoMAPFEnv  # noqa: E402
from sb3_mapf.validation.mujoco_world import MujocoDynamics, MujocoWorld  # noqa: E402

# rows from the bottom: row 0 = "#..#", rows 1-2 = ".##."
TINY = np.array([[1, 0, 0, 1], [0, 1, 1, 0], [0, 1, 1, 0]], dtype=bool)


def test_wall_boxes_of_a_tiny_map_by_hand():
    assert wall_boxes(TINY) == [Box(0, 0, 1, 1), Box(3, 0, 1, 1), Box(1, 1, 2, 2)]


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 7), st.integers(1, 7), st.data())
def test_wall_boxes_cover_exactly_the_blocked_cells(h, w, data):
    blocked = np.array(data.draw(st.lists(st.booleans(), min_size=h * w, max_size=h * w))).reshape(h, w)
    cover = np.zeros((h, w), dtype=int)
    for b in wall_boxes(blocked):
        cover[b.row : b.row + b.height, b.col : b.col + b.width] += 1
    assert (cover == blocked).all()  # every blocked cell once, no free cell
    assert len(wall_boxes(blocked)) <= int(blocked.sum())


def test_mjcf_of_a_tiny_map_has_its_boxes_and_the_border():
    world = MujocoWorld(GridMap(TINY, name="tiny"), 1, 0.5, 0.3, 0.3, cell_size=0.1, dt=0.01)
    model = world.model
    walls = [g for g in range(model.ngeom) if (model.geom(g).name or "").startswith("wall_")]
    assert len(walls) == 3 + 4
    # the 2x2 block: centre (2, 2) cells, half-sides 1 cell, in metres
    big = model.geom("wall_2")
    np.testing.assert_allclose(big.pos[:2], [0.2, 0.2])
    np.testing.assert_allclose(big.size[:2], [0.1, 0.1])
    # the left border: x in [-1, 0) cells, y over the map's 3 rows
    left = model.geom("wall_5")
    np.testing.assert_allclose(left.pos[:2], [-0.05, 0.15])
    np.testing.assert_allclose(left.size[:2], [0.05, 0.15])
    assert model.nu == 2 and model.geom("robot_0").size[0] == pytest.approx(0.03)


def _open_world(n: int, dynamics: MujocoDynamics | None = None, **world_kwargs) -> MujocoWorld:
    return MujocoWorld(
        GridMap(np.zeros((3, 14), dtype=bool), name="open"),
        n,
        0.5,
        0.3,
        0.3,
        0.1,
        0.01,
        dynamics,
        **world_kwargs,
    )


@pytest.mark.parametrize("k", [2, 8])
def test_robot_commanded_east_moves_k_times_v_less_the_acceleration_lag(k):
    world = _open_world(1)
    world.reset(np.array([[0.5, 1.5]]), np.array([[13, 1]]))
    for _ in range(k):
        world.step(np.array([1]))
    v = 0.5  # cells per env step
    # full speed after 0.5 steps at constant acceleration: 0.5 * v * 0.5 cells lost; the drive's
    # velocity loop (tau = 0.05 step) and floor friction cost a little more, and semi-implicit Euler at
    # 10 substeps (positions advance with the end-of-substep velocity) gains 0.025 back
    expected = k * v - 0.5 * v * MujocoDynamics.DEFAULT_ACCEL_STEPS
    assert world.pos[0, 0] - 0.5 == pytest.approx(expected, abs=0.04)
    assert world.pos[0, 1] == pytest.approx(1.5, abs=1e-9)
    assert world.vel[0, 0] == pytest.approx(v, abs=0.03)  # cruising at the commanded speed
    assert not world.wall_hit.any() and not world.agent_hit.any()


def test_no_acceleration_limit_tracks_the_command_and_delay_holds_it_back():
    world = _open_world(1, MujocoDynamics(max_accel=np.inf), action_delay=2)  # the env's delay
    world.reset(np.array([[0.5, 1.5]]), np.array([[13, 1]]))
    for _ in range(2):
        world.step(np.array([1]))
        assert world.pos[0, 0] == pytest.approx(0.5)  # executing the initial stops
    for _ in range(4):
        world.step(np.array([1]))
    assert world.pos[0, 0] - 0.5 == pytest.approx(4 * 0.5, abs=0.04)
    # the drive's velocity, in cells per env step, is what the guide plans with
    assert world.drive_vel[0] == pytest.approx([0.5, 0.0], abs=0.03)


def test_the_robots_acceleration_follows_the_envs_limit_unless_given():
    # 0.25 cells/step^2 on 0.1 m cells and 0.01 s steps: 250 m/s^2 (sb3_mapf.envs.dynamics.accel_si)
    assert _open_world(1, max_accel=0.25).robot_model().max_accel == pytest.approx(250.0)
    assert _open_world(1, MujocoDynamics(max_accel=40.0), max_accel=0.25).robot_model().max_accel == 40.0
    assert _open_world(1).robot_model().max_accel == pytest.approx(1000.0)  # full speed in half a step
    # and the robot then gains speed as the training world's drive does: 0.25 per step on an axis
    world = _open_world(1, max_accel=0.25)
    world.reset(np.array([[0.5, 1.5]]), np.array([[13, 1]]))
    world.step(np.array([1]))
    assert world.drive_vel[0, 0] == pytest.approx(0.25, abs=0.02)


def test_robots_driven_into_each_other_and_into_the_border_register_contacts():
    world = _open_world(3)
    world.reset(np.array([[1.5, 1.5], [3.5, 1.5], [12.5, 1.5]]), np.array([[0, 0], [1, 0], [13, 2]]))
    hits_agents, hits_walls = np.zeros(3, dtype=bool), np.zeros(3, dtype=bool)
    for _ in range(5):
        world.step(np.array([1, 5, 1]))  # 0 east, 1 west: head-on; 2 east into the border
        hits_agents |= world.agent_hit
        hits_walls |= world.wall_hit
    assert hits_agents.tolist() == [True, True, False]
    assert hits_walls.tolist() == [False, False, True]
    # contact keeps the discs apart (up to the contact's softness) and robot 2 inside the map
    assert world.pos[1, 0] - world.pos[0, 0] > 2 * 0.3 - 0.05
    assert world.pos[2, 0] < 14 - 0.3 + 0.05


def test_wrapper_observations_have_the_env_layout_and_bounds():
    from sb3_mapf.envs import mapf_v0

    kwargs = dict(n_agents=3, map_name="env2", guide="yield")
    env = MujocoMAPFEnv(obs_noise=0.1, action_delay=(0, 1), max_accel=1.0, **kwargs)
    train = mapf_v0.parallel_env(obs_noise=0.1, action_delay=(0, 1), max_accel=1.0, **kwargs)
    obs, _ = env.reset(seed=3)
    ref, _ = train.reset(seed=3)
    for a in env.possible_agents:  # the same state at reset, so the same observation, bit for bit
        np.testing.assert_array_equal(obs[a], ref[a])
    # the delays drawn are the env's, the same for the same seed in both engines
    np.testing.assert_array_equal(env.world.delays, train.world.delays)
    rng = np.random.default_rng(0)
    space = env.observation_space("agent_0")
    for _ in range(40):
        if not env.agents:
            env.reset(seed=4)
        obs, _, _, _, infos = env.step({a: int(rng.integers(9)) for a in env.agents})
        for o in obs.values():
            assert o.shape == (279,) and o.dtype == np.float32 and space.contains(o)
        assert set(infos["agent_0"]) >= {"on_target", "collisions", "time_to_target"}
    traj = env.trajectory()
    assert traj.positions.shape[1:] == (3, 2)
    np.testing.assert_array_equal(traj.positions[-1], env.world.pos)  # the truth, not the noisy view


def test_validate_cli_runs_a_scripted_policy_and_writes_its_tables(tmp_path, capsys):
    out = tmp_path / "val"
    argv = ["validate", "yield", "--engine", "mujoco", "--maps", "env1", "--agents", "2", "--episodes", "2"]
    assert main([*argv, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "success (mujoco)" in printed
    for kind in ("train", "mujoco"):
        assert (out / f"validate_yield_{kind}.md").is_file()
        assert (out / f"validate_yield_{kind}_summary.csv").read_text().count("\n") == 2
    assert (out / "validate_yield_mujoco.png").stat().st_size > 1000
    table = (out / "validate.md").read_text()
    assert "| yield | 2 | env1 | 2 |" in table


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["yield", "--engine", "bullet"], "unknown engine 'bullet'; allowed: mujoco"),
        (["no_such_model.zip"], "model file 'no_such_model.zip' not found"),
        (["yield", "--delay", "-1"], "--delay must satisfy 0 <= lo <= hi (steps), got -1"),
        (["yield", "--obs-noise", "-0.5"], "--obs-noise must be a finite number >= 0 (std, cells), got -0.5"),
        (["yield", "--max-accel", "0"], "--max-accel must be a positive number"),
    ],
)
def test_bad_input_is_a_clear_one_line_error(argv, message, tmp_path, capsys):
    assert main(["validate", *argv, "--maps", "env1", "--agents", "2", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_noisy_estimates_stay_where_the_training_world_kernels_can_hold_them():
    grid = GridMap(np.pad(TINY, 1), name="tiny_padded")  # free ring around the tiny map's walls
    world = MujocoWorld(grid, 2, 0.5, 0.3, 0.3, 0.1, 0.01, obs_noise=1.0)
    world.reset(np.array([[0.5, 0.5], [5.5, 4.5]]), np.array([[5, 0], [0, 4]]))
    world.noise_rng = np.random.default_rng(5)
    rng = np.random.default_rng(1)
    moved = 0.0
    for _ in range(40):
        world.step(rng.integers(0, 9, size=2))
        moved += np.abs(world.seen_pos - world.pos).sum()
        for x, y in world.seen_pos:  # the robot's square (half-side r) inside the map and off every wall
            # a square stopped at a wall face touches it: 1e-9 of rounding on either side
            lo, hi = (
                np.floor([x - 0.3 + 1e-9, y - 0.3 + 1e-9]).astype(int),
                np.floor([x + 0.3 - 1e-9, y + 0.3 - 1e-9]),
            )
            assert lo.min() >= 0 and hi[0] < grid.width and hi[1] < grid.height
            assert not grid.blocked[lo[1] : int(hi[1]) + 1, lo[0] : int(hi[0]) + 1].any()
    assert moved > 1.0  # the noise did reach the observations
