"""``mapf_v0(shield="yield")``: the env executes the given actions made safe by the yield rule."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mapf.config import EnvConfig
from sb3_mapf.envs import mapf_v0
from sb3_mapf.envs.actions import N_ACTIONS
from sb3_mapf.envs.guides.astar import expert_actions
from sb3_mapf.envs.guides.yield_guide import yield_actions
from sb3_mapf.envs.maps import random_map


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n_agents=st.integers(2, 10),
    density=st.floats(0.0, 0.3),
    size=st.tuples(st.integers(5, 10), st.integers(5, 10)),
)
def test_random_actions_behind_the_shield_never_collide(seed, n_agents, density, size):
    grid = random_map(size[0], size[1], density, seed=seed)
    if len(grid.free_cells) < 2 * n_agents + 2:
        return
    env = mapf_v0.parallel_env(n_agents=n_agents, map_name=grid, max_steps=60, shield="yield")
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    while env.agents:
        proposed = rng.integers(N_ACTIONS, size=n_agents)
        want = yield_actions(env.world, proposed)  # the state before the step, as the env shields it
        _, _, _, _, infos = env.step(dict(zip(env.agents, proposed.tolist(), strict=True)))
        assert [infos[a]["executed_action"] for a in env.possible_agents] == want.tolist()
        assert all(i["collisions"] == 0 for i in infos.values()), infos


def test_unshielded_random_actions_do_collide_on_the_same_kind_of_map():
    """The property above is the shield's doing: without it the same random actions collide."""
    grid = random_map(8, 8, 0.1, seed=0)
    env = mapf_v0.parallel_env(n_agents=8, map_name=grid, max_steps=60)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    while env.agents:
        _, _, _, _, infos = env.step({a: int(rng.integers(N_ACTIONS)) for a in env.agents})
        assert "executed_action" not in infos["agent_0"]
    assert sum(i["collisions"] for i in infos.values()) > 0


def test_shield_keeps_allowed_moves_and_matches_executing_them_by_hand():
    """The yield guide's own actions are allowed moves, so the shield executes them unchanged; and a
    shielded env follows the same trajectory as an unshielded one given the shielded actions."""
    kwargs = {"n_agents": 6, "map_name": "env2", "max_steps": 40, "guide": "yield"}
    shielded = mapf_v0.parallel_env(shield="yield", **kwargs)
    plain = mapf_v0.parallel_env(**kwargs)
    shielded.reset(seed=3)
    plain.reset(seed=3)
    rng = np.random.default_rng(3)
    while shielded.agents:
        guide = yield_actions(shielded.world, expert_actions(shielded.world))
        _, _, _, _, infos = shielded.step(dict(zip(shielded.agents, guide.tolist(), strict=True)))
        assert [infos[a]["executed_action"] for a in shielded.possible_agents] == guide.tolist()
        np.testing.assert_array_equal(shielded.world.pos, _step(plain, guide))
        if not shielded.agents:
            break
        proposed = rng.integers(N_ACTIONS, size=6)
        executed = yield_actions(shielded.world, proposed)
        shielded.step(dict(zip(shielded.agents, proposed.tolist(), strict=True)))
        np.testing.assert_array_equal(shielded.world.pos, _step(plain, executed))


def _step(env: mapf_v0.MAPFParallelEnv, actions: np.ndarray) -> np.ndarray:
    env.step(dict(zip(env.agents, actions.tolist(), strict=True)))
    return env.world.pos


def test_bad_shield_and_config():
    with pytest.raises(ValueError, match=r"shield must be None or one of \['yield', 'pibt'\], got 'orca'"):
        mapf_v0.parallel_env(shield="orca")
    assert "shield" not in EnvConfig().env_kwargs()
    assert EnvConfig(shield="yield").env_kwargs()["shield"] == "yield"
