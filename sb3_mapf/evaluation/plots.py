"""Pictures: training curves from a run's ``progress.csv`` (paper Figs. 8–9) and trajectories (Figs. 10–15).

Matplotlib runs with the non-interactive Agg backend, so this works on headless machines.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["plot_training", "read_progress", "record_episode", "render_trajectory"]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def read_progress(path: str | Path) -> dict[str, np.ndarray]:
    """The SB3 CSV log as columns of floats (``nan`` where a row has no value or a string)."""
    path = Path(path)
    if path.is_dir():
        path = path / "progress.csv"
    if not path.is_file():
        raise FileNotFoundError(f"no training log at {path}; train with the 'csv' logger (train.loggers)")
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    columns: dict[str, np.ndarray] = {}
    for key in rows[0] if rows else []:
        columns[key] = np.array([_float(r.get(key)) for r in rows])
    return columns


def _float(text: str | None) -> float:
    try:
        return float(text) if text not in (None, "") else float("nan")
    except ValueError:
        return float("nan")


def _x_axis(columns: dict[str, np.ndarray]) -> tuple[np.ndarray, str]:
    if "time/total_timesteps" in columns:
        return columns["time/total_timesteps"], "timesteps"
    n = len(next(iter(columns.values()))) if columns else 0
    return np.arange(n, dtype=float), "log row"


def _curve(ax: Any, x: np.ndarray, y: np.ndarray, label: str) -> bool:
    keep = np.isfinite(x) & np.isfinite(y)
    if not keep.any():
        return False
    ax.plot(x[keep], y[keep], label=label)
    return True


def plot_training(run_dir: str | Path, out_dir: str | Path | None = None) -> dict[str, Path]:
    """Write ``critic_loss.png`` (one curve per agent/critic, Fig. 8) and ``episode_reward.png`` (Fig. 9).

    :param run_dir: a run directory (or a ``progress.csv``)
    :param out_dir: where the PNGs go (default: the run directory)
    :return: kind -> path of the pictures written
    """
    plt = _pyplot()
    columns = read_progress(run_dir)
    run_dir = Path(run_dir)
    out = Path(out_dir) if out_dir is not None else (run_dir if run_dir.is_dir() else run_dir.parent)
    out.mkdir(parents=True, exist_ok=True)
    x, xlabel = _x_axis(columns)
    written: dict[str, Path] = {}

    # per-agent curves when the algorithm logs them (MADDPG/MATD3: train/critic_loss_agent_i), else the mean
    loss_keys = sorted(k for k in columns if "critic_loss_agent" in k) or sorted(
        k for k in columns if "critic_loss" in k
    )
    if loss_keys:
        fig, ax = plt.subplots(figsize=(6, 4))
        drawn = [_curve(ax, x, columns[k], k.split("/", 1)[-1]) for k in loss_keys]
        if any(drawn):
            ax.set(xlabel=xlabel, ylabel="critic loss", title="Critic loss (cf. paper Fig. 8)")
            ax.set_yscale("log" if all(np.nanmin(columns[k]) > 0 for k in loss_keys) else "linear")
            ax.legend(fontsize=7)
            fig.tight_layout()
            written["critic_loss"] = out / "critic_loss.png"
            fig.savefig(written["critic_loss"], dpi=120)
        plt.close(fig)

    if "rollout/ep_rew_mean" in columns:
        fig, ax = plt.subplots(figsize=(6, 4))
        if _curve(ax, x, columns["rollout/ep_rew_mean"], "mean episode reward"):
            ax.set(
                xlabel=xlabel, ylabel="mean episode reward", title="Mean episode reward (cf. paper Fig. 9)"
            )
            fig.tight_layout()  # the stage labels are placed against the final axes size
            if "curriculum/stage" in columns:
                _shade_stages(ax, x, columns["curriculum/stage"])
            written["episode_reward"] = out / "episode_reward.png"
            fig.savefig(written["episode_reward"], dpi=120)
        plt.close(fig)
    if not written:
        raise ValueError(
            f"{run_dir}: the log has no critic loss or 'rollout/ep_rew_mean' values yet; "
            f"columns present: {', '.join(sorted(columns)) or 'none'}"
        )
    return written


def _shade_stages(ax: Any, x: np.ndarray, stage: np.ndarray) -> list[Any]:
    """Alternate background bands for the curriculum stages, each labelled inside the axes.

    A label is centred on its band in a row along the top of the axes; it goes to the first row
    where it clears the labels already there, so short stages (a few log rows wide) stack instead of
    running into each other, and the y range grows so that the curve stays below the rows.

    :param ax: the axes of the reward curve (already laid out, so that text sizes are final)
    :param x: the x value of every log row
    :param stage: the ``curriculum/stage`` value of every log row
    :return: the label texts, left to right
    """
    keep = np.isfinite(x) & np.isfinite(stage)
    x, stage = x[keep], stage[keep].astype(int)
    if len(x) == 0:
        return []
    starts = [0] + [i for i in range(1, len(stage)) if stage[i] != stage[i - 1]]
    ends = [x[i] for i in starts[1:]] + [x[-1]]
    bands = [(x[i], end, stage[i]) for i, end in zip(starts, ends, strict=True)]
    renderer = ax.figure.canvas.get_renderer()
    box = ax.get_window_extent(renderer)
    to_axes = ax.transData + ax.transAxes.inverted()
    row_height, pad, gap = 0.075, 0.02, 0.01  # axes fractions
    row_ends: list[float] = []  # right edge of the last label in each row
    texts = []
    for j, (lo, hi, value) in enumerate(bands):
        if j % 2:
            ax.axvspan(lo, hi, color="0.9", zorder=0)
        label = ax.text(0.0, 0.0, f"stage {value}", transform=ax.transAxes, fontsize=7, ha="center", va="top")
        label.set_bbox(dict(boxstyle="square,pad=0.15", facecolor="white", edgecolor="none", alpha=0.8))
        width = label.get_window_extent(renderer).width / box.width
        centre = (to_axes.transform((lo, 0.0))[0] + to_axes.transform((hi, 0.0))[0]) / 2
        centre = min(max(centre, width / 2), 1.0 - width / 2)  # keep the label inside the axes
        row = next((r for r, end in enumerate(row_ends) if centre - width / 2 >= end + gap), len(row_ends))
        if row == len(row_ends):
            row_ends.append(0.0)
        row_ends[row] = centre + width / 2
        label.set_position((centre, 1.0 - pad - row * row_height))
        texts.append(label)
    # head room: the curve's top (the current upper limit) ends below the lowest row of labels
    low, high = ax.get_ylim()
    free = 1.0 - pad - len(row_ends) * row_height - gap
    ax.set_ylim(low, low + (high - low) / free)
    return texts


def record_episode(
    policy: Any, map_name: str, n_agents: int, seed: int = 0, **env_kwargs: Any
) -> tuple[Any, Any]:
    """Play one evaluation episode; return its :class:`~sb3_mapf.evaluation.metrics.EpisodeRecord` and
    the env's :class:`~sb3_mapf.envs.rendering.Trajectory`."""
    from sb3_mapf.evaluation.evaluation import as_policy, make_eval_env, run_episode

    env = make_eval_env(map_name, n_agents, **env_kwargs)
    try:
        record = run_episode(env, as_policy(policy), seed)
        return record, env.unwrapped.trajectory()
    finally:
        env.close()


def render_trajectory(
    policy: Any,
    out: str | Path,
    map_name: str,
    n_agents: int,
    seed: int = 0,
    fps: int = 20,
    **env_kwargs: Any,
) -> Path:
    """Play one episode and draw it: ``.png`` = trajectory picture (paper style), ``.gif`` = animation.

    :param policy: an SB3 model or a policy ``obs_dict -> action_dict``
    :param out: output path ending in ``.png`` or ``.gif``
    :param map_name: the map
    :param n_agents: team size
    :param seed: episode seed
    :param fps: frames per second of a GIF
    :param env_kwargs: further ``mapf_v0.parallel_env`` arguments
    :return: the path written
    """
    from sb3_mapf.envs.rendering import save_trajectory_png

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".png", ".gif"):
        raise ValueError(f"output must end in .png or .gif, got {str(out)!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    record, traj = record_episode(policy, map_name, n_agents, seed, **env_kwargs)
    title = (
        f"{map_name}, {n_agents} agents, seed {seed}: {int(record.on_target.sum())}/{n_agents} on target, "
        f"{int(record.collisions.sum())} collisions"
    )
    if suffix == ".png":
        return save_trajectory_png(traj, out, title=title)
    return _save_gif(traj, out, fps)


def _save_gif(traj: Any, out: Path, fps: int) -> Path:
    """One frame per env step (the paths drawn so far), written with Pillow (a matplotlib dependency)."""
    from dataclasses import replace

    from PIL import Image

    from sb3_mapf.envs.rendering import render_rgb

    frames = [
        Image.fromarray(render_rgb(replace(traj, positions=traj.positions[: t + 1])))
        for t in range(len(traj.positions))
    ]
    frames[0].save(out, save_all=True, append_images=frames[1:], duration=max(1, 1000 // fps), loop=0)
    return out
