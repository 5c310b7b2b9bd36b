"""The MJCF model of a map and its robots: static wall boxes, the border, planar disc robots.

Frame: MuJoCo works in metres; cell ``(col, row)`` of the env spans
``[col, col + 1) x [row, row + 1)`` cells, i.e. ``[col * s, (col + 1) * s)`` metres for the cell size
``s`` (the env's ``cell_size``), x right, y up, z up out of the floor.

* **Walls**: the blocked cells as boxes, runs of cells merged (each row's horizontal runs, then equal
  runs of consecutive rows stacked into one box), and four border boxes one cell thick around the map.
* **Robots**: a body per agent with two slide joints (x, y): the robot stays on the floor plane and does
  not turn, like the env's discs. Its contact geometry is a sphere of the disc's radius at mid wall
  height, which meets walls and the other robots exactly where the disc would (all centres share one
  height); a cylinder of the same radius is its visual. Floor friction is Coulomb friction on the two
  joints (``frictionloss = mu * m * g``): the floor contact itself is not simulated because the joints
  already hold the robot on the plane.
* **Drive**: one velocity actuator per joint (``force = kv * (v_set - v)``, clipped to the force range
  ``m * a_max + frictionloss``), so the acceleration on each axis is at most ``a_max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sb3_mapf.envs.maps import GridMap

__all__ = ["Box", "RobotModel", "build_mjcf", "wall_boxes"]

#: Contact bits: robots collide with robots and walls, walls with robots only (never with each other).
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 1
WALL_CONTYPE, WALL_CONAFFINITY = 2, 1
GRAVITY = 9.81


@dataclass(frozen=True)
class Box:
    """An axis-aligned block of cells ``[col, col + width) x [row, row + height)`` (cells)."""

    col: int
    row: int
    width: int
    height: int


def wall_boxes(blocked: np.ndarray) -> list[Box]:
    """The blocked cells as few boxes: each row's runs, then equal runs of consecutive rows merged.

    :param blocked: ``(height, width)`` bool, ``blocked[row, col]``, row 0 at the bottom
    :return: boxes that cover exactly the blocked cells, without overlap
    """
    blocked = np.asarray(blocked, dtype=bool)
    open_runs: dict[tuple[int, int], Box] = {}  # (col, width) -> box still growing upward
    done: list[Box] = []
    for row in range(blocked.shape[0]):
        runs = []
        line = blocked[row]
        col = 0
        while col < line.size:
            if line[col]:
                start = col
                while col < line.size and line[col]:
                    col += 1
                runs.append((start, col - start))
            else:
                col += 1
        grown: dict[tuple[int, int], Box] = {}
        for key in runs:
            box = open_runs.pop(key, None)
            grown[key] = (
                Box(key[0], row, key[1], 1)
                if box is None
                else Box(box.col, box.row, box.width, box.height + 1)
            )
        done.extend(open_runs.values())  # runs that did not continue in this row are finished
        open_runs = grown
    done.extend(open_runs.values())
    return sorted(done, key=lambda b: (b.row, b.col))


@dataclass(frozen=True)
class RobotModel:
    """The physical constants of the MJCF model (SI units).

    :param cell_size: metres per cell
    :param radius: robot radius, metres
    :param timestep: MuJoCo step, seconds
    :param mass: robot mass, kg
    :param max_accel: acceleration limit per axis, m/s^2 (``inf``: no force limit)
    :param floor_friction: Coulomb friction coefficient against the floor (joint friction loss)
    :param contact_friction: sliding friction of robot-robot and robot-wall contacts
    :param kv: velocity gain of the drive, N s/m
    """

    cell_size: float
    radius: float
    timestep: float
    mass: float
    max_accel: float
    floor_friction: float
    contact_friction: float
    kv: float

    @property
    def frictionloss(self) -> float:
        """Coulomb friction force per joint, N."""
        return self.floor_friction * self.mass * GRAVITY

    @property
    def force_limit(self) -> float:
        """Actuator force range per axis, N: the acceleration limit plus what floor friction takes."""
        return self.mass * self.max_accel + self.frictionloss


def _f(x: float) -> str:
    return f"{x:.9g}"


def build_mjcf(grid_map: GridMap, n_robots: int, robot: RobotModel) -> str:
    """The MJCF XML of ``grid_map`` with ``n_robots`` robots (bodies ``robot_i``, joints ``robot_i_x`` /
    ``robot_i_y``, actuators in the order x0, y0, x1, y1, ...; wall geoms ``wall_k``, robot contact
    geoms ``robot_i``)."""
    s = robot.cell_size
    h = 0.5 * s  # wall height: half a cell, the robots' contact spheres sit at its middle
    z = 0.5 * h
    w, hgt = grid_map.width, grid_map.height
    # Contacts stiff on the scale of one step: MuJoCo's default time constant (0.02 s) is several env
    # steps here; twice the timestep is the stiffest it allows.
    solref = f"{_f(2 * robot.timestep)} 1"
    walls = []
    boxes = wall_boxes(grid_map.blocked)
    border = [Box(-1, -1, w + 2, 1), Box(-1, hgt, w + 2, 1), Box(-1, 0, 1, hgt), Box(w, 0, 1, hgt)]
    for k, b in enumerate([*boxes, *border]):
        cx, cy = (b.col + 0.5 * b.width) * s, (b.row + 0.5 * b.height) * s
        walls.append(
            f'    <geom name="wall_{k}" type="box" pos="{_f(cx)} {_f(cy)} {_f(z)}" '
            f'size="{_f(0.5 * b.width * s)} {_f(0.5 * b.height * s)} {_f(z)}" '
            f'contype="{WALL_CONTYPE}" conaffinity="{WALL_CONAFFINITY}" rgba="0.3 0.3 0.3 1"/>'
        )
    force = (
        ""
        if math.isinf(robot.force_limit)
        else (f' forcelimited="true" forcerange="{_f(-robot.force_limit)} {_f(robot.force_limit)}"')
    )
    bodies, actuators = [], []
    for i in range(n_robots):
        bodies.append(
            f'    <body name="robot_{i}" pos="0 0 {_f(z)}">\n'
            f'      <joint name="robot_{i}_x" type="slide" axis="1 0 0" '
            f'frictionloss="{_f(robot.frictionloss)}"/>\n'
            f'      <joint name="robot_{i}_y" type="slide" axis="0 1 0" '
            f'frictionloss="{_f(robot.frictionloss)}"/>\n'
            f'      <geom name="robot_{i}" type="sphere" size="{_f(robot.radius)}" mass="{_f(robot.mass)}" '
            f'contype="{ROBOT_CONTYPE}" conaffinity="{ROBOT_CONAFFINITY}" group="3"/>\n'
            f'      <geom name="robot_{i}_body" type="cylinder" size="{_f(robot.radius)} {_f(z)}" '
            f'mass="0" contype="0" conaffinity="0" rgba="0.2 0.5 0.9 1"/>\n'
            f"    </body>"
        )
        for axis in "xy":
            actuators.append(
                f'    <velocity name="drive_{i}_{axis}" joint="robot_{i}_{axis}" kv="{_f(robot.kv)}"{force}/>'
            )
    return "\n".join(
        [
            f'<mujoco model="{grid_map.name}">',
            # implicitfast integrates the drives' velocity feedback implicitly: stiff gains stay stable
            f'  <option timestep="{_f(robot.timestep)}" gravity="0 0 {-GRAVITY}" integrator="implicitfast"/>',
            f'  <default><geom friction="{_f(robot.contact_friction)} 0.005 0.0001" solref="{solref}"/>'
            "</default>",
            "  <worldbody>",
            f'    <geom name="floor" type="plane" size="{_f(w * s)} {_f(hgt * s)} 0.1" '
            f'pos="{_f(0.5 * w * s)} {_f(0.5 * hgt * s)} 0" contype="0" conaffinity="0"/>',
            *walls,
            *bodies,
            "  </worldbody>",
            "  <actuator>",
            *actuators,
            "  </actuator>",
            "</mujoco>",
        ]
    )
