"""A shared actor made for the ``pibt`` shield: imitation of move orderings with DAgger through the shield.

Behind ``shield="pibt"`` a robot's actor does not execute its argmax: it ranks its 9 moves and PIBT
picks the best one that is free (:mod:`sb3_mapf.envs.guides.pibt_shield`). So what is learned here is
an *ordering*: the centralized teacher's next move first (a LaCAM plan of the whole team from the
cells the robots hold, :func:`~sb3_mapf.planners.solvers.solve`), then the other moves by the
cost-to-go of the cell they reach (the observation's ``cost_to_go`` channel, the shield's own greedy
rule). The loss is the Plackett-Luce negative log-likelihood of that ordering under the actor's
scores (its first term is the cross-entropy of the teacher's move), on observations turned and
mirrored by the 8 grid symmetries (:mod:`sb3_mapf.training.symmetries`).

DAgger (Ross et al. 2011): round 0 the team executes the teacher's moves under the shield; every later
round the shielded learner acts (its scores ranked by the shield), and every state where a robot
decides (at a cell centre) is labelled by the teacher and added to the data set. The actor is a
:class:`~sb3_mapf.MADDPG` model's shared actor (its critic stays untrained), saved with a
``config.yaml`` that records the shield and the observation it needs, so ``sb3-mapf evaluate RUN_DIR``
evaluates it behind the shield.

Maps are generated ones (:func:`~sb3_mapf.envs.map_generators.generated_map` names): never a
benchmark instance.

Run: ``python -m sb3_mapf.training.shield_imitation --out runs/shield-imitation``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from sb3_mapf.envs.actions import ACTION_OFFSETS
from sb3_mapf.envs.layout import REACHED_CELL, obs_layout
from sb3_mapf.training.shield_models import SHIELD_EXTRAS
from sb3_mapf.training.symmetries import SYMMETRIES, ObsSymmetry

__all__ = [
    "EXTRAS",
    "TRAIN_MAPS",
    "LacamLabeller",
    "greedy_orderings",
    "move_orderings",
    "plackett_luce_log_prob",
    "plackett_luce_loss",
    "rollout",
    "train_shield_imitation",
]

#: The observation channels the learner reads besides the paper's 279 values.
EXTRAS = SHIELD_EXTRAS
#: Generated training maps: random and room families (the maze family is left for evaluation).
TRAIN_MAPS = (
    "random-32-32-10-s1", "random-32-32-10-s2", "random-32-32-10-s3", "random-32-32-20-s1",
    "room-32-32-8-s1", "room-32-32-8-s2",
)  # fmt: skip


def move_orderings(cost_to_go: np.ndarray, first: np.ndarray) -> np.ndarray:
    """Orderings of the 9 moves, best first: ``first`` then the rest by the cost-to-go of the reached cell.

    :param cost_to_go: ``(B, 81)`` the observations' ``cost_to_go`` channel
    :param first: ``(B,)`` int actions ranked first (the teacher's)
    :return: ``(B, 9)`` int64 actions; ties of cost-to-go in action order
    """
    cost = np.asarray(cost_to_go, dtype=np.float64)[:, REACHED_CELL]
    cost[np.arange(len(cost)), np.asarray(first, dtype=np.int64)] = -np.inf
    return np.argsort(cost, axis=1, kind="stable")


def greedy_orderings(cost_to_go: np.ndarray) -> np.ndarray:
    """Orderings of the 9 moves by the cost-to-go of the reached cell alone, best first (ties in action
    order): the greedy rule's, :func:`move_orderings` without a teacher's move.

    :param cost_to_go: ``(B, 81)`` the observations' ``cost_to_go`` channel
    :return: ``(B, 9)`` int64 actions
    """
    return np.argsort(np.asarray(cost_to_go, dtype=np.float64)[:, REACHED_CELL], axis=1, kind="stable")


def plackett_luce_log_prob(scores: th.Tensor, orderings: th.Tensor) -> th.Tensor:
    """Plackett-Luce log-likelihood of each ordering under its scores.

    ``log P(order) = sum_k s[order[k]] - logsumexp(s[order[k:]])``; the term ``k = 0`` is the log
    softmax of the first move.

    :param scores: ``(B, 9)`` the actor's scores (logits)
    :param orderings: ``(B, 9)`` int64 actions, best first
    :return: ``(B,)``
    """
    ranked = scores.gather(1, orderings)
    suffix = th.logcumsumexp(ranked.flip(1), dim=1).flip(1)
    return (ranked - suffix).sum(1)


def plackett_luce_loss(scores: th.Tensor, orderings: th.Tensor) -> th.Tensor:
    """Mean Plackett-Luce negative log-likelihood of ``orderings`` under ``scores``
    (:func:`plackett_luce_log_prob`); its first term is the cross-entropy of the first move."""
    return -plackett_luce_log_prob(scores, orderings).mean()


class LacamLabeller:
    """The teacher's next move of every robot, from a LaCAM plan of the whole team.

    The robots' cells are the cells they hold when they next decide: a robot at a centre its own, a
    robot in the middle of a move the cell it enters (the shield's state). While those cells are a
    configuration of the cached plan, its next step labels them; otherwise the team is planned again
    from them. Moves are the plan's (4-connected; a wait is ``stop``).

    :param time_limit: seconds per LaCAM solve (then the solver's PIBT window)
    :param seed: the solver's tie-breaking seed
    """

    def __init__(self, time_limit: float = 1.0, seed: int = 0) -> None:
        if not time_limit > 0:
            raise ValueError(f"time_limit must be a positive number of seconds, got {time_limit!r}")
        self.time_limit = float(time_limit)
        self.seed = int(seed)
        self.plans = 0
        self.plan_seconds = 0.0
        self._cells: np.ndarray | None = None
        self._t = 0

    def reset(self) -> None:
        """Forget the plan (a new episode)."""
        self._cells, self._t = None, 0

    def labels(self, env: Any) -> np.ndarray:
        """``(N,)`` int64 the teacher's move of each robot at the env's current state.

        :param env: a ``mapf_v0`` env with ``shield="pibt"``, reset
        """
        from sb3_mapf.planners.solvers import solve

        raw = env.unwrapped
        state = raw.shield_state  # the cells the robots move into: the shield's own record of them
        if state is None:
            raise ValueError("LacamLabeller needs an env with shield='pibt'")
        world = raw.world
        cells = np.stack([state.nxt % state.width, state.nxt // state.width], axis=1)
        t = self._find(cells)
        if t is None:
            started = time.perf_counter()
            plan = solve(
                "lacam", world.grid_map, cells, world.target_cells,
                seed=self.seed + self.plans, time_limit=self.time_limit, window=32,
            )  # fmt: skip
            self.plans += 1
            self.plan_seconds += time.perf_counter() - started
            self._cells, t = plan.cells, 0
        self._t = t
        plan_cells = self._cells
        if t + 1 >= len(plan_cells):
            return np.zeros(len(cells), dtype=np.int64)
        step = plan_cells[t + 1] - plan_cells[t]
        return np.array([_ACTION_OF[(int(dx), int(dy))] for dx, dy in step], dtype=np.int64)

    def _find(self, cells: np.ndarray) -> int | None:
        if self._cells is None or self._cells.shape[1] != len(cells):
            return None
        for t in range(self._t, len(self._cells)):
            if np.array_equal(self._cells[t], cells):
                return t
        return None


_ACTION_OF = {(int(dx), int(dy)): a for a, (dx, dy) in enumerate(ACTION_OFFSETS)}


def rollout(
    env: Any,
    seed: int,
    labeller: LacamLabeller,
    actor: th.nn.Module | None,
) -> tuple[np.ndarray, np.ndarray, bool]:
    """One episode behind the shield; the states where robots decide, with the teacher's moves.

    :param env: a ``mapf_v0`` env with ``shield="pibt"`` and the ``cost_to_go`` extra
    :param seed: the reset seed
    :param labeller: the teacher
    :param actor: the learner whose scores the shield ranks; ``None``: the team executes the teacher's
        moves (ranked first, the rest by cost-to-go)
    :return: observations ``(M, obs_dim)``, the teacher's moves ``(M,)``, whether every robot arrived
    """
    obs, _ = env.reset(seed=seed)
    labeller.reset()
    agents = list(env.possible_agents)
    rows, labels = [], []
    terminated: dict[str, bool] = {}
    while env.agents:
        batch = np.stack([obs[a] for a in agents])
        deciding = env.unwrapped.shield_state.left == 0
        teacher = labeller.labels(env)
        rows.append(batch[deciding])
        labels.append(teacher[deciding])
        if actor is None:
            actions: dict[str, Any] = {a: int(teacher[i]) for i, a in enumerate(agents)}
        else:
            with th.no_grad():
                scores = actor(th.as_tensor(batch)).numpy().astype(np.float64)
            actions = {a: scores[i] for i, a in enumerate(agents)}
        obs, _, terminated, _, _ = env.step(actions)
    return np.concatenate(rows), np.concatenate(labels), bool(all(terminated.values()))


def _fit(
    actor: th.nn.Module,
    optimizer: th.optim.Optimizer,
    obs: np.ndarray,
    labels: np.ndarray,
    steps: int,
    batch_size: int,
    symmetries: list[ObsSymmetry],
    ctg: slice,
    rng: np.random.Generator,
) -> float:
    """``steps`` Plackett-Luce updates on random symmetric images of the data; :return: the last loss."""
    loss_value = float("nan")
    actor.train(True)
    for _ in range(steps):
        idx = rng.integers(0, len(obs), batch_size)
        which = rng.integers(0, len(symmetries), batch_size)
        batch = np.empty((batch_size, obs.shape[1]), dtype=np.float32)
        first = np.empty(batch_size, dtype=np.int64)
        for k, sym in enumerate(symmetries):
            sel = which == k
            batch[sel] = sym.transform(obs[idx[sel]])
            first[sel] = sym.actions[labels[idx[sel]]]
        orderings = move_orderings(batch[:, ctg], first)
        loss = plackett_luce_loss(actor(th.as_tensor(batch)), th.as_tensor(orderings))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        loss_value = loss.item()
    actor.train(False)
    return loss_value


def train_shield_imitation(
    out_dir: str | Path,
    *,
    maps: Sequence[str] = TRAIN_MAPS,
    team_sizes: Sequence[int] = (8, 16),
    rounds: int = 4,
    episodes_per_round: int = 6,
    steps_per_round: int = 2000,
    batch_size: int = 512,
    learning_rate: float = 1e-3,
    actor_net: Sequence[int] = (128, 128),
    seed: int = 0,
    time_budget: float | None = None,
    log: Callable[[str], None] = print,
) -> Any:
    """Train the shared actor by DAgger on move orderings behind the ``pibt`` shield; save it.

    :param out_dir: where ``model.zip`` and ``config.yaml`` go (a run directory ``sb3_mapf.load`` reads)
    :param maps: generated map names the episodes cycle through
    :param team_sizes: team sizes the episodes cycle through
    :param rounds: DAgger rounds (round 0: the teacher acts; then the learner)
    :param episodes_per_round: episodes collected per round
    :param steps_per_round: gradient steps after each round's collection, on all data so far
    :param batch_size: agent-states per gradient step
    :param learning_rate: Adam's step size
    :param actor_net: hidden widths of the shared actor
    :param seed: seeds the networks, the episodes, the batches and the teacher
    :param time_budget: stop collecting (and train on what there is) after this many seconds
    :param log: receives one line per round
    :return: the :class:`~sb3_mapf.MADDPG` model (saved)
    """
    from sb3_mapf.envs import mapf_v0
    from sb3_mapf.envs.map_generators import generated_map
    from sb3_mapf.training.shield_models import new_shield_model, save_shield_run, shield_env_kwargs

    if not maps:
        raise ValueError("maps must name at least one generated map")
    for name in maps:
        generated_map(name)  # refuses anything but a generated map's name, naming it
    sizes = [int(k) for k in team_sizes]
    if not sizes or min(sizes) < 1:
        raise ValueError(f"team_sizes must be positive team sizes, got {team_sizes!r}")
    for label, value in (("rounds", rounds), ("episodes_per_round", episodes_per_round)):
        if int(value) < 1:
            raise ValueError(f"{label} must be >= 1, got {value!r}")
    if int(steps_per_round) < 0 or int(batch_size) < 1:
        raise ValueError(
            f"steps_per_round must be >= 0 and batch_size >= 1, got {steps_per_round!r}, {batch_size!r}"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    th.manual_seed(seed)
    env_kwargs = shield_env_kwargs(EXTRAS)
    model, venv = new_shield_model(maps[0], sizes[0], EXTRAS, actor_net, seed, learning_rate=learning_rate,
                                   learning_starts=0)  # fmt: skip
    actor = model.actor
    optimizer = th.optim.Adam(actor.parameters(), lr=learning_rate)
    layout = obs_layout(list(EXTRAS))
    symmetries = [ObsSymmetry(m, layout) for m in SYMMETRIES]
    rng = np.random.default_rng(seed)
    labeller = LacamLabeller(seed=seed)
    envs = {}
    data_obs: list[np.ndarray] = []
    data_labels: list[np.ndarray] = []
    started = time.perf_counter()
    episode = 0
    for r in range(int(rounds)):
        wins = 0
        for _ in range(int(episodes_per_round)):
            if time_budget is not None and time.perf_counter() - started > time_budget:
                break
            key = (maps[episode % len(maps)], sizes[(episode // len(maps)) % len(sizes)])
            if key not in envs:
                envs[key] = mapf_v0.parallel_env(n_agents=key[1], map_name=key[0], **env_kwargs)
            obs, labels, won = rollout(
                envs[key], seed * 100_000 + episode, labeller, None if r == 0 else actor
            )
            data_obs.append(obs)
            data_labels.append(labels)
            wins += won
            episode += 1
        all_obs, all_labels = np.concatenate(data_obs), np.concatenate(data_labels)
        loss = _fit(actor, optimizer, all_obs, all_labels, int(steps_per_round), int(batch_size), symmetries,
                    layout.cost_to_go, rng)  # fmt: skip
        log(
            f"round {r}: {episode} episodes, {len(all_obs)} states, success {wins} of the round's, "
            f"loss {loss:.3f}, {labeller.plans} plans ({labeller.plan_seconds:.0f} s), "
            f"{time.perf_counter() - started:.0f} s"
        )
        if time_budget is not None and time.perf_counter() - started > time_budget:
            break
    model.actor_target.load_state_dict(actor.state_dict())
    save_shield_run(model, out, maps[0], sizes[0], EXTRAS, actor_net)
    venv.close()
    return model


def main(argv: Sequence[str] | None = None) -> None:
    """Command line: ``python -m sb3_mapf.training.shield_imitation --out DIR [options]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="run directory for model.zip and config.yaml")
    parser.add_argument("--maps", nargs="+", default=list(TRAIN_MAPS), help="generated map names")
    parser.add_argument("--agents", type=int, nargs="+", default=[8, 16], help="team sizes")
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--episodes", type=int, default=6, help="episodes per round")
    parser.add_argument("--steps", type=int, default=2000, help="gradient steps per round")
    parser.add_argument("--batch-size", type=int, default=512)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-budget", type=float, default=None, help="seconds of collection at most")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    train_shield_imitation(
        args.out, maps=args.maps, team_sizes=args.agents, rounds=args.rounds,
        episodes_per_round=args.episodes, steps_per_round=args.steps, batch_size=args.batch_size,
        seed=args.seed, time_budget=args.time_budget,
    )  # fmt: skip


if __name__ == "__main__":
    main()
