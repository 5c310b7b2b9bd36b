"""One evaluation path for every method: play fixed-seed episodes on the raw ParallelEnv.

A *policy* here is any callable ``obs_dict -> action_dict`` (PettingZoo style). Trained SB3
models (MADDPG/MATD3, or PPO/DQN trained through SuperSuit) are wrapped by
:func:`as_policy`; scripted policies (the A* expert, random) may also define
``reset(env, seed)``, called after every ``env.reset``. Episode ``e`` of every map is reset
with seed ``seed + e``, so every method meets exactly the same starts and targets.

With a MovingAI scenario file for a map (``scenarios={map: scen}``), the episodes of team size
``K`` are the field's instances first: episode ``e`` uses the file's agents ``e·K … e·K + K − 1``
(episode 0 is "the first K agents"), as long as the file has that many lines; the remaining
episodes are seeded random instances on the same map (:func:`episode_options`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_mapf.evaluation.metrics import EpisodeRecord
from sb3_mapf.evaluation.tables import EvalResult
from sb3_mapf.maddpg.predict import predict_actions, predict_scores

__all__ = ["Policy", "as_policy", "episode_options", "evaluate", "make_eval_env", "run_episode"]

Policy = Callable[[dict[str, np.ndarray]], dict[str, Any]]


class ModelPolicy:
    """Wraps an SB3 model: one forward pass for the whole team (decentralized: each row is one agent).

    Behind a shield that ranks moves by scores (``shield="pibt"``) a deterministic model with Discrete
    actions gives each agent's 9 scores (:func:`~sb3_mapf.maddpg.predict.predict_scores`) instead of
    their argmax, so the shield falls back on the model's second choice, not on cost-to-go, when the
    first is taken. :meth:`reset` (called after every ``env.reset``) reads which shield the env has.

    :param model: any SB3 model whose ``predict`` accepts a batch of single-agent observations
    :param deterministic: greedy actions (evaluation) or sampled/noisy ones
    """

    def __init__(self, model: Any, deterministic: bool = True) -> None:
        self.model = model
        self.deterministic = deterministic
        #: give scores instead of actions (set by :meth:`reset` from the env's shield)
        self.scores = False

    def reset(self, env: Any, seed: int) -> None:
        """Give scores from now on when ``env``'s shield takes them and the model can score its actions.

        :param env: the ``mapf_v0`` env just reset (or a wrapper of it)
        :param seed: the episode's reset seed (unused: the model acts from observations alone)
        """
        raw = env.unwrapped if hasattr(env, "unwrapped") else env
        # the shield's state says whether it ranks by scores (PibtShield.scored): one place for that fact
        scored = bool(getattr(getattr(raw, "shield_state", None), "scored", False))
        discrete = isinstance(getattr(self.model, "action_space", None), spaces.Discrete)
        self.scores = scored and discrete and self.deterministic

    def __call__(self, obs: dict[str, np.ndarray]) -> dict[str, Any]:
        if self.scores:
            return predict_scores(self.model, obs)
        return predict_actions(self.model, obs, deterministic=self.deterministic)


def as_policy(obj: Any, deterministic: bool = True) -> Policy:
    """Turn a model or a callable into a policy ``obs_dict -> action_dict``.

    :param obj: an SB3 model (anything with ``predict``) or a callable policy
    :param deterministic: passed to ``predict`` for models
    """
    if hasattr(obj, "predict"):
        return ModelPolicy(obj, deterministic)
    if callable(obj):
        return obj
    raise TypeError(f"expected an SB3 model or a callable obs_dict -> action_dict, got {type(obj).__name__}")


def make_eval_env(map_name: str, n_agents: int, **env_kwargs: Any) -> Any:
    """A raw ``mapf_v0`` ParallelEnv for evaluation, always without a centralized teacher (a ``teacher``
    of the training env's arguments is dropped, no wrapper): what is evaluated acts from its
    observations alone."""
    from sb3_mapf.envs import mapf_v0

    env_kwargs = {k: v for k, v in env_kwargs.items() if k != "teacher"}
    return mapf_v0.parallel_env(n_agents=n_agents, map_name=map_name, **env_kwargs)


def episode_options(scenario: Any, n_agents: int, episode: int) -> dict[str, Any] | None:
    """The reset options of evaluation episode ``episode`` with a scenario file (``None``: no file).

    Episode ``e`` is the file's block of agents ``e·K … e·K + K − 1`` while the file has it, else a
    seeded random instance (``{"scenario": None}``: starts and targets drawn by the env from the
    reset seed).

    :param scenario: a :class:`~sb3_mapf.envs.scenario.Scenario`, a ``.scen`` path or a shipped name
    :param n_agents: the team size ``K``
    :param episode: the episode index ``e``
    """
    if scenario is None:
        return None
    from sb3_mapf.envs.scenario import load_scenario

    blocks = len(load_scenario(scenario)) // n_agents
    if episode < blocks:
        return {"scenario": scenario, "scenario_offset": episode * n_agents}
    return {"scenario": None}


def run_episode(env: Any, policy: Policy, seed: int, options: dict[str, Any] | None = None) -> EpisodeRecord:
    """Play one episode to its end (``env.trajectory()`` then holds its positions, for pictures).

    :param env: a ``mapf_v0`` ParallelEnv
    :param policy: ``obs_dict -> action_dict``
    :param seed: the reset seed
    :param options: reset options (e.g. a scenario block, :func:`episode_options`)
    :return: the episode record; under the ``pibt`` shield with each robot's messages and decisions and
        the longest chain, summed from the infos ``shield_messages``, ``shield_decided``, ``shield_chain``
    """
    obs, infos = env.reset(seed=seed, options=options)
    reset_hook = getattr(policy, "reset", None)
    if reset_hook is not None:
        reset_hook(env, seed)
    raw = env.unwrapped if hasattr(env, "unwrapped") else env
    agents = list(env.agents)
    last = {a: dict(infos.get(a, {})) for a in agents}
    index = {a: i for i, a in enumerate(agents)}
    # the pibt shield's communication, added up over the steps where the infos carry it
    messages = np.zeros(len(agents), dtype=np.int64)
    decisions = np.zeros_like(messages)
    shielded, max_chain = False, 0
    steps = 0
    while env.agents:
        actions = policy({a: obs[a] for a in env.agents})
        obs, _rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
        for a, info in infos.items():
            last[a] = info
            if "shield_decided" in info:
                shielded = True
                messages[index[a]] += info["shield_messages"]
                decisions[index[a]] += info["shield_decided"]
                max_chain = max(max_chain, info["shield_chain"])
        if all(terminations.get(a, False) or truncations.get(a, False) for a in agents):
            break
    dt, max_speed = float(raw.dt), float(raw.max_speed)
    record = EpisodeRecord(
        map_name=_map_label(raw),
        seed=seed,
        steps=steps,
        time_limit=float(raw.max_steps) * dt,
        time_to_target=[float(last[a]["time_to_target"]) for a in agents],
        on_target=[bool(last[a]["on_target"]) for a in agents],
        collisions=[int(last[a]["collisions"]) for a in agents],
        lower_bound=[float(last[a]["shortest_path_length"]) / max_speed * dt for a in agents],
        path_length=[float(last[a].get("path_length", np.nan)) for a in agents],
        messages=messages if shielded else [],
        decisions=decisions if shielded else [],
        max_chain=max_chain,
    )
    return record


def _map_label(raw: Any) -> str:
    grid_map = getattr(raw, "grid_map", None)
    return str(getattr(grid_map, "name", "map"))


def evaluate(
    model: Any,
    maps: Sequence[str],
    n_agents: int | Sequence[int],
    episodes: int = 100,
    seed: int = 0,
    deterministic: bool = True,
    method: str | None = None,
    scenarios: Mapping[str, str | os.PathLike] | None = None,
    **env_kwargs: Any,
) -> EvalResult:
    """Evaluate a model or policy on fixed-seed episodes, per map and team size.

    :param model: an SB3 model, or a policy ``obs_dict -> action_dict`` (e.g. from
        :mod:`sb3_mapf.benchmark.scripted`)
    :param maps: map names or paths, in table order
    :param n_agents: team size(s); a shared actor trained with N agents runs with any number
    :param episodes: episodes per map and team size
    :param seed: episode ``e`` is reset with ``seed + e`` on every map
    :param deterministic: greedy actions for models
    :param method: label for the tables (default: the model's class name)
    :param scenarios: map → MovingAI scenario file (path or shipped name) whose blocks of agents are
        that map's first episodes (:func:`episode_options`); maps without one use seeded random episodes
    :param env_kwargs: further ``mapf_v0.parallel_env`` arguments (reward weights, max_steps, ...)
    :return: the metrics and the episodes
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if not maps:
        raise ValueError("maps must name at least one map")
    sizes = [n_agents] if isinstance(n_agents, int) else list(n_agents)
    if not sizes or any(int(n) < 1 for n in sizes):
        raise ValueError(f"n_agents must be positive team sizes, got {n_agents!r}")
    from sb3_mapf.envs.scenario import load_scenario

    scenarios = dict(scenarios or {})
    unknown = sorted(set(map(str, scenarios)) - set(map(str, maps)))
    if unknown:
        raise ValueError(f"scenarios name maps {unknown} that are not evaluated; maps: {list(maps)}")
    policy = as_policy(model, deterministic)
    label = method or getattr(policy, "name", None) or type(model).__name__.lower()
    groups: dict[tuple[int, str], list[EpisodeRecord]] = {}
    for n in sizes:
        for map_name in maps:
            scen = scenarios.get(str(map_name))
            scen = None if scen is None else load_scenario(scen)  # read once, not per episode
            env = make_eval_env(map_name, int(n), **env_kwargs)
            try:
                records = [
                    run_episode(env, policy, seed + e, episode_options(scen, int(n), e))
                    for e in range(episodes)
                ]
            finally:
                env.close()
            for r in records:
                r.map_name = str(map_name)
            groups[(int(n), str(map_name))] = records
    return EvalResult.from_episodes(groups, method=label)
