"""Baselines side by side: train every method with the same budget and seeds, evaluate on the same episodes.

``run_benchmark(config, out_dir)`` trains each learned method once per seed with
``config.train`` (same ``total_timesteps`` in agent-steps, same vec env, same curriculum),
evaluates it with ``config.eval`` (same maps, team sizes, episode seeds for everyone) and
writes a results page: our tables (mean ± standard deviation over seeds) beside the
paper's Tables 3–4.
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from sb3_mapf.benchmark.field_page import field_page, plot_success_against_agents
from sb3_mapf.benchmark.learners import (
    PRETRAIN_KEYS,
    build_shared_learner,
    method_config,
    shared_pretraining,
    unpretrained_method,
)
from sb3_mapf.config import ExperimentConfig, save_config
from sb3_mapf.evaluation.tables import EvalResult, finite_json, format_value, markdown_table
from sb3_mapf.methods import get_method
from sb3_mapf.training.train import evaluate_with_config, method_env, method_env_kwargs, train

# method_config, shared_pretraining, ... live in sb3_mapf.benchmark.learners; named here for older imports
__all__ = [
    "BenchmarkReport",
    "PAPER_RESULTS",
    "PAPER_TOTAL_COLLISION_RATE",
    "PRETRAIN_KEYS",
    "build_shared_learner",
    "check_method_fits",
    "method_config",
    "method_dir",
    "run_benchmark",
    "shared_pretraining",
    "train_method",
    "unpretrained_method",
]

# Chen et al. 2024, Tables 3-4 (4 agents): per map, the average time to reach the target of each
# agent (simulated s) and its collision rate; the paper's total collision rate is the sum over maps.
PAPER_RESULTS = {
    "env1": ([0.203, 0.233, 0.217, 0.205], [0.00, 0.00, 0.00, 0.00]),
    "env2": ([0.305, 0.316, 0.351, 0.323], [0.00, 0.00, 0.00, 0.00]),
    "env3": ([0.410, 0.414, 0.428, 0.435], [0.07, 0.06, 0.05, 0.05]),
    "env4": ([0.512, 0.586, 0.579, 0.538], [0.09, 0.12, 0.11, 0.13]),
    "env5": ([0.615, 0.622, 0.628, 0.639], [0.18, 0.18, 0.19, 0.20]),
}
PAPER_TOTAL_COLLISION_RATE = [0.34, 0.35, 0.35, 0.38]


def method_dir(method: str) -> str:
    """The directory of a method's runs under the benchmark's out dir: its name, with a trained model's
    ``:`` and ``/`` made ``-`` (``pretrained:movingai`` -> ``pretrained-movingai``; Windows refuses ``:``)."""
    return method.replace(":", "-").replace("/", "-").replace("\\", "-")


def check_method_fits(config: ExperimentConfig, method: str) -> None:
    """Check, before any run, that a method that fixes env settings for itself
    (:func:`~sb3_mapf.training.train.method_env`: ``cs-pibt``'s shield, a trained model's guide,
    observation channels and shield) can act in the benchmark's env with them, and that a trained
    model's observations have the env's shape. Other methods pass.

    :raises ValueError: the env refuses the method's settings (e.g. the ``pibt`` shield with ``mpe``
        physics), or a model whose observation shape is not the env's, naming what it expects and what
        the env gives
    """
    from sb3_mapf.evaluation.evaluation import make_eval_env

    entry, fixed_env = get_method(method), method_env(method)
    if entry.kind != "model" and not fixed_env:
        return
    kwargs = method_env_kwargs(config, method)
    try:
        env = make_eval_env(config.eval.maps[0], int(config.eval.agents[0]), **kwargs)
    except ValueError as exc:
        fixed = ", ".join(f"env.{k} = {v!r}" for k, v in fixed_env.items())
        raise ValueError(
            f"benchmark.methods: {method} acts with {fixed}, which this env refuses: {exc}"
        ) from None
    try:
        shape = tuple(env.observation_space(env.possible_agents[0]).shape)
    finally:
        env.close()
    if entry.kind != "model":
        return
    expected = tuple(entry.make_policy(0).observation_space.shape)
    if shape != expected:
        raise ValueError(
            f"benchmark.methods: {method} expects observations of shape {expected}, the benchmark's env "
            f"gives {shape} (env.obs_extras = {list(kwargs.get('obs_extras', []))}; no training config "
            "of the model says which channels it was trained on: set the ones it was)"
        )


def train_method(config: ExperimentConfig, method: str, seed: int, run_dir: str | Path) -> Any:
    """Train one method with one seed through :func:`~sb3_mapf.training.train`; a scripted or planner
    method returns its policy without training, a trained model (``kind="model"``) the loaded model.

    :return: the trained model or the policy
    """
    entry = get_method(method)
    if not entry.needs_training:
        return entry.make_policy(seed)
    cfg = method_config(config, method, seed)
    # the benchmark owns its out dir: a new benchmark run replaces the runs of the previous one
    if entry.trainer == "config":
        return train(cfg, run_dir, overwrite=True)
    return train(cfg, run_dir, build=partial(build_shared_learner, method=method), overwrite=True)


@dataclass
class BenchmarkReport:
    """Results of a benchmark: method -> seed -> EvalResult, wall times, and the page text."""

    results: dict[str, dict[int, EvalResult]]
    wall_time_s: dict[str, list[float]]
    markdown: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    #: pictures the page shows, by their path relative to the page (written into the out dir)
    figures: dict[str, Path] = field(default_factory=dict)


def run_benchmark(config: ExperimentConfig, out_dir: str | Path, command: str = "") -> BenchmarkReport:
    """Train and evaluate ``config.benchmark.methods`` × ``config.benchmark.seeds``.

    :param config: the experiment config (``train`` is the budget of every learner)
    :param out_dir: runs go to ``out_dir/<method>/seed<k>`` (:func:`method_dir`); ``out_dir/results.json``
        holds all numbers
    :param command: the command line, quoted on the results page
    """
    for method in config.benchmark.methods:
        shared_pretraining(config, method)  # a bad pretraining option fails now, not after hours of runs
        check_method_fits(config, method)  # and a method that cannot act in this env
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    save_config(config, out / "config.yaml")
    results: dict[str, dict[int, EvalResult]] = {}
    wall: dict[str, list[float]] = {}
    eval_wall: dict[str, list[float]] = {}
    start_all = time.perf_counter()
    for method in config.benchmark.methods:
        results[method], wall[method] = {}, []
        # a policy that ignores its seed is evaluated once: that evaluation stands for every seed
        seeds = config.benchmark.seeds[:1] if get_method(method).deterministic else config.benchmark.seeds
        for seed in seeds:
            t0 = time.perf_counter()
            policy = train_method(config, method, seed, out / method_dir(method) / f"seed{seed}")
            wall[method].append(time.perf_counter() - t0)
            t1 = time.perf_counter()
            result = evaluate_with_config(policy, config, method)
            eval_wall.setdefault(method, []).append(time.perf_counter() - t1)
            result.write(out / method_dir(method) / f"seed{seed}", stem="eval")
            results[method][seed] = result
            print(f"benchmark: {method} seed {seed}: {time.perf_counter() - t0:.1f} s", flush=True)
    meta = {
        "command": command,
        "total_wall_time_s": round(time.perf_counter() - start_all, 1),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPU cores, {platform.platform()}",
        "torch_threads": _torch_threads(),
        "eval_wall_time_s": {m: [round(t, 1) for t in ts] for m, ts in eval_wall.items()},
    }
    report = BenchmarkReport(results, wall, meta=meta)
    if config.benchmark.report == "field":
        name = f"{config.name}-success-vs-agents.png"
        report.figures[name] = plot_success_against_agents(config, report, out / name)
        report.markdown = field_page(config, report, figure=name, header=run_facts)
    else:
        report.markdown = results_page(config, report)
    (out / "results.json").write_text(json.dumps(_results_json(report), indent=1))
    return report


def _torch_threads() -> int:
    import torch

    return int(torch.get_num_threads())


def _mean_std(values: list[float]) -> tuple[float, float]:
    arr = np.asarray(values, dtype=float)
    return float(np.nanmean(arr)), float(np.nanstd(arr)) if len(arr) > 1 else 0.0


def _cell(values: list[float], unit: str) -> str:
    mean, std = _mean_std(values)
    if len(values) == 1:
        return format_value(mean, unit)
    return f"{format_value(mean, unit)} ± {format_value(std, unit)}"


def _metric_table(
    config: ExperimentConfig, report: BenchmarkReport, n: int, value: Any, unit: str, total: Any = None
) -> str:
    maps = list(config.eval.maps)
    header = ["method", *maps] + (["total"] if total is not None else [])
    rows = []
    for method, by_seed in report.results.items():
        row = [get_method(method).label]
        for map_name in maps:
            row.append(_cell([value(r.get(map_name, n)) for r in by_seed.values()], unit))
        if total is not None:
            row.append(_cell([total(r, n) for r in by_seed.values()], unit))
        rows.append(row)
    return markdown_table(header, rows)


def _paper_tables() -> str:
    agents = [f"agent {i + 1}" for i in range(4)]
    times = {m: time for m, (time, _) in PAPER_RESULTS.items()}
    collisions = {**{m: rate for m, (_, rate) in PAPER_RESULTS.items()}, "total": PAPER_TOTAL_COLLISION_RATE}
    t3 = markdown_table(
        ["map", *agents, "mean"],
        ([m, *(f"{v:.3f}" for v in vals), f"{np.mean(vals):.3f}"] for m, vals in times.items()),
    )
    t4 = markdown_table(
        ["map", *agents, "mean"],
        (
            [m, *(f"{100 * v:.0f} %" for v in vals), f"{100 * np.mean(vals):.1f} %"]
            for m, vals in collisions.items()
        ),
    )
    return (
        "Paper, Table 3 (average time to reach the target, simulated s, 4 agents):\n\n"
        + t3
        + "\n\nPaper, Table 4 (collision rate, 4 agents; total = sum over maps):\n\n"
        + t4
        + "\n\nThe paper equates success with no collision: worst total 38 % → 62 % success, against 25.9 % "
        "for model-free MASAC and 37.1 % for MAMBPO as it quotes them.\n"
    )


def run_facts(config: ExperimentConfig, report: BenchmarkReport) -> list[str]:
    """The lines of a results page that say how the run was made (command, budget, seeds, machine)."""
    seeds = config.benchmark.seeds
    learned = [m for m in report.wall_time_s if get_method(m).needs_training]
    # the link is relative to docs/results/, where the project's results pages live
    lines = [
        "Generated by `sb3-mapf benchmark`; every number below comes from the run recorded here "
        "(regenerating it and the other results pages: [BENCHMARK.md](../BENCHMARK.md)).",
        "",
        f"- Command: `{report.meta.get('command') or 'sb3-mapf benchmark'}`",
    ]
    if learned:
        lines.append(
            f"- Budget per learned method and seed: {config.train.total_timesteps:,} agent-steps "
            f"(= {config.train.total_timesteps // config.env.n_agents:,} env steps of "
            f"{config.env.n_agents} agents), {config.train.n_envs} env copies, curriculum "
            + (
                " → ".join(f"{s.map_name} ({s.episodes} ep.)" for s in config.curriculum.stages)
                if config.curriculum.enabled
                else f"off (map {config.env.map_name})"
            )
        )
    lines += [
        f"- Seeds: {', '.join(map(str, seeds))} (mean ± standard deviation over seeds; "
        "a method that ignores its seed is evaluated once)",
        f"- Evaluation: {config.eval.episodes} episodes per map, seeds {config.eval.seed}…"
        f"{config.eval.seed + config.eval.episodes - 1} (identical starts and targets for every method), "
        f"teams of {', '.join(map(str, config.eval.agents))} agents, deterministic actors",
        f"- Machine: {report.meta.get('machine', '?')}; total wall time "
        f"{report.meta.get('total_wall_time_s', 0):.0f} s",
        "",
    ]
    pretrained = [m for m in learned if get_method(m).pretrained]
    for method in pretrained:
        spec = shared_pretraining(config, method) or {}
        lines.append(
            f"- {get_method(method).label}: before learning, {spec['bc_pretrain_steps']} gradient steps of "
            f"behaviour cloning on {spec['bc_source']} labels, batches of {spec['bc_batch_size']} "
            f"agent-states, from {spec['bc_states']:,} agent-steps of rollouts "
            f"{100 * spec['warmup_expert_prob']:.0f} % label-driven (outside the budget above)"
        )
    trained = [m for m in report.results if get_method(m).kind == "model"]
    for method in trained:
        lines.append(f"- {get_method(method).label}: {_model_source(method)}")
    if pretrained or trained:
        lines.append("")
    if learned:
        lines += [
            "Training wall time per seed (s): "
            + ", ".join(f"{m} {np.mean(report.wall_time_s[m]):.0f}" for m in learned),
            "",
        ]
    evals = report.meta.get("eval_wall_time_s") or {}
    if evals:
        lines += [
            "Evaluation wall time per seed (s): "
            + ", ".join(f"{m} {np.mean(t):.0f}" for m, t in evals.items()),
            "",
        ]
    return lines


def _model_source(method: str) -> str:
    """What a trained model of the page is: the file it was loaded from and how it acts."""
    from sb3_mapf import models

    acts = (
        "a trained model loaded, not trained here; decentralized: one batched forward of the shared actor "
        "per step, each agent from its own observation"
    )
    shield = method_env(method).get("shield")
    if shield == "pibt":
        acts += (
            ", its 9 outputs ranking the agent's moves for the pibt shield (PIBT among the robots within "
            "2 cells, with messages)"
        )
    elif shield is not None:
        acts += f", its actions through the {shield} shield"
    if models.is_pretrained(method):
        entry = models.get(method[len(models.PREFIX) :])
        return f"{acts} (the shipped `sb3_mapf/models/{entry.file}`, SHA-256 `{entry.sha256[:12]}…`)"
    return f"{acts} (`{method}`)"


def results_page(config: ExperimentConfig, report: BenchmarkReport) -> str:
    """The Markdown results page in the paper's form (``docs/results/RESULTS.md``)."""
    lines = ["# Results: baselines side by side", "", *run_facts(config, report)]
    for n in config.eval.agents:
        lines += [
            f"## {n} agents",
            "",
            "Success rate (all agents on target at the end, no collision):",
            "",
            _metric_table(config, report, n, lambda m: m.aggregates["success_rate"], "%"),
            "",
            "Collision rate per agent (Table 4; mean over agents; total = sum over maps, as in the paper):",
            "",
            _metric_table(
                config,
                report,
                n,
                lambda m: m.aggregates["agent_collision_rate"],
                "%",
                total=lambda r, k: float(np.mean(r.collision_totals(k))),
            ),
            "",
            "Average time to reach the target (Table 3; simulated s, mean over agents; "
            "agents that never arrive count with the time limit):",
            "",
            _metric_table(config, report, n, lambda m: m.aggregates["mean_time"], "s"),
            "",
            "Mean time / A* lower bound (each agent alone on its shortest path at full speed):",
            "",
            _metric_table(config, report, n, lambda m: m.aggregates["ratio_to_lower_bound"], "x"),
            "",
            "Share of agents on target at the end:",
            "",
            _metric_table(config, report, n, lambda m: m.aggregates["on_target_share"], "%"),
            "",
        ]
    lines += ["## The paper's numbers", "", _paper_tables()]
    return "\n".join(lines)


def _results_json(report: BenchmarkReport) -> dict[str, Any]:
    return finite_json(
        {
            "meta": report.meta,
            "wall_time_s": report.wall_time_s,
            "results": {
                method: {str(seed): [m.to_dict() for m in r.metrics] for seed, r in by_seed.items()}
                for method, by_seed in report.results.items()
            },
        }
    )
