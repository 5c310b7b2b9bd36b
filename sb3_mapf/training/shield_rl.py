"""RL through the ``pibt`` shield: a policy gradient over the move orderings a shared actor gives PIBT.

Behind ``shield="pibt"`` the actor's 9 scores are a Plackett-Luce distribution over orderings of the
moves (:func:`~sb3_mapf.training.shield_imitation.plackett_luce_log_prob`). Here each deciding robot
*samples* an ordering (its scores plus Gumbel noise, sorted: an exact Plackett-Luce draw, Yellott 1977),
the shield turns the team's orderings into moves, and REINFORCE (Williams 1992) raises the
log-likelihood of the orderings that were followed by less delay:

* a robot's *cost* is the env step at which it reached its target for good (on it at that step and at
  every later one), the episode's limit for a robot that never did: its share of the sum of costs;
* the return of its decision at step ``t`` is ``-max(cost - t, 0)``, the steps it still needed; its
  baseline is ``d / max_speed``, the steps of its remaining shortest path (``d`` the distance field at
  its cell; for a neighbour in the middle of a move, at the cell it enters, plus the steps left of
  the move), so the advantage is minus the *delay* still to come. Any function of the state is a
  baseline that keeps the gradient unbiased; this one removes how far the robot still is. With
  ``credit="local"`` the delay is the mean over the robot and the robots within 2 cells of it (whom PIBT
  may push for it, and who may push it). With ``baseline="value"`` a learned value of the decision's
  observation is subtracted too: in a crowd every choice is followed by delay, and what the state
  predicts of it says nothing of the choice (the same expected gradient, less noise);
* advantages are normalized per iteration, and a small Plackett-Luce imitation term of the greedy
  ordering (the cost-to-go channel's) keeps the actor near the rule it starts from.

With ``credit="own"`` a robot's return holds only its own delay and misses what its moves cost its
neighbours (PIBT's pushes); ``local`` charges it with theirs too, still what robots within message
range can know.

The actor starts from a model made for the shield (``pretrained:movingai-pibt``, the imitation of
orderings) and is saved with that model's training config, so ``sb3-mapf evaluate RUN_DIR`` runs it
behind the shield. Or, with ``init=GREEDY_INIT``, from the greedy rule itself: a fresh actor of the
``greedy_prior`` architecture (:mod:`sb3_mapf.maddpg.greedy_prior`), whose scores are the greedy
ranking's plus a learned residual that starts at zero and is bounded to the rule's ties: RL can then
only change how ``cs-pibt``'s ties are broken. Maps are generated ones.

Run: ``python -m sb3_mapf.training.shield_rl --out runs/shield-rl``.
"""

from __future__ import annotations

import argparse
import copy
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.torch_layers import create_mlp

from sb3_mapf.envs.field_kernels import field_distance
from sb3_mapf.envs.layout import obs_layout
from sb3_mapf.training.shield_imitation import greedy_orderings, plackett_luce_log_prob
from sb3_mapf.training.shield_models import greedy_prior_model, shield_env_kwargs

__all__ = [
    "BASELINES",
    "CREDITS",
    "GREEDY_INIT",
    "NEAR_CELLS",
    "RL_MAPS",
    "VALIDATION_MAPS",
    "fit_value",
    "reinforce_loss",
    "rl_rollout",
    "sample_orderings",
    "settled_steps",
    "train_shield_rl",
]

#: Generated training maps: the random family at both obstacle densities (never a benchmark instance).
RL_MAPS = ("random-32-32-10-s1", "random-32-32-20-s1", "random-32-32-20-s2", "room-32-32-8-s1")
#: Whose delay a decision is charged with: ``own`` its robot's; ``local`` the mean over its robot and the
#: robots within :data:`NEAR_CELLS` cells of it at the decision (those PIBT may push for it).
CREDITS = ("own", "local")
#: The neighbourhood of ``local`` credit (Chebyshev cells): the shield's message range.
NEAR_CELLS = 2
#: What is subtracted from a decision's return: ``path`` the robot's remaining shortest path (the delay
#: itself is the advantage); ``value`` also a learned value of its observation (an MLP regressed on
#: the delays of the previous iterations), which removes how much a crowd delays any choice.
BASELINES = ("path", "value")
#: Generated maps that pick the actor to keep: not trained on, never a benchmark instance.
VALIDATION_MAPS = ("random-32-32-20-s4", "random-32-32-10-s4")
#: ``init`` that starts from the greedy rule: a fresh ``greedy_prior`` actor
#: (:func:`~sb3_mapf.training.shield_models.greedy_prior_model`).
GREEDY_INIT = "greedy"


def sample_orderings(
    scores: np.ndarray, rng: np.random.Generator, temperature: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Plackett-Luce draws of move orderings: ``scores / temperature`` plus Gumbel noise, sorted.

    :param scores: ``(N, 9)`` the actor's scores
    :param temperature: > 0; lower is closer to the scores' own order
    :return: the perturbed scores ``(N, 9)`` float64 (what the shield ranks) and the orderings ``(N, 9)``
        int64, best first
    """
    perturbed = np.asarray(scores, dtype=np.float64) / temperature + rng.gumbel(size=np.shape(scores))
    return perturbed, np.argsort(-perturbed, axis=1, kind="stable")


def settled_steps(on_target: np.ndarray, limit: int) -> np.ndarray:
    """The step at which each robot reached its target for good.

    :param on_target: ``(T, N)`` bool, robot on its target after step ``t + 1``
    :param limit: the cost of a robot not on its target at the end (the episode's step limit)
    :return: ``(N,)`` int64: ``1 +`` the last step index it was off target (0 if never), or ``limit``
    """
    on = np.asarray(on_target, dtype=bool)
    steps, n = on.shape
    out = np.full(n, int(limit), dtype=np.int64)
    for i in range(n):
        if steps and on[-1, i]:
            off = np.flatnonzero(~on[:, i])
            out[i] = int(off[-1]) + 2 if off.size else 1
    return out


def rl_rollout(
    env: Any,
    seed: int,
    actor: th.nn.Module,
    rng: np.random.Generator,
    temperature: float = 1.0,
    sample: bool = True,
    credit: str = "own",
) -> dict[str, Any]:
    """One episode behind the shield with sampled orderings.

    :param env: a ``mapf_v0`` env with ``shield="pibt"`` and the observation the actor reads
    :param sample: ``False``: the shield ranks the actor's own scores (how it is evaluated)
    :param credit: one of :data:`CREDITS`: whose delay still to come a decision is charged with
    :return: ``obs`` ``(M, D)`` and ``orderings`` ``(M, 9)`` of the decisions, their ``advantage`` ``(M,)``
        (minus the delay still to come, in env steps), ``success`` and ``sum_of_costs`` (steps)
    """
    if credit not in CREDITS:
        raise ValueError(f"credit must be one of {list(CREDITS)}, got {credit!r}")
    obs, _ = env.reset(seed=seed)
    raw = env.unwrapped
    world, state = raw.world, raw.shield_state
    cell_index = world.tables.cell_index
    agents = list(env.possible_agents)
    rows, orders, who, when, left, near = [], [], [], [], [], []
    on_target, t, success = [], 0, False
    while env.agents:
        batch = np.stack([obs[a] for a in agents])
        deciding = np.flatnonzero(state.left == 0)
        with th.no_grad():
            scores = actor(th.as_tensor(batch)).numpy()
        if sample:
            perturbed, ordering = sample_orderings(scores, rng, temperature)
        else:
            perturbed = scores.astype(np.float64)
            ordering = np.argsort(-perturbed, axis=1, kind="stable")
        if deciding.size:
            # the cell each robot holds next (its own at a centre, the one it is entering mid-move)
            cells = np.stack([state.nxt % state.width, state.nxt // state.width], axis=1)
            rows.append(batch[deciding])
            orders.append(ordering[deciding])
            who.append(deciding)
            when.append(np.full(deciding.size, t))
            # every robot's steps to its target alone from now: what is left of its move, then its
            # shortest path at full speed (the baseline of its delay still to come)
            path = np.array([field_distance(world.field_moves[j], cell_index[r, c]) for j, (c, r) in
                             enumerate(cells)])  # fmt: skip
            left.append(state.left + path / float(raw.max_speed))
            if credit == "local":  # the robots within 2 cells (Chebyshev) of each decider, itself included
                gap = np.abs(cells[deciding, None, :] - cells[None, :, :]).max(axis=2)
                near.append(gap <= NEAR_CELLS)
        obs, _, terminated, _, infos = env.step({a: perturbed[i] for i, a in enumerate(agents)})
        t += 1
        on_target.append([bool(infos[a]["on_target"]) for a in agents])
        success = all(terminated.values())
    cost = settled_steps(np.array(on_target), int(raw.max_steps))
    advantages = []
    for k, (deciders, step) in enumerate(zip(who, when, strict=True)):
        # a robot settled for good has no delay left, whatever the step (its cost lies behind it)
        delay = np.maximum(cost - step[0], 0) - left[k]  # (N,) every robot's
        if credit == "own":
            advantages.append(-delay[deciders])
        else:
            mask = near[k]
            advantages.append(-(mask * delay[None, :]).sum(axis=1) / mask.sum(axis=1))
    return {
        "obs": np.concatenate(rows),
        "orderings": np.concatenate(orders),
        "advantage": np.concatenate(advantages),
        "success": bool(success),
        "sum_of_costs": float(cost.sum()),
    }


def reinforce_loss(
    scores: th.Tensor,
    orderings: th.Tensor,
    advantages: th.Tensor,
    greedy: th.Tensor,
    imitation_coef: float,
    temperature: float = 1.0,
) -> th.Tensor:
    """``-mean(A * log P_T(ordering)) - imitation_coef * mean(log P(greedy ordering))``.

    :param scores: ``(B, 9)`` the actor's scores
    :param orderings: ``(B, 9)`` the sampled orderings
    :param advantages: ``(B,)`` normalized advantages
    :param greedy: ``(B, 9)`` the greedy orderings (cost-to-go first) the imitation term keeps close
    :param temperature: the orderings were drawn from ``scores / temperature``
        (:func:`sample_orderings`): the policy term is the likelihood under that distribution
    """
    policy = -(advantages * plackett_luce_log_prob(scores / temperature, orderings)).mean()
    return policy - imitation_coef * plackett_luce_log_prob(scores, greedy).mean()


def fit_value(
    value: th.nn.Module, optimizer: th.optim.Optimizer, obs: np.ndarray, returns: np.ndarray,
    batch_size: int, rng: np.random.Generator,
) -> float:  # fmt: skip
    """One pass of mean-squared regression of ``value(obs)`` on ``returns``; :return: the last loss."""
    value.train(True)
    loss = th.zeros(())
    perm = rng.permutation(len(obs))
    for start in range(0, len(obs), int(batch_size)):
        idx = perm[start : start + int(batch_size)]
        target = th.as_tensor(returns[idx], dtype=th.float32)
        loss = th.nn.functional.mse_loss(value(th.as_tensor(obs[idx])).squeeze(-1), target)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    value.train(False)
    return float(loss)


def train_shield_rl(
    out_dir: str | Path,
    *,
    init: str = "pretrained:movingai-pibt",
    maps: Sequence[str] = RL_MAPS,
    team_sizes: Sequence[int] = (32, 64, 128),
    iterations: int = 30,
    episodes_per_iteration: int = 4,
    batch_size: int = 4096,
    learning_rate: float = 1e-4,
    temperature: float = 1.0,
    imitation_coef: float = 0.1,
    credit: str = "own",
    baseline: str = "path",
    validation_maps: Sequence[str] = VALIDATION_MAPS,
    validate_every: int = 0,
    validation_episodes: int = 2,
    seed: int = 0,
    time_budget: float | None = None,
    log: Callable[[str], None] = print,
) -> Any:
    """Fine-tune a shield model's actor by REINFORCE over orderings through the shield; save it.

    :param out_dir: where ``model.zip`` and ``config.yaml`` go (a run directory ``sb3_mapf.load`` reads)
    :param init: the model to start from (its training config gives the observation and the shield), or
        :data:`GREEDY_INIT`: a fresh ``greedy_prior`` actor, the greedy rule
        (:func:`~sb3_mapf.training.shield_models.greedy_prior_model`, written to ``out_dir/init``)
    :param maps: generated map names the episodes cycle through
    :param team_sizes: team sizes the episodes cycle through
    :param iterations: collect-then-update iterations
    :param episodes_per_iteration: episodes per iteration (on-policy: the data of one iteration only)
    :param batch_size: decisions per gradient step (one pass over the iteration's decisions)
    :param learning_rate: Adam's step size
    :param temperature: of the sampled orderings
    :param imitation_coef: weight of the greedy ordering's log-likelihood
    :param credit: one of :data:`CREDITS` (:func:`rl_rollout`)
    :param baseline: one of :data:`BASELINES`: ``path`` the remaining shortest path alone (in
        :func:`rl_rollout`), ``value`` that and a learned value of the decision's observation
    :param validation_maps: generated maps of the validation episodes (the same ones each time, the
        actor's own scores ranked)
    :param validate_every: every this many iterations (and before the first), validate; the actor saved
        is the one with the most validation successes, then the lowest sum of costs. ``0``: no
        validation, the last actor is saved
    :param validation_episodes: validation episodes per map and team size
    :param seed: seeds the episodes and the samples
    :param time_budget: stop after the iteration that passes this many seconds
    :param log: receives one line per iteration
    :return: the fine-tuned model (saved)
    """
    from sb3_mapf import load
    from sb3_mapf.config import load_config, save_config
    from sb3_mapf.envs import mapf_v0
    from sb3_mapf.envs.map_generators import generated_map
    from sb3_mapf.models.loading import trained_config

    for name in (*maps, *validation_maps):
        generated_map(name)  # refuses anything but a generated map's name, naming it
    if int(validate_every) < 0:
        raise ValueError(f"validate_every must be >= 0 iterations, got {validate_every!r}")
    sizes = [int(k) for k in team_sizes]
    if not maps or not sizes or min(sizes) < 1:
        raise ValueError(
            f"maps and team_sizes must be non-empty, team sizes positive: {maps!r}, {team_sizes!r}"
        )
    counts = {"iterations": iterations, "episodes_per_iteration": episodes_per_iteration,
              "batch_size": batch_size, "validation_episodes": validation_episodes}  # fmt: skip
    for label, value in counts.items():
        if int(value) < 1:
            raise ValueError(f"{label} must be >= 1, got {value!r}")
    if credit not in CREDITS:
        raise ValueError(f"credit must be one of {list(CREDITS)}, got {credit!r}")
    if not temperature > 0:
        raise ValueError(f"temperature must be > 0, got {temperature!r}")
    if baseline not in BASELINES:
        raise ValueError(f"baseline must be one of {list(BASELINES)}, got {baseline!r}")
    out = Path(out_dir)
    if init == GREEDY_INIT:
        init = str(greedy_prior_model(out / "init", maps[0], seed=seed))
    source = trained_config(init)
    if source is None:
        raise ValueError(f"{init!r} has no training config: give a model made for the pibt shield")
    config = load_config(source)
    if config.env.shield != "pibt" or "cost_to_go" not in config.env.obs_extras:
        raise ValueError(
            f"{init!r} was trained with env.shield = {config.env.shield!r}, env.obs_extras = "
            f"{list(config.env.obs_extras)}: RL through the shield needs shield 'pibt' and 'cost_to_go'"
        )
    out.mkdir(parents=True, exist_ok=True)
    th.manual_seed(seed)
    # the replay buffer is never used here: a 1-slot one keeps the load small at any team size
    model = load(init, device="cpu", acting_only=True)
    actor = model.actor
    optimizer = th.optim.Adam(actor.parameters(), lr=learning_rate)
    ctg = obs_layout(list(config.env.obs_extras)).cost_to_go
    value, value_optimizer = None, None
    if baseline == "value":
        obs_dim = int(model.observation_space.shape[0])
        value = th.nn.Sequential(*create_mlp(obs_dim, 1, [128, 128], th.nn.ReLU))
        value_optimizer = th.optim.Adam(value.parameters(), lr=1e-3)
    env_kwargs = shield_env_kwargs(config.env.obs_extras, guide=config.env.guide)
    envs: dict[tuple[str, int], Any] = {}

    def env_of(key: tuple[str, int]) -> Any:
        if key not in envs:
            envs[key] = mapf_v0.parallel_env(n_agents=key[1], map_name=key[0], **env_kwargs)
        return envs[key]

    def validate(it: int) -> tuple[int, float]:
        cells = [(m, k, e) for m in validation_maps for k in sizes for e in range(int(validation_episodes))]
        runs = [rl_rollout(env_of((m, k)), 777_000 + e, actor, rng, sample=False) for m, k, e in cells]
        wins, cost = sum(r["success"] for r in runs), float(np.mean([r["sum_of_costs"] for r in runs]))
        log(
            f"validation before iteration {it}: success {wins}/{len(runs)}, mean sum of costs "
            f"{cost:.0f} steps"
        )
        return wins, -cost

    rng = np.random.default_rng(seed)
    best = (validate(0), copy.deepcopy(actor.state_dict())) if validate_every else None
    started, episode = time.perf_counter(), 0
    for it in range(int(iterations)):
        batch: list[dict[str, Any]] = []
        for _ in range(int(episodes_per_iteration)):
            key = (maps[episode % len(maps)], sizes[(episode // len(maps)) % len(sizes)])
            batch.append(
                rl_rollout(env_of(key), seed * 100_000 + episode, actor, rng, temperature, credit=credit)
            )
            episode += 1
        obs = np.concatenate([b["obs"] for b in batch])
        orderings = np.concatenate([b["orderings"] for b in batch])
        adv = np.concatenate([b["advantage"] for b in batch])
        if value is not None:
            # minus the delay a decision's state itself predicts (a crowd delays whatever is chosen), fitted
            # on earlier iterations only; then the value learns this iteration's returns for the next
            with th.no_grad():
                predicted = value(th.as_tensor(obs)).squeeze(-1).numpy()
            fit_value(value, value_optimizer, obs, adv, int(batch_size), rng)
            adv = adv - predicted
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        greedy = greedy_orderings(obs[:, ctg])
        actor.train(True)
        perm = rng.permutation(len(obs))
        for start in range(0, len(obs), int(batch_size)):
            idx = perm[start : start + int(batch_size)]
            loss = reinforce_loss(actor(th.as_tensor(obs[idx])), th.as_tensor(orderings[idx]),
                                  th.as_tensor(adv[idx], dtype=th.float32), th.as_tensor(greedy[idx]),
                                  imitation_coef, temperature)  # fmt: skip
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        actor.train(False)
        log(
            f"iteration {it}: {episode} episodes, {len(obs)} decisions, success "
            f"{sum(b['success'] for b in batch)}/{len(batch)}, mean sum of costs "
            f"{np.mean([b['sum_of_costs'] for b in batch]):.0f} steps, {time.perf_counter() - started:.0f} s"
        )
        out_of_time = time_budget is not None and time.perf_counter() - started > time_budget
        if best is not None and ((it + 1) % int(validate_every) == 0 or out_of_time or it + 1 == iterations):
            score = validate(it + 1)
            if score > best[0]:
                best = (score, copy.deepcopy(actor.state_dict()))
        if out_of_time:
            break
    if best is not None:
        actor.load_state_dict(best[1])
        log(f"kept the actor of validation success {best[0][0]}, mean sum of costs {-best[0][1]:.0f} steps")
    for env in envs.values():
        env.close()
    model.actor_target.load_state_dict(actor.state_dict())
    model.save(out / "model.zip")
    save_config(config, out / "config.yaml")
    return model


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="run directory for model.zip and config.yaml")
    parser.add_argument(
        "--init", default="pretrained:movingai-pibt",
        help=f"the shield model to start from, or {GREEDY_INIT!r}: the greedy rule (a greedy_prior actor)",
    )  # fmt: skip
    parser.add_argument("--maps", nargs="+", default=list(RL_MAPS), help="generated map names")
    parser.add_argument("--agents", type=int, nargs="+", default=[32, 64, 128], help="team sizes")
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--episodes", type=int, default=4, help="episodes per iteration")
    parser.add_argument("--learning-rate", type=float, default=1e-4)
    parser.add_argument("--temperature", type=float, default=1.0)
    parser.add_argument("--imitation-coef", type=float, default=0.1)
    parser.add_argument(
        "--credit", choices=CREDITS, default="own", help="whose delay a decision is charged with"
    )
    parser.add_argument("--baseline", choices=BASELINES, default="path", help="what a return is set against")
    parser.add_argument("--validate-every", type=int, default=0, help="iterations; 0: keep the last actor")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-budget", type=float, default=None, help="seconds, checked per iteration")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    train_shield_rl(
        args.out, init=args.init, maps=args.maps, team_sizes=args.agents, iterations=args.iterations,
        episodes_per_iteration=args.episodes, learning_rate=args.learning_rate, temperature=args.temperature,
        imitation_coef=args.imitation_coef, credit=args.credit, baseline=args.baseline,
        validate_every=args.validate_every, seed=args.seed, time_budget=args.time_budget,
    )  # fmt: skip


if __name__ == "__main__":
    main()
