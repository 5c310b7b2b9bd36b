"""Tuned reward weights vs the paper's defaults vs no expert-direction term (k3 = k4 = 0).

Every variant trains with the same config, budget and training seeds, and is scored on
the same fixed evaluation episodes (maps, team sizes, seeds, the env built with the
base config's weights) by the tuner's weight-independent score: success rate, collision
rate (per agent-episode) and mean time to target (never-arrived agents charged the time
limit). Prints one Markdown table, mean ± std over the training seeds, with each
variant's success and time as a ratio to the paper's defaults.

Example (the small run recorded in docs/TUNING.md)::

    sb3-mapf tune --config configs/quickstart.yaml --study bench --trials 6 \\
        --set train.total_timesteps=4000 --eval-episodes 20
    python benchmarks/tune_reward_weights.py --config configs/quickstart.yaml \\
        --study bench --seeds 1 2 --eval-seed 5000 --set train.total_timesteps=4000
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from sb3_mapf.config import load_config
from sb3_mapf.tuning import PAPER_REWARD_WEIGHTS, TaskMetrics, load_search_space, scalar_score
from sb3_mapf.tuning.objective import TrainingObjective


def reward_overrides(weights: dict[str, float]) -> list[str]:
    """:return: ``env.reward.<k>=<v>`` overrides for a full set of weights."""
    return [f"env.reward.{name}={value!r}" for name, value in weights.items()]


def variants(
    tuned_config: Path | None, study_name: str | None, storage: str | None
) -> dict[str, dict[str, float]]:
    """The reward weights of each compared variant, by label.

    With ``study_name``, "tuned" is the study's best trial; when that is the enqueued paper
    defaults, the best *sampled* trial is compared as well, so the table says what the
    search itself found.
    """
    out = {
        "paper defaults": dict(PAPER_REWARD_WEIGHTS),
        "no expert term (k3=k4=0)": {**PAPER_REWARD_WEIGHTS, "k3": 0.0, "k4": 0.0},
    }
    if tuned_config is not None:
        out["tuned"] = {k: float(v) for k, v in load_config(tuned_config).env.reward.model_dump().items()}
    if study_name is not None:
        import optuna
        from optuna.trial import TrialState

        from sb3_mapf.tuning import resolve_storage

        study = optuna.load_study(study_name=study_name, storage=resolve_storage(storage, study_name)[0])
        best = study.best_trial
        out[f"tuned (trial {best.number})"] = {**PAPER_REWARD_WEIGHTS, **best.params}
        sampled = [
            t for t in study.get_trials(states=(TrialState.COMPLETE,)) if not t.user_attrs.get("enqueued")
        ]
        if best.user_attrs.get("enqueued") and sampled:
            runner_up = max(sampled, key=lambda t: t.value)
            out[f"best sampled (trial {runner_up.number})"] = {**PAPER_REWARD_WEIGHTS, **runner_up.params}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, default=Path("configs/quickstart.yaml"))
    parser.add_argument("--tuned", type=Path, default=None, help="tuned config (sb3-mapf tune output)")
    parser.add_argument("--study", default=None, help="take the tuned weights from this study instead")
    parser.add_argument("--storage", default=None, help="the study's storage (default: its embedded journal)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="training seeds")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--eval-episodes", type=int, default=None, help="default: the config's eval.episodes")
    parser.add_argument("--eval-seed", type=int, default=None, help="default: the config's eval.seed")
    args = parser.parse_args()
    torch.set_num_threads(1)

    from sb3_mapf.training import train

    space = load_search_space(Path(__file__).resolve().parents[1] / "tune" / "reward_weights.yaml")
    plan = TrainingObjective(
        str(args.config),
        space,
        tuple(args.overrides),
        eval_episodes=args.eval_episodes,
        eval_seed=args.eval_seed,
    ).plan()
    results: dict[str, list[TaskMetrics]] = {}
    walls: dict[str, float] = {}
    compared = variants(args.tuned, args.study, args.storage)
    with tempfile.TemporaryDirectory() as tmp:
        for label, weights in compared.items():
            same = [other for other in results if compared[other] == weights]
            if same:  # same weights, same seeds: training is deterministic, reuse the runs
                results[label] = results[same[0]]
                print(f"{label}: same weights as {same[0]!r}, reusing its runs", flush=True)
                continue
            start = time.perf_counter()
            for seed in args.seeds:
                overrides = [*args.overrides, *reward_overrides(weights), f"train.seed={seed}"]
                config = load_config(args.config, overrides)
                config.train.progress_bar, config.train.verbose = False, 0
                config.train.loggers = [name for name in config.train.loggers if name != "stdout"]
                model = train(config, Path(tmp) / f"{label[:5]}-{seed}")
                results.setdefault(label, []).append(plan.run(model, plan.episodes))
            walls[label] = time.perf_counter() - start
            print(f"{label}: done in {walls[label]:.0f} s", flush=True)

    base = load_config(args.config, args.overrides)
    print()
    print(
        f"config {args.config}, {base.train.total_timesteps} timesteps, training seeds {args.seeds}; "
        f"evaluation: maps {list(plan.maps)}, agents {list(plan.agents)}, {plan.episodes} episodes "
        f"per map from seed {plan.seed}"
    )
    print()
    print("| reward | success | collision / agent | time (s) | score | success vs paper | time vs paper |")
    print("|---|---|---|---|---|---|---|")
    paper = results["paper defaults"]
    paper_success = np.mean([m.success_rate for m in paper])
    paper_time = np.mean([m.mean_time for m in paper])
    for label, metrics in results.items():
        s = np.array([m.success_rate for m in metrics])
        c = np.array([m.collision_rate for m in metrics])
        t = np.array([m.mean_time for m in metrics])
        score = np.array([scalar_score(m) for m in metrics])
        ratio_s = f"{s.mean() / paper_success:.2f}×" if paper_success > 0 else "n/a (paper 0)"
        ratio_t = f"{t.mean() / paper_time:.2f}×"
        print(
            f"| {label} | {s.mean():.3f} ± {s.std():.3f} | {c.mean():.3f} ± {c.std():.3f} | "
            f"{t.mean():.3f} ± {t.std():.3f} | {score.mean():.4f} | {ratio_s} | {ratio_t} |"
        )
    for label, weights in compared.items():
        print(f"\n{label}: " + ", ".join(f"{k}={v:.4g}" for k, v in weights.items()), end="")
    print()


if __name__ == "__main__":
    main()
