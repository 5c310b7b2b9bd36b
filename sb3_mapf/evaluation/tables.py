"""Evaluation results and their tables: Markdown (paper layout), CSV and JSON."""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_mapf.evaluation.metrics import AGGREGATE_METRICS, EpisodeRecord, MapMetrics, compute_map_metrics

__all__ = ["EvalResult", "format_value", "markdown_table", "table_paths"]


def format_value(value: float, unit: str) -> str:
    """Format a metric for a table: rates as percentages, ratios (``"x"``) and plain numbers (``""``) with
    2 decimals, counts (``"count"``) whole (1 decimal for a mean over seeds that is not), times with 3
    decimals; ``"–"`` for a missing or non-finite value."""
    if value is None or not np.isfinite(value):
        return "–"
    if unit == "%":
        return f"{100 * value:.1f} %"
    if unit in ("x", ""):
        return f"{value:.2f}"
    if unit == "count":
        return f"{value:.0f}" if float(value).is_integer() else f"{value:.1f}"
    return f"{value:.3f}"


def markdown_table(header: list[str], rows: Iterable[list[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


@dataclass
class EvalResult:
    """Per-map, per-team-size metrics of one method, plus the raw episodes they came from.

    :param metrics: one :class:`MapMetrics` per (team size, map), in evaluation order
    :param episodes: every episode played
    :param method: a label for tables (e.g. ``"maddpg"``)
    """

    metrics: list[MapMetrics]
    episodes: list[EpisodeRecord] = field(default_factory=list)
    method: str = "model"

    @classmethod
    def from_episodes(cls, groups: dict[tuple[int, str], list[EpisodeRecord]], method: str) -> EvalResult:
        """Build from episodes grouped by (team size, map)."""
        metrics = [compute_map_metrics(records) for records in groups.values()]
        episodes = [r for records in groups.values() for r in records]
        return cls(metrics=metrics, episodes=episodes, method=method)

    @property
    def team_sizes(self) -> list[int]:
        return sorted({m.n_agents for m in self.metrics})

    def for_team(self, n_agents: int) -> list[MapMetrics]:
        return [m for m in self.metrics if m.n_agents == n_agents]

    def get(self, map_name: str, n_agents: int) -> MapMetrics:
        for m in self.metrics:
            if m.map_name == map_name and m.n_agents == n_agents:
                return m
        raise KeyError(f"no result for map {map_name!r} with {n_agents} agents")

    def collision_totals(self, n_agents: int) -> np.ndarray:
        """Table 4's "Total" row: each agent's collision rate summed over the maps (paper convention)."""
        return np.sum([m.collision_rate for m in self.for_team(n_agents)], axis=0)

    # ------------------------------------------------------------------ Markdown

    def to_markdown(self) -> str:
        """Per team size: Table 3 (time per agent), Table 4 (collision rate per agent + total), summary."""
        parts: list[str] = []
        for n in self.team_sizes:
            rows = self.for_team(n)
            agents = [f"agent_{i}" for i in range(n)]
            parts.append(f"### {self.method}: {n} agents, average time to reach the target (s; Table 3)\n")
            parts.append(
                markdown_table(
                    ["map", *agents], ([m.map_name] + [format_value(t, "s") for t in m.time] for m in rows)
                )
            )
            parts.append(f"\n\n### {self.method}: {n} agents, collision rate (Table 4)\n")
            table4 = [[m.map_name] + [format_value(c, "%") for c in m.collision_rate] for m in rows]
            table4.append(
                ["total (sum over maps)"] + [format_value(c, "%") for c in self.collision_totals(n)]
            )
            parts.append(markdown_table(["map", *agents], table4))
            parts.append(
                f"\n\n### {self.method}: {n} agents, summary ({rows[0].episodes} episodes per map)\n"
            )
            header = ["map"] + [title for title, _ in AGGREGATE_METRICS.values()]
            parts.append(
                markdown_table(
                    header,
                    (
                        [m.map_name]
                        + [format_value(m.aggregates[k], unit) for k, (_, unit) in AGGREGATE_METRICS.items()]
                        for m in rows
                    ),
                )
            )
            parts.append("\n\n")
        return "".join(parts).rstrip() + "\n"

    # ------------------------------------------------------------------ CSV / JSON

    def per_agent_rows(self) -> list[dict[str, Any]]:
        return [
            {
                "method": self.method,
                "n_agents": m.n_agents,
                "map": m.map_name,
                "agent": f"agent_{i}",
                "time_to_target": float(m.time[i]),
                "collision_rate": float(m.collision_rate[i]),
                "on_target_rate": float(m.on_target_rate[i]),
                "lower_bound": float(m.agent_lower_bound[i]),
            }
            for m in self.metrics
            for i in range(m.n_agents)
        ]

    def summary_rows(self) -> list[dict[str, Any]]:
        return [
            {
                "method": self.method,
                "n_agents": m.n_agents,
                "map": m.map_name,
                "episodes": m.episodes,
                **m.aggregates,
            }
            for m in self.metrics
        ]

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "metrics": [m.to_dict() for m in self.metrics],
            "collision_totals": {str(n): self.collision_totals(n).tolist() for n in self.team_sizes},
            "episodes": [e.to_dict() for e in self.episodes],
        }

    def write(self, out_dir: str | Path, stem: str = "eval") -> dict[str, Path]:
        """Write the files of :func:`table_paths`: ``{stem}.md``, ``{stem}_summary.csv``,
        ``{stem}_per_agent.csv`` and ``{stem}.json``.

        :return: the paths written, by kind
        """
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = table_paths(out, stem)
        paths["markdown"].write_text(self.to_markdown())
        _write_csv(paths["summary_csv"], self.summary_rows())
        _write_csv(paths["per_agent_csv"], self.per_agent_rows())
        paths["json"].write_text(json.dumps(finite_json(self.to_dict()), indent=1))
        return paths


def table_paths(out_dir: str | Path, stem: str = "eval") -> dict[str, Path]:
    """The files :meth:`EvalResult.write` writes for ``stem`` in ``out_dir``, by kind."""
    out = Path(out_dir)
    return {
        "markdown": out / f"{stem}.md",
        "summary_csv": out / f"{stem}_summary.csv",
        "per_agent_csv": out / f"{stem}_per_agent.csv",
        "json": out / f"{stem}.json",
    }


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else [])
        writer.writeheader()
        writer.writerows(rows)


def finite_json(obj: Any) -> Any:
    """Replace non-finite floats by ``None`` so that the JSON is standard."""
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [finite_json(v) for v in obj]
    return obj
