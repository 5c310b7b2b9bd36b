"""Can the actor's observation express the centralized teacher? Supervised DAgger, no RL, no critic.

The learned methods' shared actor (:class:`~sb3_mapf.maddpg.policies.SharedActor`, the recipe's
``[128, 128]`` ReLU MLP, logits out) is fitted by plain cross-entropy to the labels of a centralized
teacher (``make_env(..., teacher=...)``, ``infos[agent]["teacher_action"]``) for a few DAgger rounds:
round 0 collects teacher-driven rollouts, every later round rollouts driven by the current actor
(greedy), labelled by the teacher at the states the actor visits, added to the data set. Data are
collected on generated random maps like the benchmark's (``random-32-32-10-s<seed>``, 10 %
obstacles, never the benchmark map or its scenario file); held-out episodes use other map seeds.

Printed per teacher (and per ``--obs-extras`` setting, each a separate fit; per ``--arch`` actor,
``mlp`` or ``cnn`` of :class:`~sb3_mapf.maddpg.policies.SharedActor`, all fitted on the same
collected data with ``--rounds 1``, each with its own DAgger otherwise):

* held-out label accuracy after each round, on all held-out states and on those whose label differs
  from the yield guide's action (which the observation shows) and from "stop", beside what always
  answering the guide's action or "stop" scores on the same states, and the share of states the
  teacher labelled while re-centring the team (some robot off a cell centre: the others are told to
  wait, whatever they see);
* success (all robots on target, no collision), robots on target and robots that collided, of the
  final actor, the yield guide and the teacher on the same seeded episodes of the benchmark map
  ``random-32-32-10`` at each ``--eval-agents``; with ``--shield`` also of the actor and the teacher
  behind the yield rule as a safety shield (their actions passed through
  :meth:`~sb3_mapf.envs.world.World.yield_actions` as its proposed moves: each robot keeps its own
  move when the rule allows it, from what its 9x9 window shows, else takes the allowed move of least
  potential; still decentralized at execution, and collision-free when every robot follows it).

If accuracy is high where the label differs from the guide but success stays low, the actor
could learn the teacher and something else got in the way; if accuracy there is low even on
teacher-driven states, the observation does not hold what the labels depend on.

    python benchmarks/imitation_accuracy.py                       # pibt and lacam, K = 8..32
    python benchmarks/imitation_accuracy.py --obs-extras none cost_to_go
    python benchmarks/imitation_accuracy.py --teachers pibt-local --shield
    python benchmarks/imitation_accuracy.py --teachers pibt-local --rounds 1 --arch mlp cnn mlp:512,512,512
    python benchmarks/imitation_accuracy.py --smoke --shield      # a few seconds
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass, field

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch as th  # noqa: E402

from sb3_mapf import vec_env  # noqa: E402
from sb3_mapf.envs import mapf_v0  # noqa: E402
from sb3_mapf.envs.actions import N_ACTIONS  # noqa: E402
from sb3_mapf.envs.guides.yield_guide import yield_actions  # noqa: E402
from sb3_mapf.maddpg.policies import SharedActor  # noqa: E402
from sb3_mapf.maddpg.window_encoder import check_actor_arch  # noqa: E402
from sb3_mapf.planners.teacher import TEACHERS  # noqa: E402

STOP = 0
#: Map seeds: training episodes use 1 ..., held-out episodes 1001 ...; the evaluation map is the
#: benchmark's own (a different map from every generated one).
TRAIN_MAP_SEED, HELDOUT_MAP_SEED = 1, 1001
EVAL_MAP = "random-32-32-10"
#: The learning configs' evaluation seed and start-target range (configs/recipe.yaml ``eval``).
EVAL_SEED = 12345
RANGE = (4.0, 14.0)


class Labeller:
    """The env teacher's label of every agent at the current state, and whether it was a re-centring
    label (the teacher's ``recentre_steps`` counter moved; ``pibt-local`` never re-centres)."""

    def __init__(self) -> None:
        self._count = 0

    def reset(self, env) -> None:
        """After ``env.reset``."""
        self._count = env._teacher.recentre_steps

    def labels(self, env, infos: dict) -> tuple[np.ndarray, bool]:
        count, self._count = self._count, env._teacher.recentre_steps
        return np.array([infos[a]["teacher_action"] for a in env.possible_agents]), self._count > count


@dataclass
class Samples:
    """Labelled states: observation, teacher label, guide action, labelled while re-centring."""

    obs: list[np.ndarray] = field(default_factory=list)
    label: list[np.ndarray] = field(default_factory=list)
    guide: list[np.ndarray] = field(default_factory=list)
    recentre: list[np.ndarray] = field(default_factory=list)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return (
            np.concatenate(self.obs).astype(np.float32),
            np.concatenate(self.label),
            np.concatenate(self.guide),
            np.concatenate(self.recentre),
        )

    def __len__(self) -> int:
        return sum(len(x) for x in self.label)


def make_env(
    n: int, map_name: str, teacher: str | None, extras: tuple[str, ...], max_steps
) -> mapf_v0.MAPFParallelEnv:
    """The env of every run here: yield guide in the observation, the benchmark's start-target range
    (wrapped in the teacher when there is one)."""
    kwargs = {"obs_extras": extras} if extras else {}
    return vec_env.make_env(
        "mapf_v0",
        n_agents=n,
        map_name=map_name,
        guide="yield",
        teacher=teacher,
        start_target_range=RANGE,
        max_steps=max_steps,
        **kwargs,
    )


def greedy(actor: SharedActor, obs: dict[str, np.ndarray], agents: list[str]) -> dict[str, int]:
    with th.no_grad():
        logits = actor(th.as_tensor(np.stack([obs[a] for a in agents])))
    return dict(zip(agents, logits.argmax(-1).tolist(), strict=True))


def guide_actions(env: mapf_v0.MAPFParallelEnv, obs: dict[str, np.ndarray]) -> dict[str, int]:
    """The yield guide's action, read from the observation's one-hot (what the actor sees too)."""
    where = env.obs_layout.expert
    return {a: int(np.argmax(obs[a][where])) for a in env.agents}


def collect(
    envs: dict[int, mapf_v0.MAPFParallelEnv],
    labeller: Labeller,
    episodes: int,
    map_seed: int,
    reset_seed: int,
    actor: SharedActor | None,
    out: Samples,
) -> None:
    """Labelled states of ``episodes`` rollouts per team size, driven by the teacher (``actor=None``)
    or by the actor."""
    for n, env in envs.items():
        for ep in range(episodes):
            seed = reset_seed + 1000 * n + ep
            obs, infos = env.reset(seed=seed, options={"map_name": f"random-32-32-10-s{map_seed + ep}"})
            labeller.reset(env)
            while env.agents:
                agents = env.agents
                labels, recentring = labeller.labels(env, infos)
                out.obs.append(np.stack([obs[a] for a in agents]))
                out.label.append(labels)
                guide = guide_actions(env, obs)
                out.guide.append(np.array([guide[a] for a in agents], dtype=np.int64))
                out.recentre.append(np.full(len(agents), recentring))
                acts = (
                    dict(zip(agents, labels.tolist(), strict=True))
                    if actor is None
                    else greedy(actor, obs, agents)
                )
                obs, _, _, _, infos = env.step(acts)


def fit(
    actor: SharedActor, optimizer: th.optim.Optimizer, data: Samples, updates: int, batch: int, rng
) -> float:
    """``updates`` cross-entropy steps on minibatches of ``data``; :return: the mean loss of the last 100."""
    obs, label, _, _ = data.arrays()
    obs_t, label_t = th.as_tensor(obs), th.as_tensor(label)
    losses = []
    for _ in range(updates):
        idx = th.as_tensor(rng.integers(len(label), size=batch))
        loss = th.nn.functional.cross_entropy(actor(obs_t[idx]), label_t[idx])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    return float(np.mean(losses[-100:]))


def accuracy_row(actor: SharedActor, data: Samples) -> dict[str, float]:
    """Held-out accuracies of the actor, of the constant answers "guide" and "stop", the re-centring share."""
    obs, label, guide, recentre = data.arrays()
    with th.no_grad():
        pred = actor(th.as_tensor(obs)).argmax(-1).numpy()
    hard = (label != guide) & (label != STOP)

    def pct(mask: np.ndarray, of: np.ndarray) -> float:
        return 100.0 * float(of[mask].mean()) if mask.any() else float("nan")

    everything = np.ones(len(label), dtype=bool)
    return {
        "n": len(label),
        "acc": pct(everything, pred == label),
        "acc_ne_guide": pct(label != guide, pred == label),
        "acc_ne_stop": pct(label != STOP, pred == label),
        "acc_hard": pct(hard, pred == label),
        "share_hard": pct(everything, hard),
        "guide_acc": pct(everything, guide == label),
        "stop_acc": pct(everything, label == STOP),
        "acc_recentre": pct(recentre, pred == label),
        "acc_plan": pct(~recentre, pred == label),
        "recentre": pct(everything, recentre),
    }


#: Evaluated methods: "+shield" passes the method's actions through the yield rule.
METHODS = ("actor", "yield", "teacher", "actor+shield", "teacher+shield")


def evaluate(
    method: str, actor: SharedActor | None, teacher: str, n: int, episodes: int, extras, max_steps
) -> tuple[float, float, float]:
    """Success %, robots on target % and robots that collided % of ``method`` (one of
    :data:`METHODS`) on the seeded evaluation episodes (the actor's and the guide's envs have no
    teacher). Success is the project's: every robot on target before the step limit and no collision.
    A shielded method's actions are the proposals of :meth:`~sb3_mapf.envs.world.World.yield_actions`
    (the yield rule with the method's moves in place of the guide's expert moves)."""
    method, shielded = method.removesuffix("+shield"), method.endswith("+shield")
    labeller = Labeller()
    env = make_env(n, EVAL_MAP, teacher if method == "teacher" else None, extras, max_steps)
    wins, on, hit = 0, 0.0, 0.0
    for ep in range(episodes):
        obs, infos = env.reset(seed=EVAL_SEED + ep)
        if method == "teacher":
            labeller.reset(env)
        terminated = False
        while env.agents:
            agents = env.agents
            if method == "actor":
                acts = greedy(actor, obs, agents)
            elif method == "yield":
                acts = guide_actions(env, obs)
            else:
                acts = dict(zip(agents, labeller.labels(env, infos)[0].tolist(), strict=True))
            if shielded:  # every agent is in the episode until its end, in the world's order
                proposed = np.array([acts[a] for a in env.possible_agents], dtype=np.int64)
                safe = yield_actions(env.world, proposed).tolist()
                acts = dict(zip(env.possible_agents, safe, strict=True))
            obs, _, term, _, infos = env.step(acts)
            terminated = all(term.values())
        collided = [infos[a]["collisions"] > 0 for a in env.possible_agents]
        wins += terminated and not any(collided)
        on += float(np.mean([infos[a]["on_target"] for a in env.possible_agents]))
        hit += float(np.mean(collided))
    return 100.0 * wins / episodes, 100.0 * on / episodes, 100.0 * hit / episodes


def parse_arch(spec: str, net: list[int]) -> tuple[str, list[int]]:
    """``"cnn"`` -> ``("cnn", net)``; ``"mlp:512,512"`` -> ``("mlp", [512, 512])`` (hidden layers given)."""
    arch, _, widths = spec.partition(":")
    check_actor_arch(arch)
    try:
        hidden = [int(w) for w in widths.split(",")] if widths else list(net)
    except ValueError:
        raise ValueError(f"hidden layers must be comma-separated integers, got {widths!r}") from None
    return arch, hidden


def run(teacher: str, extras: tuple[str, ...], args: argparse.Namespace, seed: int, archs: list[str]) -> None:
    """DAgger for each actor of ``archs`` (:func:`parse_arch` specs); with one round they share the data."""
    if len(archs) > 1 and args.rounds > 1:  # later rounds are driven by each actor: one DAgger each
        raise ValueError("actors share their data only with --rounds 1 (round 0 is teacher-driven)")
    labeller = Labeller()
    envs = {
        n: make_env(n, f"random-32-32-10-s{TRAIN_MAP_SEED}", teacher, extras, args.max_steps)
        for n in args.agents
    }
    obs_dim = next(iter(envs.values())).observation_space("agent_0").shape[0]
    actors, optimizers, rngs = {}, {}, {}
    for spec in archs:  # each from the same seed, with the same minibatch sequence
        arch, hidden = parse_arch(spec, args.net)
        th.manual_seed(seed)
        actors[spec] = SharedActor(obs_dim, N_ACTIONS, hidden, squash=False, arch=arch)
        optimizers[spec] = th.optim.Adam(actors[spec].parameters(), lr=args.lr)
        rngs[spec] = np.random.default_rng(seed)
    train, heldout = Samples(), Samples()
    label = f"teacher {teacher}, obs extras {','.join(extras) or 'none'} ({obs_dim} values), seed {seed}"
    print(f"\n== {label}")
    print(
        "round driver   states  loss | held-out accuracy %: all  label!=guide label!=stop both"
        " (share) | always guide  always stop | plan  re-centring (share)"
    )
    for r in range(args.rounds):
        started = time.perf_counter()
        driver = None if r == 0 else actors[archs[0]]
        map_seed = TRAIN_MAP_SEED + r * args.episodes
        collect(envs, labeller, args.episodes, map_seed, 100_000 * (r + 1) + seed, driver, train)
        fresh = Samples()  # held-out states of this round's driver: the actor is judged where it goes
        collect(
            envs,
            labeller,
            args.heldout_episodes,
            HELDOUT_MAP_SEED + r * args.heldout_episodes,
            7_000_000 + 100_000 * r + seed,
            driver,
            fresh,
        )
        for name in ("obs", "label", "guide", "recentre"):
            getattr(heldout, name).extend(getattr(fresh, name))
        print(f"      collected in {time.perf_counter() - started:.0f} s", flush=True)
        for spec, actor in actors.items():
            started = time.perf_counter()
            loss = fit(actor, optimizers[spec], train, args.updates, args.batch, rngs[spec])
            a = accuracy_row(actor, fresh)
            print(
                f"{r:5d} {'teacher' if r == 0 else 'actor':7s} {len(train):7d} {loss:5.2f} |"
                f" {a['acc']:25.1f} {a['acc_ne_guide']:12.1f} {a['acc_ne_stop']:11.1f} {a['acc_hard']:4.1f}"
                f" ({a['share_hard']:4.1f}) | {a['guide_acc']:12.1f} {a['stop_acc']:12.1f} |"
                f" {a['acc_plan']:5.1f} {a['acc_recentre']:12.1f} ({a['recentre']:4.1f})"
                f"   actor {spec} ({sum(p.numel() for p in actor.parameters())} weights)"
                f" [{time.perf_counter() - started:.0f} s]",
                flush=True,
            )
            if args.eval_every_round and r < args.rounds - 1:
                figures = [
                    evaluate("actor", actor, teacher, n, args.eval_episodes, extras, args.max_steps)
                    for n in args.eval_agents
                ]
                print(
                    f"      actor {spec} after this round, success / on target %: "
                    + ", ".join(
                        f"K={n} {f[0]:.0f} / {f[1]:.1f}"
                        for n, f in zip(args.eval_agents, figures, strict=True)
                    ),
                    flush=True,
                )
    for spec, actor in actors.items():
        a = accuracy_row(actor, heldout)
        print(
            f"actor {spec}, all held-out rounds ({a['n']} states): accuracy {a['acc']:.1f} %,"
            f" label!=guide {a['acc_ne_guide']:.1f} %, label!=stop {a['acc_ne_stop']:.1f} %,"
            f" both {a['acc_hard']:.1f} % (always guide {a['guide_acc']:.1f} %)"
        )
    print(
        f"{EVAL_MAP}, {args.eval_episodes} episodes from reset seed {EVAL_SEED},"
        f" range {RANGE[0]:g}-{RANGE[1]:g} cells: success / on target / collided %"
    )
    # the actor's methods once per actor, the others (no actor) once
    methods = METHODS if args.shield else METHODS[:3]
    rows = [(m, spec) for spec in actors for m in methods if m.startswith("actor")]
    rows += [(m, None) for m in methods if not m.startswith("actor")]
    for n in args.eval_agents:
        for method, spec in rows:
            actor = None if spec is None else actors[spec]
            success, on, hit = evaluate(method, actor, teacher, n, args.eval_episodes, extras, args.max_steps)
            name = method.replace("teacher", teacher) + ("" if spec is None else f" {spec}")
            print(f"K={n:<3d} {name:>40s} {success:5.0f} / {on:5.1f} / {hit:5.1f}", flush=True)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--teachers", nargs="+", default=list(TEACHERS), choices=TEACHERS)
    parser.add_argument(
        "--obs-extras", nargs="+", default=["none"], help="settings to compare: none, or comma-joined extras"
    )
    parser.add_argument(
        "--agents", type=int, nargs="+", default=[8, 16, 32], help="team sizes of the collected rollouts"
    )
    parser.add_argument("--eval-agents", type=int, nargs="+", default=[8, 16, 32])
    parser.add_argument("--rounds", type=int, default=3, help="DAgger rounds (round 0 teacher-driven)")
    parser.add_argument("--episodes", type=int, default=6, help="training episodes per team size and round")
    parser.add_argument(
        "--heldout-episodes", type=int, default=2, help="held-out episodes per team size and round"
    )
    parser.add_argument("--updates", type=int, default=3000, help="cross-entropy steps per round")
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument(
        "--net", type=int, nargs="+", default=[128, 128], help="hidden layers (the recipe's actor)"
    )
    parser.add_argument(
        "--arch",
        nargs="+",
        default=["mlp"],
        help="actors fitted on the same data (--rounds 1; else one DAgger each): "
        "mlp or cnn, optionally with their hidden layers, e.g. mlp:512,512,512 (default: --net)",
    )
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument(
        "--eval-every-round", action="store_true", help="also evaluate the actor after each round"
    )
    parser.add_argument(
        "--max-steps", type=int, default=None, help="episode step limit (default: the env's auto)"
    )
    parser.add_argument(
        "--shield",
        action="store_true",
        help="also evaluate the actor and the teacher behind the yield rule (World.yield_actions)",
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--smoke", action="store_true", help="a tiny run (seconds) that exercises every path")
    args = parser.parse_args(argv)
    if args.smoke:
        # two rounds (or one, when asked: the shared-data path of several --arch)
        args.agents, args.eval_agents, args.rounds, args.episodes = [4], [4], min(args.rounds, 2), 1
        args.heldout_episodes, args.updates, args.eval_episodes, args.max_steps = 1, 20, 1, 20
        args.net, args.eval_every_round = [16], True
    for spec in args.arch:
        try:
            parse_arch(spec, args.net)
        except ValueError as err:
            parser.error(f"--arch {spec!r}: {err}")
    # one round is teacher-driven: every actor is fitted on the same collected data; with more
    # rounds each actor drives its own rollouts, so each gets its own DAgger
    groups = [list(args.arch)] if args.rounds == 1 else [[spec] for spec in args.arch]
    th.set_num_threads(1)
    settings = [tuple(x for x in s.split(",") if x and x != "none") for s in args.obs_extras]
    started = time.perf_counter()
    print(
        f"DAgger on generated random-32-32-10-s<seed> maps, K = {args.agents}, {args.rounds} rounds x "
        f"{args.episodes} + {args.heldout_episodes} held-out episodes per K,"
        f" {args.updates} updates per round, actors {args.arch} (hidden layers {args.net} unless given)"
    )
    for teacher in args.teachers:
        for extras in settings:
            for seed in args.seeds:
                for archs in groups:
                    run(teacher, extras, args, seed, archs)
    print(f"\ntotal {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
