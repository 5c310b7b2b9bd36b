"""The grid symmetries of the imitation's augmentation (:mod:`sb3_mapf.training.symmetries`): the action
permutation by hand, and observations of a turned or mirrored world."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.actions import ACTION_NAMES
from sb3_mapf.envs.layout import obs_layout
from sb3_mapf.envs.maps import GridMap
from sb3_mapf.training.symmetries import SYMMETRIES, ObsSymmetry, action_permutation, window_permutation

ROT90, MIRROR_X = SYMMETRIES[1], SYMMETRIES[4]


def _named(perm: np.ndarray) -> dict[str, str]:
    return {ACTION_NAMES[a]: ACTION_NAMES[int(perm[a])] for a in range(len(perm))}


def test_quarter_turn_moves_each_action_by_90_degrees():
    assert _named(action_permutation(ROT90)) == {
        "stop": "stop", "E": "N", "NE": "NW", "N": "W", "NW": "SW",
        "W": "S", "SW": "SE", "S": "E", "SE": "NE",
    }  # fmt: skip


def test_mirror_in_x_swaps_east_and_west():
    assert _named(action_permutation(MIRROR_X)) == {
        "stop": "stop", "E": "W", "NE": "NW", "N": "N", "NW": "NE",
        "W": "E", "SW": "SE", "S": "S", "SE": "SW",
    }  # fmt: skip


def test_the_eight_are_a_group_of_distinct_permutations():
    perms = {tuple(action_permutation(m)) for m in SYMMETRIES}
    assert len(perms) == 8
    for m in SYMMETRIES:
        w = window_permutation(m)
        assert sorted(w.tolist()) == list(range(81)) and w[40] == 40  # the agent's own cell stays


def test_other_matrices_refused():
    with pytest.raises(ValueError, match="one of the 8 matrices"):
        action_permutation(np.array([[2, 0], [0, 1]]))


def _world(blocked, starts, targets):
    env = mapf_v0.parallel_env(
        n_agents=len(starts), map_name=GridMap(blocked), obs_extras=["cost_to_go"],
        scenario={"starts": starts, "targets": targets},
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    return np.stack([obs[a] for a in env.possible_agents])


@pytest.mark.parametrize("index", range(8))
def test_observations_of_the_transformed_world(index):
    rng = np.random.default_rng(index)
    size = 12
    blocked = rng.random((size, size)) < 0.15
    free = np.argwhere(~blocked)  # (row, col)
    picks = free[rng.choice(len(free), 6, replace=False)]
    starts = [(int(c), int(r)) for r, c in picks[:3]]
    targets = [(int(c), int(r)) for r, c in picks[3:]]
    m = SYMMETRIES[index]
    centre = (size - 1) / 2.0

    def move(cell):
        x, y = m @ (np.array(cell, dtype=float) - centre) + centre
        return int(round(x)), int(round(y))

    turned = np.zeros_like(blocked)
    for r, c in np.argwhere(blocked):
        x, y = move((c, r))
        turned[y, x] = True
    layout = obs_layout(["cost_to_go"])
    before = _world(blocked, starts, targets)
    after = _world(turned, [move(s) for s in starts], [move(t) for t in targets])
    got = ObsSymmetry(m, layout).transform(before)
    for part in ("position", "target_vector", "target_distance", "rays", "neighbours",
                 "lattice_obstacles", "lattice_agents", "cost_to_go"):  # fmt: skip
        where = getattr(layout, part)
        np.testing.assert_allclose(got[:, where], after[:, where], atol=1e-5, err_msg=part)
