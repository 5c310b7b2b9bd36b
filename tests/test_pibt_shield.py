"""``mapf_v0(shield="pibt")`` and its compiled PIBT step (:mod:`sb3_mapf.envs.guides.pibt_kernels`)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.config import EnvConfig
from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.actions import N_ACTIONS
from sb3_mapf.envs.guides.pibt_kernels import STAT_CHAIN, STAT_LOGGED, STAT_MESSAGES, pibt_grid_step
from sb3_mapf.envs.guides.pibt_shield import MAX_RADIUS
from sb3_mapf.envs.maps import GridMap, random_map


def grid_step(width, height, cur, cand, priority, blocked=(), fixed=None, log=0):
    """Run :func:`pibt_grid_step` on plain lists; :return: next cells, boxes, messages sent, stats, log."""
    n = len(cur)
    width_c = max(len(c) for c in cand)
    cand_a = np.full((n, width_c), -1, dtype=np.int64)
    for i, c in enumerate(cand):
        cand_a[i, : len(c)] = c
    free = np.ones(width * height, dtype=bool)
    free[list(blocked)] = False
    nxt = np.full(n, -1, dtype=np.int64)
    box = np.full((n, 4), -1, dtype=np.int64)
    for i, cells in (fixed or {}).items():
        nxt[i] = cells[-1]
        box[i, : len(cells)] = cells
    occ_now = np.full(width * height, -1, dtype=np.int64)
    occ_next = occ_now.copy()
    sent = np.zeros(n, dtype=np.int64)
    log_a = np.zeros((log, 2), dtype=np.int64)
    stats = np.zeros(4, dtype=np.int64)
    pibt_grid_step(
        np.array(cur, dtype=np.int64), cand_a, np.array(priority, dtype=np.float64), free, width, nxt, box,
        occ_now, occ_next, sent, log_a, stats,
    )  # fmt: skip
    assert (occ_now == -1).all() and (occ_next == -1).all()  # the scratch is left clean
    return nxt.tolist(), box, sent, stats, log_a[: stats[STAT_LOGGED]]


def test_corridor_push():
    # cells 0..4 in a row: robot 0 (higher) wants cell 1, where robot 1 would rather stay
    nxt, _, sent, stats, _ = grid_step(5, 1, [0, 1], [[1, 0], [1, 2, 0]], [2.0, 1.0])
    assert nxt == [1, 2]
    assert stats[STAT_CHAIN] == 1
    # priorities (1 + 1), robot 0's claim to robot 1 and its request, robot 1's answer
    assert sent.tolist() == [3, 2] and stats[STAT_MESSAGES] == 5


def test_inheritance_chain():
    # four robots in a row of six cells, all but the first content to stay: the first pushes them all
    cur = [0, 1, 2, 3]
    cand = [[1, 0]] + [[c, c + 1, c - 1] for c in cur[1:]]
    nxt, _, _, stats, _ = grid_step(6, 1, cur, cand, [4.0, 1.0, 2.0, 3.0])
    assert nxt == [1, 2, 3, 4]
    assert stats[STAT_CHAIN] == 3


def test_backtracking():
    # robot 1 sits in a dead end (cell 2): asked to make room it cannot, so robot 0 takes its next choice
    nxt, _, _, stats, _ = grid_step(3, 1, [1, 2], [[2, 0, 1], [2, 1]], [2.0, 1.0])
    assert nxt == [0, 2]
    assert stats[STAT_CHAIN] == 1


def test_swap_refused():
    nxt, _, _, _, _ = grid_step(2, 1, [0, 1], [[1, 0], [0, 1]], [2.0, 1.0])
    assert nxt == [0, 1]


def test_diagonal_needs_free_side_cells_and_holds_its_square():
    # 2x2 grid, cells 0 1 / 2 3 (row 0 = 0, 1); robot 0 at 0 wants 3 (diagonal)
    nxt, box, _, _, _ = grid_step(2, 2, [0], [[3, 0]], [1.0])
    assert nxt == [3] and sorted(box[0].tolist()) == [0, 1, 2, 3]
    nxt, _, _, _, _ = grid_step(2, 2, [0, 1], [[3, 0], [1]], [2.0, 1.0])  # a robot in a side cell
    assert nxt == [0, 1]
    nxt, _, _, _, _ = grid_step(2, 2, [0], [[3, 0]], [1.0], blocked=[2])  # a wall in a side cell
    assert nxt == [0]


def test_no_one_follows_a_diagonal_move_nor_enters_a_held_cell():
    # 3x2 grid: robot 0 at 1 goes diagonally to 5; robot 1 at 0 wants 1 (robot 0's cell): refused
    nxt, _, _, _, _ = grid_step(3, 2, [1, 0], [[5, 1], [1, 0]], [2.0, 1.0])
    assert nxt == [5, 0]
    # a robot in the middle of a move from 1 to 2 holds both: robot 1 at 0 may not enter 1
    nxt, _, _, _, _ = grid_step(3, 1, [1, 0], [[2], [1, 0]], [1.0, 2.0], fixed={0: [1, 2]})
    assert nxt == [2, 0]


def test_a_robot_asked_to_make_room_does_not_leave_diagonally():
    # 2x2 grid: robot 1 at 0 would go diagonally to 3, but robot 0 (higher, at 1) asks it for cell 0
    nxt, _, _, _, _ = grid_step(2, 2, [1, 0], [[0, 1], [3, 2, 0]], [2.0, 1.0])
    assert nxt == [0, 2]


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 300))
def test_random_steps_are_conflict_free_and_local(seed, n):
    check_random_step(seed, n, 24, 24)


def test_a_large_step_is_conflict_free_and_local():
    """The size the grid planners need: 1024 robots on a 256 x 256 map."""
    check_random_step(0, 1024, 256, 256)


def check_random_step(seed: int, n: int, width: int, height: int) -> None:
    """One step of ``n`` robots with random candidate orders on a random map: no vertex conflict, no
    swap, no wall, every message between robots within 2 cells."""
    rng = np.random.default_rng(seed)
    blocked = rng.random(width * height) < 0.15
    free_cells = np.flatnonzero(~blocked)
    n = min(n, len(free_cells))
    cur = rng.choice(free_cells, size=n, replace=False)
    cand = []
    for c in cur:
        col, row = c % width, c // width
        near = [
            (row + dy) * width + col + dx
            for dx in (-1, 0, 1)
            for dy in (-1, 0, 1)
            if 0 <= col + dx < width and 0 <= row + dy < height
        ]
        cand.append(rng.permutation(near).tolist())
    nxt, _, _, stats, log = grid_step(
        width, height, cur.tolist(), cand, rng.random(n), blocked=np.flatnonzero(blocked), log=100_000
    )
    nxt = np.array(nxt)
    assert len(set(nxt.tolist())) == n  # no two robots in one cell
    assert not blocked[nxt].any()
    pos = {c: i for i, c in enumerate(cur.tolist())}
    for i in range(n):
        j = pos.get(int(nxt[i]))
        assert j is None or j == i or nxt[j] != cur[i]  # no swap
    assert len(log) == stats[STAT_MESSAGES]
    cols, rows = cur % width, cur // width
    cheb = np.maximum(abs(cols[log[:, 0]] - cols[log[:, 1]]), abs(rows[log[:, 0]] - rows[log[:, 1]]))
    assert (cheb <= 2).all()


def _min_distance(pos: np.ndarray) -> float:
    d = np.sqrt(((pos[:, None] - pos[None]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    return float(d.min())


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n_agents=st.integers(2, 64),
    density=st.floats(0.0, 0.3),
    size=st.tuples(st.integers(4, 14), st.integers(4, 14)),
    scored=st.booleans(),
    radius=st.sampled_from([0.3, MAX_RADIUS]),
    speed=st.sampled_from([0.5, 0.25]),
)
def test_random_proposals_behind_the_shield_never_overlap(
    seed, n_agents, density, size, scored, radius, speed
):
    run_shielded(seed, n_agents, random_map(size[0], size[1], density, seed=seed), scored, radius, speed)


def test_a_crowd_behind_the_shield_talks_only_to_its_neighbours():
    """The checks above with a team dense enough that every step sends messages."""
    grid = random_map(10, 10, 0.1, seed=3)
    assert run_shielded(3, 40, grid, scored=True, radius=0.3, speed=0.5) > 1000


def run_shielded(seed: int, n_agents: int, grid: GridMap, scored: bool, radius: float, speed: float) -> int:
    """Random proposals through the shield for 40 steps, checking every step; :return: messages sent."""
    n_agents = min(n_agents, len(grid.free_cells) // 2)
    if n_agents < 2:
        return 0
    env = mapf_v0.parallel_env(
        n_agents=n_agents, map_name=grid, max_steps=40, shield="pibt", agent_radius=radius, max_speed=speed
    )
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    state = env.shield_state
    state.log = np.zeros((20_000, 2), dtype=np.int64)
    messages = 0
    while env.agents:
        if scored:
            proposals = {a: rng.random(N_ACTIONS) for a in env.agents}
        else:
            proposals = {a: int(rng.integers(N_ACTIONS)) for a in env.agents}
        at_centre = np.abs(env.world.pos - np.floor(env.world.pos) - 0.5).max(axis=1) <= 1e-9
        _, _, _, _, infos = env.step(proposals)
        # a robot decides exactly when it stood at a cell centre; only deciders send messages
        assert [i["shield_decided"] for i in infos.values()] == at_centre.tolist()
        assert all(i["shield_decided"] or i["shield_messages"] == 0 for i in infos.values())
        assert _min_distance(env.world.pos) >= 2 * radius - 1e-9
        assert all(i["collisions"] == 0 for i in infos.values()), infos
        # every message of the step is between robots within 2 cells (their cells at the decision)
        log = state.log[: state.stats[STAT_LOGGED]]
        cells = np.stack((state.cur % state.width, state.cur // state.width), axis=1)
        assert (np.abs(cells[log[:, 0]] - cells[log[:, 1]]).max(axis=1, initial=0) <= 2).all()
        assert sum(i["shield_messages"] for i in infos.values()) == state.stats[STAT_MESSAGES] == len(log)
        messages += len(log)
        # the robots stay on the lattice of centres + multiples of max_speed, where the proof holds
        units = (env.world.pos - 0.5) / speed
        assert np.abs(units - np.round(units)).max() <= 1e-9
    return messages


def test_greedy_robot_runs_centre_to_centre_at_full_speed():
    grid = GridMap(np.zeros((6, 8), dtype=bool))
    env = mapf_v0.parallel_env(
        n_agents=1, map_name=grid, shield="pibt", scenario={"starts": [(0, 0)], "targets": [(5, 3)]}
    )
    env.reset(seed=0)
    steps, executed = 0, []
    while env.agents:
        _, _, _, _, infos = env.step({"agent_0": int(env.world.grid_moves()[0])})
        executed.append(infos["agent_0"]["executed_action"])
        steps += 1
    assert infos["agent_0"]["on_target"]
    # the expert's ties go east first: 2 east moves (2 steps each), then 3 diagonal ones (4 steps each:
    # E, N, E, N, the staircase)
    assert steps == 16 and executed == [1] * 4 + [1, 3] * 6


def test_a_robot_decides_at_the_centres_only():
    # one robot down a corridor at half a cell per step: it decides at steps 0, 2, 4, ...; alone it
    # sends nothing and asks no one to make room (chain 0)
    grid = GridMap(np.zeros((1, 6), dtype=bool))
    env = mapf_v0.parallel_env(
        n_agents=1, map_name=grid, shield="pibt", max_speed=0.5,
        scenario={"starts": [(0, 0)], "targets": [(5, 0)]},
    )  # fmt: skip
    env.reset(seed=0)
    decided, sent, chains = [], [], []
    while env.agents:
        _, _, _, _, infos = env.step({"agent_0": 1})  # east
        decided.append(infos["agent_0"]["shield_decided"])
        sent.append(infos["agent_0"]["shield_messages"])
        chains.append(infos["agent_0"]["shield_chain"])
    assert decided == [True, False] * 5  # 5 cells of 2 steps each
    assert sent == chains == [0] * 10


def test_a_push_costs_five_messages():
    # a row of 5 cells: robot 0 at cell 0 heads east for cell 3, robot 1 sits on its target, cell 1.
    # Step 0, both at a centre decide: each sends its priority to the other (1 + 1), robot 0 claims
    # cell 1 (a message to robot 1, who holds it) and asks robot 1 to make room (1), robot 1 answers
    # (1) and moves on to cell 2 while robot 0 follows: 3 + 2 messages, a chain of 1. Step 1 both are
    # half-way: no decision, no message. Step 2 the same push again.
    env = mapf_v0.parallel_env(
        n_agents=2, map_name=GridMap(np.zeros((1, 5), dtype=bool)), shield="pibt", max_speed=0.5,
        max_steps=4, scenario={"starts": [(0, 0), (1, 0)], "targets": [(3, 0), (1, 0)]},
    )  # fmt: skip
    env.reset(seed=0)
    steps = []
    for _ in range(4):
        _, _, _, _, infos = env.step({"agent_0": 1, "agent_1": 0})
        steps.append([(i["shield_decided"], i["shield_messages"], i["shield_chain"]) for i in infos.values()])
    assert steps == [[(True, 3, 1), (True, 2, 1)], [(False, 0, 0), (False, 0, 0)]] * 2
    np.testing.assert_allclose(env.world.pos[:, 0], [2.5, 3.5])


def test_scores_rank_the_moves():
    grid = GridMap(np.zeros((5, 5), dtype=bool))
    env = mapf_v0.parallel_env(
        n_agents=1, map_name=grid, shield="pibt", scenario={"starts": [(2, 2)], "targets": [(4, 4)]}
    )
    env.reset(seed=0)
    west = np.zeros(N_ACTIONS)
    west[5] = 1.0  # away from the target: the scores, not the field, decide
    for _ in range(2):
        _, _, _, _, infos = env.step({"agent_0": west})
        assert infos["agent_0"]["executed_action"] == 5
    assert env.world.pos.tolist() == [[1.5, 2.5]]
    # in the middle of a move a robot continues it, whatever it is told
    env.step({"agent_0": 3})
    _, _, _, _, infos = env.step({"agent_0": 7})
    assert infos["agent_0"]["executed_action"] == 3
    assert env.world.pos.tolist() == [[1.5, 3.5]]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"max_accel": 0.1}, r"max_accel=None .*got 0\.1"),
        ({"action_delay": 1}, r"action_delay=0, got \(1, 1\)"),
        ({"obs_noise": 0.05}, r"obs_noise=0 .*got 0\.05"),
        ({"max_speed": 0.3}, r"1 / max_speed to be an integer .*got max_speed=0\.3"),
        ({"agent_radius": 0.4}, r"agent_radius <= .*got 0\.4"),
    ],
)
def test_configurations_the_claim_does_not_cover_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        mapf_v0.parallel_env(shield="pibt", **kwargs)


def test_other_physics_refused():
    from sb3_mapf.envs.options import PhysicsOptions

    with pytest.raises(ValueError, match=r"'rigid' physics .*got model='mpe'"):
        mapf_v0.parallel_env(shield="pibt", physics=PhysicsOptions(model="mpe"))


def test_scores_need_the_pibt_shield():
    for shield in (None, "yield"):
        env = mapf_v0.parallel_env(n_agents=2, shield=shield)
        env.reset(seed=0)
        with pytest.raises(ValueError, match=r"agent_0 .*9 scores .*need shield='pibt'"):
            env.step({"agent_0": np.ones(N_ACTIONS), "agent_1": 0})
    env = mapf_v0.parallel_env(n_agents=2, shield="pibt")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"scores for agent_1 must be 9 finite numbers"):
        env.step({"agent_0": 0, "agent_1": [0.0] * 8 + [float("nan")]})
    with pytest.raises(ValueError, match=r"action for agent_0 must be an integer in \[0, 8\], got 9"):
        env.step({"agent_0": 9, "agent_1": np.ones(N_ACTIONS)})


def test_config_accepts_the_pibt_shield():
    assert EnvConfig(shield="pibt").env_kwargs()["shield"] == "pibt"


def test_a_pickled_env_continues_the_same_moves():
    """The shield's state (moves under way, priorities, tie-breaking clock) travels with the env."""
    import pickle

    env = mapf_v0.parallel_env(n_agents=12, map_name="random-32-32-10", shield="pibt")
    env.reset(seed=1)
    for _ in range(5):
        env.step(dict(zip(env.agents, env.world.grid_moves().tolist(), strict=True)))
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        acts = dict(zip(env.agents, env.world.grid_moves().tolist(), strict=True))
        a = env.step(acts)[4]
        b = copy.step(acts)[4]
        assert [i["executed_action"] for i in a.values()] == [i["executed_action"] for i in b.values()]
    assert np.array_equal(env.world.pos, copy.world.pos)
