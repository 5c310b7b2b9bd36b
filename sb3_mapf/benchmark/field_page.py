"""The field's report of a benchmark: per map, success rate and costs against the team size K.

MAPF papers on the MovingAI benchmark (Stern et al. 2019) report, per map, the success rate of each
method as K grows, with the sum of costs against a lower bound; this page does that for every method
of a :class:`~sb3_mapf.benchmark.runner.BenchmarkReport` (``benchmark.report: field``), with one PNG of
success rate against K per map (one line per method). A trained model of ``benchmark.methods``
(``pretrained:NAME``, a model file) is a row and a line like any other, labelled ``learned (NAME)``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sb3_mapf.config import ExperimentConfig
from sb3_mapf.evaluation.metrics import MapMetrics
from sb3_mapf.evaluation.tables import format_value, markdown_table
from sb3_mapf.methods import get_method

__all__ = ["FIELD_METRICS", "field_page", "plot_success_against_agents"]

#: What the page tabulates per method and K: (aggregate key, heading, unit of format_value).
FIELD_METRICS = (
    ("success_rate", "Success rate (all agents on target at the end, no collision)", "%"),
    ("on_target_share", "Share of agents on target at the end", "%"),
    (
        "ratio_to_lower_bound",
        "Sum of costs / lower bound (each agent's time to its target, never-arrived ones charged the "
        "time limit, over each alone on its shortest path at full speed)",
        "x",
    ),
    ("makespan", "Makespan (simulated s; the last agent's time to target)", "s"),
    ("agent_collision_rate", "Agents with a collision (share of agent-episodes)", "%"),
    (
        "messages_per_decision",
        "Messages per decision (pibt shield only: the messages a deciding robot sent to robots within 2 "
        "cells; – for methods without it)",
        "",
    ),
)


def _values(report: Any, method: str, map_name: str, n: int, key: str) -> list[float]:
    """The aggregate ``key`` of every seed's evaluation of ``method`` (NaN where it was not run)."""
    out = []
    for result in report.results[method].values():
        try:
            metrics: MapMetrics = result.get(map_name, n)
        except KeyError:
            out.append(float("nan"))
            continue
        out.append(float(metrics.aggregates[key]))
    return out


def _cell(values: list[float], unit: str) -> str:
    arr = np.asarray(values, dtype=float)
    if np.isnan(arr).all():
        return "–"
    mean = float(np.nanmean(arr))
    if len(arr) == 1:
        return format_value(mean, unit)
    return f"{format_value(mean, unit)} ± {format_value(float(np.nanstd(arr)), unit)}"


def _table(config: ExperimentConfig, report: Any, map_name: str, key: str, unit: str) -> str:
    sizes = list(config.eval.agents)
    rows = [
        [get_method(method).label, *(_cell(_values(report, method, map_name, n, key), unit) for n in sizes)]
        for method in report.results
    ]
    return markdown_table(["method", *(f"K = {n}" for n in sizes)], rows)


#: The lines of trained models, in the order of ``benchmark.methods``: (marker, line style, colour).
_MODEL_STYLES = (("*", "-", "black"), ("X", "--", "dimgray"), ("P", ":", "black"))


def plot_success_against_agents(config: ExperimentConfig, report: Any, path: str | Path) -> Path:
    """One panel per map: success rate (mean over seeds) against K, one line per method.

    :param path: the PNG to write
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    maps, sizes = list(config.eval.maps), list(config.eval.agents)
    cols = min(3, len(maps))
    rows = (len(maps) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False, sharey=True)
    styles = [("o", "-"), ("s", "--"), ("^", "-."), ("D", ":"), ("v", "-"), ("P", "--"), ("X", "-.")]
    for ax, map_name in zip(axes.flat, maps, strict=False):
        models_drawn = 0
        for i, method in enumerate(report.results):
            means = [np.nanmean(_values(report, method, map_name, n, "success_rate")) * 100 for n in sizes]
            marker, line = styles[i % len(styles)]
            # methods that overlap (two planners at 100 %) stay visible: hollow, dashed, offset markers
            style: dict[str, Any] = {"marker": marker, "linestyle": line, "fillstyle": "none",
                                     "markersize": 7 - i % 3}  # fmt: skip
            if get_method(method).kind == "model":
                # a trained model is what the page is about: a heavy dark line on top, each model its own
                marker, line, color = _MODEL_STYLES[models_drawn % len(_MODEL_STYLES)]
                models_drawn += 1
                style = {"marker": marker, "linestyle": line, "color": color, "linewidth": 2.2,
                         "markersize": 10, "zorder": 5}  # fmt: skip
            ax.plot(sizes, means, label=get_method(method).label, **style)
        ax.set_title(map_name)
        ax.set_xscale("log", base=2)
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.set_xlabel("agents K")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(maps) :]:
        ax.axis("off")
    axes[0, 0].set_ylabel("success rate (%)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.tight_layout()
    fig.legend(
        handles,
        labels,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        ncol=min(3, len(labels)),
        frameon=False,
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def field_page(
    config: ExperimentConfig,
    report: Any,
    figure: str | None = None,
    header: Callable[[ExperimentConfig, Any], list[str]] | None = None,
) -> str:
    """The Markdown page: the run's facts, then per map one table per metric (methods × K).

    :param figure: relative path of the success-against-K PNG to show at the top (``None``: none)
    :param header: the lines that describe the run (command, budget, machine), shared with the paper page
    """
    lines = ["# The MovingAI benchmark: success rate against team size", ""]
    lines += header(config, report) if header is not None else []
    scen = config.eval.scenarios
    lines += [
        "Episodes: on a map with a scenario file, episode e of K agents is the file's agents e·K … e·K+K−1 "
        "(episode 0 = the field's first K agents) while the file has them; the other episodes are seeded "
        "random instances (starts and targets anywhere in one connected component). Scenario files: "
        + (", ".join(f"`{m}`: `{s}`" for m, s in scen.items()) if scen else "none (all seeded random)")
        + ".",
        "",
    ]
    if figure is not None:
        lines += [f"![success rate against K]({figure})", ""]
    for map_name in config.eval.maps:
        lines += [f"## {map_name}", ""]
        for key, heading, unit in FIELD_METRICS:
            lines += [f"{heading}:", "", _table(config, report, map_name, key, unit), ""]
    return "\n".join(lines)
