"""Pictures of the world with matplotlib: frames for ``render()`` and trajectory PNGs.

Everything draws on an Agg canvas (no display needed); only ``render_mode="human"``
touches a GUI backend.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sb3_mapf.envs.maps import GridMap


@dataclass(frozen=True)
class Trajectory:
    """Positions of one episode.

    :param grid_map: the map
    :param positions: ``(T + 1, N, 2)`` agent centres, cells, from the reset on
    :param targets: ``(N, 2)`` target centres, cells
    :param agent_radius: disc radius, cells
    :param goal_tolerance: target disc radius, cells
    """

    grid_map: GridMap
    positions: np.ndarray
    targets: np.ndarray
    agent_radius: float = 0.3
    goal_tolerance: float = 0.3


def has_display() -> bool:
    """Whether a GUI window can open (always assumed off Linux)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def agent_colours(n: int) -> np.ndarray:
    """``(n, 4)`` RGBA colours, one per agent."""
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    return np.array([cmap(i % cmap.N) for i in range(n)])


def _draw(ax, traj: Trajectory, current: np.ndarray | None, paths: bool) -> None:
    from matplotlib.patches import Circle

    gm = traj.grid_map
    ax.imshow(
        gm.blocked,
        origin="lower",
        cmap="Greys",
        vmin=0,
        vmax=1.25,
        extent=(0, gm.width, 0, gm.height),
        interpolation="nearest",
    )
    ax.set_xlim(0, gm.width)
    ax.set_ylim(0, gm.height)
    ax.set_xticks(np.arange(0, gm.width + 1, max(1, gm.width // 8)))
    ax.set_yticks(np.arange(0, gm.height + 1, max(1, gm.height // 8)))
    ax.set_aspect("equal")
    n = traj.targets.shape[0]
    colours = agent_colours(n)
    for i in range(n):
        colour = colours[i]
        ax.add_patch(Circle(tuple(traj.targets[i]), traj.goal_tolerance, color=colour, alpha=0.35, lw=0))
        if paths:
            ax.plot(traj.positions[:, i, 0], traj.positions[:, i, 1], ":", color=colour, lw=1.5)
            ax.add_patch(Circle(tuple(traj.positions[0, i]), traj.agent_radius, color=colour, lw=0))
        if current is not None:
            ax.add_patch(
                Circle(tuple(current[i]), traj.agent_radius, facecolor=colour, edgecolor="black", lw=1.0)
            )


def render_rgb(traj: Trajectory, dpi: int = 60) -> np.ndarray:
    """The current state (last positions) with the paths so far, as ``(H, W, 3)`` uint8."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    gm = traj.grid_map
    scale = 6.0 / max(gm.width, gm.height)
    fig = Figure(figsize=(gm.width * scale + 0.6, gm.height * scale + 0.6), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.06, 0.06, 0.9, 0.9))
    _draw(ax, traj, traj.positions[-1], paths=True)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def save_trajectory_png(
    traj: Trajectory, path: str | os.PathLike, title: str | None = None, dpi: int = 120
) -> Path:
    """Save an episode picture in the paper's style.

    Dotted path per agent, solid disc at the start, semi-transparent disc at the target,
    one colour per agent, final positions outlined.

    :param traj: a :class:`Trajectory` (``env.trajectory()`` gives one)
    :param path: output ``.png`` file
    :param title: optional title
    :return: the path written
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not isinstance(traj, Trajectory):
        raise TypeError(
            f"save_trajectory_png needs a Trajectory (env.trajectory()), got {type(traj).__name__}"
        )
    gm = traj.grid_map
    scale = 6.0 / max(gm.width, gm.height)
    fig = Figure(figsize=(gm.width * scale + 0.8, gm.height * scale + 0.8), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    _draw(ax, traj, traj.positions[-1], paths=True)
    if title:
        ax.set_title(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    return path


class HumanViewer:
    """A matplotlib window that shows the latest frame."""

    def __init__(self) -> None:
        if not has_display():
            raise RuntimeError(
                "render_mode='human' needs a display (DISPLAY/WAYLAND_DISPLAY is not set); "
                "use render_mode='rgb_array' on a headless machine"
            )
        import matplotlib.pyplot as plt

        self._plt = plt
        self._fig = None
        self._image = None

    def show(self, frame: np.ndarray) -> None:
        plt = self._plt
        if self._fig is None or not plt.fignum_exists(self._fig.number):
            self._fig, ax = plt.subplots()
            ax.axis("off")
            self._image = ax.imshow(frame)
            plt.ion()
            plt.show(block=False)
        else:
            self._image.set_data(frame)
        self._fig.canvas.draw_idle()
        plt.pause(0.001)

    def close(self) -> None:
        if self._fig is not None:
            self._plt.close(self._fig)
            self._fig = None
