"""The paper's Tables 3-4 beside ours, from finished training runs (``docs/results/PAPER.md``).

A run of ``configs/paper.yaml`` (``sb3-mapf train``) leaves in its run directory the evaluation per
agent (``eval_per_agent.csv``: time to target and collision rate of agent 1..N on every map and team
size), the summary (``eval_summary.csv``: success, on-target share), the training log
(``progress.csv``: critic loss per agent, mean episode reward, curriculum episodes) and
``train_info.json`` (agent-steps, wall time, episodes played). This module reads several such runs
(one per seed) and writes the page: per map and agent, the paper's numbers
(:data:`~sb3_mapf.benchmark.runner.PAPER_RESULTS`) next to ours as mean ± standard deviation over the
seeds, then success and on-target share per map and team size, and one figure of the training curves
of every seed (Fig. 8: critic loss per agent, Fig. 9: mean episode reward) against episodes played.

    python -m sb3_mapf.benchmark.paper_page runs/paper/s0 runs/paper/s1 --out docs/results/PAPER.md \\
        --figure docs/results/PAPER_curves.png

``--out`` writes the whole page (:func:`paper_page`: the command, the tables and the figure's link) and
keeps the old page's hand-written part (:mod:`sb3_mapf.benchmark.hand_written`); without it the
tables are printed.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_mapf.benchmark.hand_written import keep_hand_written
from sb3_mapf.benchmark.runner import PAPER_RESULTS, PAPER_TOTAL_COLLISION_RATE
from sb3_mapf.evaluation.plots import read_progress
from sb3_mapf.evaluation.tables import markdown_table
from sb3_mapf.untrusted import load_yaml

__all__ = ["PaperRun", "paper_figure", "paper_page", "paper_tables", "read_run"]

#: The paper's Tables 3-4 are for this team size.
PAPER_AGENTS = len(next(iter(PAPER_RESULTS.values()))[0])


class PaperRun:
    """What one finished run directory holds, as numbers.

    :param run_dir: the run directory of ``sb3-mapf train``
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)
        missing = [
            name
            for name in ("eval_per_agent.csv", "eval_summary.csv", "train_info.json", "progress.csv")
            if not (self.run_dir / name).is_file()
        ]
        if missing:
            raise FileNotFoundError(
                f"{self.run_dir} is not a finished training run: {', '.join(missing)} missing "
                "(sb3-mapf train writes them at the end)"
            )
        #: (map, n_agents, agent index) -> (time to target s, collision rate)
        self.per_agent: dict[tuple[str, int, int], tuple[float, float]] = {}
        for row in _csv(self.run_dir / "eval_per_agent.csv"):
            agent = int(row["agent"].rsplit("_", 1)[-1])
            key = (row["map"], int(row["n_agents"]), agent)
            self.per_agent[key] = (float(row["time_to_target"]), float(row["collision_rate"]))
        #: (map, n_agents) -> summary row (floats where numeric)
        self.summary: dict[tuple[str, int], dict[str, float]] = {}
        for row in _csv(self.run_dir / "eval_summary.csv"):
            self.summary[(row["map"], int(row["n_agents"]))] = {
                k: float(v) for k, v in row.items() if k not in ("method", "map", "n_agents")
            }
        self.info: dict[str, Any] = json.loads((self.run_dir / "train_info.json").read_text())
        self.progress = read_progress(self.run_dir)
        config_path = self.run_dir / "config.yaml"
        #: the run's saved config (empty for a run dir without one)
        self.config: dict[str, Any] = (
            load_yaml(config_path.read_text(), str(config_path)) or {} if config_path.is_file() else {}
        )

    @property
    def stage_ends(self) -> list[int]:
        """Episodes played at each curriculum map change (``[1000, 2000, 3000, 4000]`` for the paper's)."""
        stages = (self.config.get("curriculum") or {}).get("stages") or []
        return [int(x) for x in np.cumsum([st.get("episodes", 0) for st in stages])[:-1]] if stages else []

    @property
    def world(self) -> str:
        """The world the run trained in: physics, guide and arrival of its config (defaults filled)."""
        env = self.config.get("env") or {}
        physics, guide, arrival = (
            env.get(k, d) for k, d in (("physics", "rigid"), ("guide", "astar"), ("arrival", "team"))
        )
        return f"physics `{physics}`, guide `{guide}`, arrival `{arrival}`"

    @property
    def maps(self) -> list[str]:
        return list(dict.fromkeys(m for m, _ in self.summary))

    @property
    def team_sizes(self) -> list[int]:
        return sorted({n for _, n in self.summary})


def read_run(run_dir: str | Path) -> PaperRun:
    """:class:`PaperRun` of ``run_dir`` (raises ``FileNotFoundError`` naming what is missing)."""
    return PaperRun(run_dir)


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def _mean_sd(values: Sequence[float], fmt: str) -> str:
    arr = np.asarray(values, dtype=float)
    if arr.size == 1:
        return fmt.format(arr[0])
    return f"{fmt.format(arr.mean())} ± {fmt.format(arr.std(ddof=1))}"


def paper_tables(runs: Sequence[PaperRun]) -> str:
    """Tables 3 and 4 of the paper beside ours (mean ± sd over ``runs``), then success per map and K.

    :raises ValueError: when ``runs`` is empty, or a run has no evaluation of the paper's team size
    """
    if not runs:
        raise ValueError("paper_tables needs at least one run")
    k = PAPER_AGENTS
    for run in runs:
        if k not in run.team_sizes:
            raise ValueError(
                f"{run.run_dir} evaluated teams of {run.team_sizes}; Tables 3-4 need {k} agents "
                "(eval.agents in the config)"
            )
        absent = [m for m in PAPER_RESULTS if (m, k, 0) not in run.per_agent]
        if absent:
            raise ValueError(
                f"{run.run_dir} has no evaluation on {', '.join(absent)}; Tables 3-4 need "
                f"{', '.join(PAPER_RESULTS)} (eval.maps in the config)"
            )
    agents = [f"agent {i + 1}" for i in range(k)]
    header = ["map", "source", *agents, "mean"]
    t3, t4 = [], []
    for map_name, (paper_time, paper_coll) in PAPER_RESULTS.items():
        t3.append([map_name, "paper", *(f"{v:.3f}" for v in paper_time), f"{np.mean(paper_time):.3f}"])
        t4.append(
            [
                map_name,
                "paper",
                *(f"{100 * v:.0f} %" for v in paper_coll),
                f"{100 * np.mean(paper_coll):.1f} %",
            ]
        )
        times = np.array([[r.per_agent[(map_name, k, i)][0] for i in range(k)] for r in runs])
        colls = np.array([[r.per_agent[(map_name, k, i)][1] for i in range(k)] for r in runs])
        t3.append(
            [
                map_name,
                "ours",
                *(_mean_sd(times[:, i], "{:.3f}") for i in range(k)),
                _mean_sd(times.mean(1), "{:.3f}"),
            ]
        )
        t4.append(
            [
                map_name,
                "ours",
                *(_mean_sd(100 * colls[:, i], "{:.0f} %") for i in range(k)),
                _mean_sd(100 * colls.mean(1), "{:.1f} %"),
            ]
        )
    totals = np.array(
        [[sum(r.per_agent[(m, k, i)][1] for m in PAPER_RESULTS) for i in range(k)] for r in runs]
    )
    t4.append(
        [
            "total",
            "paper",
            *(f"{100 * v:.0f} %" for v in PAPER_TOTAL_COLLISION_RATE),
            f"{100 * np.mean(PAPER_TOTAL_COLLISION_RATE):.1f} %",
        ]
    )
    t4.append(
        [
            "total",
            "ours",
            *(_mean_sd(100 * totals[:, i], "{:.0f} %") for i in range(k)),
            _mean_sd(100 * totals.mean(1), "{:.1f} %"),
        ]
    )
    maps = runs[0].maps
    metric_rows = []
    for n in runs[0].team_sizes:
        for key, label in (("success_rate", "success"), ("on_target_share", "on target")):
            metric_rows.append(
                [
                    f"{n}",
                    label,
                    *(_mean_sd([100 * r.summary[(m, n)][key] for r in runs], "{:.0f} %") for m in maps),
                ]
            )
        metric_rows.append(
            [
                f"{n}",
                "time / A* bound",
                *(
                    _mean_sd([r.summary[(m, n)]["ratio_to_lower_bound"] for r in runs], "{:.2f}")
                    for m in maps
                ),
            ]
        )
    return "\n".join(
        [
            f"Table 3: average time to reach the target, simulated s, {k} agents (an agent that never "
            "arrives counts with the episode's time limit):",
            "",
            markdown_table(header, t3),
            "",
            f"Table 4: collision rate ({k} agents; share of episodes in which the agent collided; total = "
            "sum over maps, as in the paper):",
            "",
            markdown_table(header, t4),
            "",
            "Ours, every map and team size (success = all agents on target at the end and no collision):",
            "",
            markdown_table(["agents", "metric", *maps], metric_rows),
        ]
    )


def training_facts(runs: Sequence[PaperRun]) -> str:
    """One table row per run: agent-steps, episodes played, updates, wall time."""
    rows = []
    for r in runs:
        updates = r.progress.get("train/n_updates", np.array([np.nan]))
        rows.append(
            [
                r.run_dir.name,
                f"{r.info.get('num_timesteps', 0):,}",
                f"{r.info.get('curriculum', {}).get('episodes', '?')}",
                f"{int(np.nanmax(updates)) if np.isfinite(updates).any() else '?'}",
                f"{r.info.get('wall_time_s', float('nan')) / 60:.0f}",
            ]
        )
    return markdown_table(["run", "agent-steps", "episodes", "gradient updates", "wall time (min)"], rows)


def paper_figure(runs: Sequence[PaperRun], out: str | Path) -> Path:
    """One PNG: critic loss per agent (Fig. 8) and mean episode reward (Fig. 9) of every run, by episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_loss, ax_rew) = plt.subplots(1, 2, figsize=(11, 4))
    for r in runs:
        cols = r.progress
        x = cols.get("curriculum/episodes", cols.get("time/episodes"))
        for key in sorted(k for k in cols if k.startswith("train/critic_loss_agent")):
            keep = np.isfinite(x) & np.isfinite(cols[key])
            ax_loss.plot(
                x[keep], cols[key][keep], lw=0.8, label=f"{r.run_dir.name} {key.rsplit('_', 2)[-2]} {key[-1]}"
            )
        if "rollout/ep_rew_mean" in cols:
            keep = np.isfinite(x) & np.isfinite(cols["rollout/ep_rew_mean"])
            ax_rew.plot(x[keep], cols["rollout/ep_rew_mean"][keep], lw=0.8, label=r.run_dir.name)
    ax_loss.set(
        xlabel="episodes played", ylabel="critic loss", title="Critic loss per agent (cf. paper Fig. 8)"
    )
    ax_loss.set_yscale("log")
    ax_rew.set(
        xlabel="episodes played", ylabel="mean episode reward", title="Mean episode reward (cf. paper Fig. 9)"
    )
    for ax in (ax_loss, ax_rew):
        for b in runs[0].stage_ends if runs else []:
            ax.axvline(b, color="0.8", lw=0.6, zorder=0)
        ax.legend(fontsize=6)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


#: The title of the page made from the paper's configs/paper.yaml at its budget.
PAPER_TITLE = "The paper's claim, at the paper's budget"


def paper_page(
    runs: Sequence[PaperRun], command: str, figure: str | None = None, title: str = PAPER_TITLE
) -> str:
    """The generated part of the results page: title, the command that made it, the tables, the figure.

    :param runs: the finished runs (one per seed)
    :param command: the command line that writes the page, quoted at its top
    :param figure: the training-curves PNG as the page links it (relative to the page), or ``None``
    :param title: the page's heading
    """
    worlds = sorted({r.world for r in runs})
    ends = runs[0].stage_ends if runs else []
    lines = [
        f"# {title}",
        "",
        "Generated by `python -m sb3_mapf.benchmark.paper_page` from finished `sb3-mapf train` runs of "
        "`configs/paper.yaml`; every number below comes from the runs recorded here (the setting and "
        "what it shows: the notes below the tables).",
        "",
        f"- Command: `{command}`",
        f"- World: {'; '.join(worlds)}",
        "",
        training_facts(runs),
        "",
        paper_tables(runs),
        "",
    ]
    if figure is not None:
        lines += [
            f"![Critic loss per agent and mean episode reward of every seed by episodes played]({figure})",
            "",
        ]
        if ends:
            changes = ", ".join(f"{e:,}" for e in ends)
            lines += [f"(Grey lines: the curriculum's map changes, after {changes} episodes.)", ""]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    parser.add_argument(
        "runs", nargs="+", help="finished run directories of configs/paper.yaml (one per seed)"
    )
    parser.add_argument(
        "--out", help="write the results page here (its hand-written part is kept); default: print the tables"
    )
    parser.add_argument("--figure", help="write the training curves PNG here")
    parser.add_argument("--title", default=PAPER_TITLE, help="the page's heading")
    args = parser.parse_args(argv)
    try:
        runs = [read_run(d) for d in args.runs]
        text = "\n\n".join([training_facts(runs), paper_tables(runs)]) + "\n"
    except (FileNotFoundError, ValueError) as exc:
        parser.exit(2, f"error: {exc}\n")
    if args.out:
        out = Path(args.out)
        command = shlex.join(
            ["python", "-m", "sb3_mapf.benchmark.paper_page", *args.runs, "--out", args.out]
            + (["--figure", args.figure] if args.figure else [])
            + (["--title", args.title] if args.title != PAPER_TITLE else [])
        )
        # the page links its picture relative to itself, wherever the two are written
        figure = os.path.relpath(args.figure, out.parent) if args.figure else None
        old = out.read_text() if out.is_file() else None
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(keep_hand_written(paper_page(runs, command, figure, args.title), old))
        print(f"page: {out}")
    else:
        print(text)
    if args.figure:
        print(f"figure: {paper_figure(runs, args.figure)}")


if __name__ == "__main__":
    main()
