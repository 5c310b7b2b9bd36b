"""``sb3-mapf plot``: the curriculum stage labels of ``episode_reward.png`` must read at a glance."""

from __future__ import annotations

import csv
import itertools
from pathlib import Path

import numpy as np
import pytest

from sb3_mapf.evaluation import plots

# log rows per stage: two stages only a few rows wide between two long ones, as a curriculum
# whose middle stages are short gives (the labels of the short ones used to run into each other)
STAGE_ROWS = [30, 4, 3, 33, 30]


def _write_progress(path: Path) -> np.ndarray:
    stage = np.repeat(np.arange(len(STAGE_ROWS)), STAGE_ROWS)
    steps = 300 * (np.arange(len(stage)) + 1)
    reward = -50 + 40 * np.tanh(np.arange(len(stage)) / 30)  # rises to the top of the axes
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(
            ["time/total_timesteps", "rollout/ep_rew_mean", "curriculum/stage", "train/critic_loss"]
        )
        for row in zip(steps, reward, stage, 1.0 / (1 + np.arange(len(stage))), strict=True):
            writer.writerow(row)
    return stage


def test_plot_training_writes_both_figures(tmp_path: Path):
    _write_progress(tmp_path / "progress.csv")
    written = plots.plot_training(tmp_path)
    assert sorted(written) == ["critic_loss", "episode_reward"]
    for path in written.values():
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("stage_rows", [STAGE_ROWS, [40, 40, 40], [1, 1, 1, 1, 1, 95]])
def test_stage_labels_clear_each_other_the_title_and_the_curve(tmp_path: Path, stage_rows: list[int]):
    plt = plots._pyplot()
    stage = np.repeat(np.arange(len(stage_rows)), stage_rows).astype(float)
    x = 300.0 * (np.arange(len(stage)) + 1)
    y = -50 + 40 * np.tanh(np.arange(len(stage)) / 30)
    fig, ax = plt.subplots(figsize=(6, 4))
    try:
        ax.plot(x, y)
        ax.set(
            xlabel="timesteps", ylabel="mean episode reward", title="Mean episode reward (cf. paper Fig. 9)"
        )
        fig.tight_layout()
        labels = plots._shade_stages(ax, x, stage)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        assert [t.get_text() for t in labels] == [f"stage {k}" for k in range(len(stage_rows))]
        boxes = [t.get_window_extent(renderer) for t in labels]
        for a, b in itertools.combinations(boxes, 2):
            assert not a.overlaps(b), "two stage labels overlap"
        axes, title = ax.get_window_extent(renderer), ax.title.get_window_extent(renderer)
        for box in boxes:
            assert axes.x0 <= box.x0 and box.x1 <= axes.x1 and axes.y0 <= box.y0 and box.y1 <= axes.y1
            assert not box.overlaps(title)
        # the curve stays below the lowest label
        top = ax.transData.transform((0.0, float(y.max())))[1]
        assert top < min(box.y0 for box in boxes)
        # each label sits over its own stage
        to_data = ax.transData.inverted()
        starts = np.cumsum([0, *stage_rows[:-1]])
        for k, (box, first) in enumerate(zip(boxes, starts, strict=True)):
            centre = to_data.transform(((box.x0 + box.x1) / 2, 0.0))[0]
            lo, hi = x[first], x[min(first + stage_rows[k], len(x) - 1)]
            width = to_data.transform((box.x1, 0.0))[0] - to_data.transform((box.x0, 0.0))[0]
            assert lo - width / 2 <= centre <= hi + width / 2
    finally:
        plt.close(fig)
