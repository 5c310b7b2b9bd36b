"""Moving a MADDPG/MATD3 model to a vec env with another number of agents per env copy.

A growing-team curriculum (``curriculum.stages[k].n_agents``) plays, say, 8 → 16 → 32 agents per
env copy. The shared actor acts for any N; a critic may go on only when its weights fit any N
(``critic_class.any_team_size``: the k-nearest and the independent critic, not the paper's full
stack whose input is N · (obs + action)).

**The replay buffer starts empty at a team change.** A :class:`~sb3_mapf.maddpg.buffers.JointReplayBuffer`
row holds the N agents of one env copy at one time step, and the critic's neighbour selection and
the per-agent targets need all agents of that copy: a transition of 8 agents has no place in a
row of 16 without "absent agent" padding that the critics and the buffer do not have. So the old
transitions are dropped and a buffer of the same capacity (``buffer_size`` joint transitions, so
a joint transition of 2N agents takes twice the memory) fills with the new team's. Learning goes on
at once (``num_timesteps`` is past ``learning_starts``, so there is no second random warm-up); the
first updates sample the few new transitions with replacement, as SB3 does right after its warm-up.
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.noise import VectorizedActionNoise

from sb3_mapf.vec_env import get_n_agents

__all__ = ["change_team", "check_team_change"]


def check_team_change(model: Any, n_agents: int | None = None) -> None:
    """Raise unless ``model`` can go on with another number of agents per env copy.

    :param model: the model a growing-team curriculum trains
    :param n_agents: the new team size (only for the message)
    :raises ValueError: for a model outside the MADDPG family, or whose critic's input is fixed by N
        (the full stack), naming the policy and what is allowed
    """
    critic_class = getattr(type(getattr(model, "policy", None)), "critic_class", None)
    if critic_class is None:
        raise ValueError(
            f"a {type(model).__name__} model cannot change its team size during training; a growing-team "
            "curriculum (curriculum.stages[].n_agents) trains the MADDPG family (algo.name maddpg, matd3)"
        )
    if not critic_class.any_team_size:
        new = f"{n_agents} agents" if n_agents is not None else "another number of agents"
        raise ValueError(
            f"{type(model.policy).__name__} ({critic_class.__name__}) cannot train with {new} per env copy "
            f"after {model.n_agents}: its critic's input is N * (obs + action); use a policy whose critic "
            "fits any N (KNearestPolicy, IndependentPolicy)"
        )


def change_team(model: Any, venv: Any) -> None:
    """Continue ``model`` on ``venv``, whose env copies hold another number of agents.

    Sets the model's and policy's N, gives the model an empty replay buffer for the new N (see the
    module docstring) and the new env (``model.set_env``, which resets it at the next ``learn``).
    Weights, optimizer states and counters are kept.

    :param model: a :class:`~sb3_mapf.maddpg.matd3.MATD3` / ``MADDPG``
    :param venv: the vec env of the new team (:func:`sb3_mapf.make_vec_env`, same spaces)
    :raises ValueError: when the model's critic cannot train another N (the full-stack critic), naming
        the policy
    """
    n_agents = get_n_agents(venv)
    check_team_change(model, n_agents)
    if venv.num_envs % n_agents:
        raise ValueError(f"{venv.num_envs} vec-env slots is not a multiple of {n_agents} agents")
    model.policy.set_n_agents(n_agents)
    model.n_agents = n_agents
    # a new dict each: SB3 keeps the caller's, which may be shared with other models
    model.policy_kwargs = {**model.policy_kwargs, "n_agents": n_agents}
    model.replay_buffer_kwargs = {**model.replay_buffer_kwargs, "n_agents": n_agents}
    model.replay_buffer = model.replay_buffer_class(
        model.buffer_size,
        model.observation_space,
        model.action_space,
        device=model.device,
        n_envs=venv.num_envs,
        optimize_memory_usage=model.optimize_memory_usage,
        **model.replay_buffer_kwargs,
    )
    if isinstance(model.action_noise, VectorizedActionNoise):
        # SB3 vectorizes it over the slots in learn(); there is another number of slots now
        model.action_noise = model.action_noise.base_noise
    model.n_envs = venv.num_envs  # set_env requires the model's slot count to be the env's
    model.set_env(venv)
