"""Preferences behind the ``pibt`` shield: greedy ones, a learned actor's scores, and the PIBT planner.

Usage::

    python benchmarks/shield_preferences.py --maps random-32-32-10 --agents 8 16 32 64 --episodes 100 \
        --seed 20000 --scen random-32-32-10 random-32-32-10-random-1 \
        --methods greedy pretrained:movingai pibt --out runs/shield_prefs
    python benchmarks/shield_preferences.py --table runs/shield_prefs --compare runs/shield-imitation greedy

A method is ``greedy`` (the ``astar`` expert's move under ``shield="pibt"``: that move first, the rest by
cost-to-go: CS-PIBT with greedy preferences), a model (``pretrained:NAME``, a run directory or a model
file; under the shield, its 9 scores ranked, with the guide and observation channels of the config it
was trained with), or a scripted method or planner of :data:`sb3_mapf.methods.METHODS` without a shield
(``pibt``: the centralized planner). Every method plays the same episodes
(:func:`sb3_mapf.evaluation.evaluation.episode_options`: the scenario's blocks first, then seeded
instances; ``max_steps="auto"``). Per episode it records success, sum of costs (simulated seconds,
censored at the limit), collisions, and under the shield the messages the robots sent and the decisions
they took (the env's ``shield_messages`` and ``shield_decided`` infos, summed by ``run_episode``);
``--out DIR`` writes ``DIR/<method>.json``.

``--table DIR`` prints the table of every ``*.json`` there; ``--compare A B`` adds per map and team
size the one-sided permutation test of ``benchmarks/learning_table.py`` (:func:`permutation_p`) that
A is ahead of B, over the episodes (higher success; lower sum of costs).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parent))
from learning_table import permutation_p  # noqa: E402

from sb3_mapf.evaluation.evaluation import as_policy, episode_options, make_eval_env, run_episode  # noqa: E402

GREEDY = "greedy"


def method_policy(name: str) -> tuple[Any, dict[str, Any]]:
    """The policy of method ``name`` and its env arguments (the shield among them).

    :param name: ``greedy``, a model spec, or a scripted method or planner name
    :raises ValueError: naming an unknown method
    """
    from sb3_mapf.methods import get_method, is_model_name, resolve

    if name == GREEDY:  # the registry's cs-pibt: the astar expert's move behind the pibt shield
        cs_pibt = get_method("cs-pibt")
        return cs_pibt.make_policy(0), dict(cs_pibt.env)
    if is_model_name(name) or Path(name).exists():
        from sb3_mapf import load
        from sb3_mapf.training.train import method_env

        # what the model sees (its training config's guide and channels), behind the pibt shield
        return load(name, device="cpu", acting_only=True), {**method_env(name), "shield": "pibt"}
    method = get_method(name)
    if method.kind not in ("scripted", "planner"):
        raise ValueError(
            f"method {name!r} is {method.kind!r}: give greedy, a model, or a scripted method/planner"
        )
    return resolve(method.factory)(0), {}


def run_method(
    name: str, maps: list[str], agents: list[int], episodes: int, seed: int, scen: dict[str, str]
) -> dict[str, Any]:
    """Play ``episodes`` per map and team size; :return: the per-episode figures."""
    from sb3_mapf.envs.scenario import load_scenario

    policy, env_kwargs = method_policy(name)
    env_kwargs = {**env_kwargs, "max_steps": "auto"}
    policy = as_policy(policy)
    cells = []
    for k in agents:
        for map_name in maps:
            scenario = load_scenario(scen[map_name]) if map_name in scen else None
            env = make_eval_env(map_name, k, **env_kwargs)
            rows = {"success": [], "sum_of_costs": [], "collisions": [], "messages": [], "decisions": []}
            for e in range(episodes):
                record = run_episode(env, policy, seed + e, episode_options(scenario, k, e))
                rows["success"].append(float(record.success))
                rows["sum_of_costs"].append(float(record.charged_time.sum()))
                rows["collisions"].append(int(record.collisions.sum()))
                rows["messages"].append(int(record.messages.sum()))  # empty (0) without the shield
                rows["decisions"].append(int(record.decisions.sum()))
            env.close()
            cells.append({"map": map_name, "agents": k, "shield": env_kwargs.get("shield"), **rows})
            print(f"{name} {map_name} K={k}: success {np.mean(rows['success']):.2f}", flush=True)
    return {"method": name, "seed": seed, "episodes": episodes, "cells": cells}


def _label(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name.strip("/"))


def table(directory: Path, compare: list[str] | None) -> str:
    """The markdown table of the results in ``directory`` (and the permutation tests)."""
    results = [json.loads(p.read_text()) for p in sorted(directory.glob("*.json"))]
    if not results:
        raise SystemExit(f"shield_preferences: no *.json results in {directory}")
    head = (
        "| method | shield | map | K | episodes | success | sum of costs (s) | collisions | msgs / decision |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    by = {}
    for res in results:
        for c in res["cells"]:
            by[(res["method"], c["map"], c["agents"])] = c
            msgs = sum(c["messages"]) / max(sum(c["decisions"]), 1) if c["shield"] else float("nan")
            lines.append(
                f"| {res['method']} | {c['shield'] or '–'} | {c['map']} | {c['agents']} | "
                f"{len(c['success'])} | "
                f"{100 * np.mean(c['success']):.0f} % | {np.mean(c['sum_of_costs']):.2f} | "
                f"{sum(c['collisions'])} | {'–' if np.isnan(msgs) else f'{msgs:.2f}'} |"
            )
    if compare:
        a, b = compare
        lines += ["", f"One-sided permutation tests, {a} ahead of {b} (per episode):", "",
                  "| map | K | success A / B | p (success) | sum of costs A / B | p (sum of costs) |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for (method, map_name, k), ca in by.items():
            cb = by.get((b, map_name, k))
            if method != a or cb is None:
                continue
            p_s = permutation_p(ca["success"], cb["success"], higher_is_better=True, limit=20_000)
            p_c = permutation_p(ca["sum_of_costs"], cb["sum_of_costs"], higher_is_better=False, limit=20_000)
            sa, sb = (100 * np.mean(c["success"]) for c in (ca, cb))
            soc_a, soc_b = (np.mean(c["sum_of_costs"]) for c in (ca, cb))
            lines.append(
                f"| {map_name} | {k} | {sa:.0f} % / {sb:.0f} % | {p_s:.4f} "
                f"| {soc_a:.2f} / {soc_b:.2f} | {p_c:.4f} |"
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--methods", nargs="+", default=[], help="greedy, model specs, scripted/planner names"
    )
    parser.add_argument("--maps", nargs="+", default=["random-32-32-10"])
    parser.add_argument("--agents", type=int, nargs="+", default=[8, 16, 32, 64])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=20000)
    parser.add_argument("--scen", nargs=2, action="append", default=[], metavar=("MAP", "SCEN"))
    parser.add_argument("--out", type=Path, help="write <out>/<method>.json")
    parser.add_argument("--table", type=Path, help="print the table of the results in this directory")
    parser.add_argument("--compare", nargs=2, metavar=("A", "B"), help="is method A ahead of B?")
    args = parser.parse_args()
    th.set_num_threads(1)
    if args.episodes < 1:
        raise SystemExit(f"shield_preferences: --episodes must be >= 1, got {args.episodes}")
    scen = dict(args.scen)
    for name in args.methods:
        result = run_method(name, args.maps, args.agents, args.episodes, args.seed, scen)
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
            (args.out / f"{_label(name)}.json").write_text(json.dumps(result))
    directory = args.table or args.out
    if directory is not None:
        print(table(directory, args.compare))


if __name__ == "__main__":
    main()
