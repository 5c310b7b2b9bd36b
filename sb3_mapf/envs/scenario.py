"""Episodes' start and target cells: MovingAI scenario files, explicit scenarios, random placement.

A MovingAI scenario (``.scen``, Sturtevant 2012; the MAPF benchmark of Stern et al. 2019) is a
``version 1`` line, then one agent per line with 9 tab-separated columns::

    bucket  map  width  height  start_x  start_y  goal_x  goal_y  optimal_length

``x`` is the column and ``y`` the row counted from the *top* line of the map file, both 0-based;
``optimal_length`` is the 8-connected octile shortest path (straight 1, diagonal sqrt 2, no corner
cutting) and ``bucket = floor(optimal_length / 4)``. The env's frame has row 0 at the *bottom*
(:mod:`sb3_mapf.envs.maps`), so a file cell ``(x, y)`` is the env cell ``(col, row) =
(x, height - 1 - y)``. An instance with ``K`` agents is ``K`` consecutive lines, by the field's
convention the first ``K``.

:class:`Scenario` keeps the file's values (file frame); :meth:`Scenario.cells` checks them against
a map and returns env-frame cells. :func:`generate_scenario` makes a scenario for any map;
:mod:`sb3_mapf.envs.placement` draws the random episodes of the env.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sb3_mapf.envs.expert import distance_field
from sb3_mapf.envs.maps import MOVINGAI_DIR, GridMap, read_text
from sb3_mapf.untrusted import quote

#: The benchmark's bucket width: ``bucket = floor(optimal_length / BUCKET_WIDTH)``.
BUCKET_WIDTH = 4.0
#: The shipped scenario files (stems in :data:`~sb3_mapf.envs.maps.MOVINGAI_DIR`).
SHIPPED_SCENARIOS: tuple[str, ...] = ("random-32-32-10-random-1",)
_COLUMNS = ("bucket", "map", "width", "height", "start_x", "start_y", "goal_x", "goal_y", "optimal_length")


class ScenarioError(ValueError):
    """A scenario file is malformed or does not fit the map (the message names file, line and value)."""


@dataclass(frozen=True)
class ScenarioAgent:
    """One line of a scenario file, in the file's frame (``y`` counted from the top).

    :param line: 1-based line number in the file (0 for agents not read from a file)
    """

    bucket: int
    map_file: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float
    line: int = 0


@dataclass(frozen=True)
class Scenario:
    """The agents of a scenario file, in file order.

    :param agents: one entry per agent line
    :param source: the file (or a label) named in error messages
    """

    agents: tuple[ScenarioAgent, ...]
    source: str = "<string>"

    def __len__(self) -> int:
        return len(self.agents)

    def select(self, n_agents: int, offset: int = 0) -> tuple[ScenarioAgent, ...]:
        """Agents ``offset`` ... ``offset + n_agents - 1`` (the instance of ``n_agents`` agents).

        :raises ScenarioError: if the file has fewer agents
        """
        if offset + n_agents > len(self.agents):
            raise ScenarioError(
                f"{self.source}: n_agents={n_agents} with scenario_offset={offset} needs agents "
                f"{offset}..{offset + n_agents - 1}, but the file has {len(self.agents)} agents"
            )
        return self.agents[offset : offset + n_agents]

    def cells(self, grid_map: GridMap, n_agents: int, offset: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Env-frame ``(starts, targets)``, each ``(n_agents, 2)`` int64 ``(col, row)``, checked on a map.

        :raises ScenarioError: naming the file, the line and the value when the width or height
            disagrees with the map, a start or goal is off the map or blocked, two agents share a start
            (or a goal), an agent cannot reach its goal, or the file has too few agents
        """
        chosen = self.select(n_agents, offset)
        labels = grid_map.components()
        starts = np.empty((n_agents, 2), dtype=np.int64)
        targets = np.empty((n_agents, 2), dtype=np.int64)
        seen: dict[str, dict[tuple[int, int], int]] = {"start": {}, "goal": {}}
        for i, agent in enumerate(chosen):
            where = f"{self.source}, line {agent.line}"
            if (agent.width, agent.height) != (grid_map.width, grid_map.height):
                raise ScenarioError(
                    f"{where}: the scenario is for a {agent.width}x{agent.height} map ({agent.map_file!r}), "
                    f"but map {grid_map.name!r} is {grid_map.width}x{grid_map.height}"
                )
            for kind, (x, y), out in (("start", agent.start, starts), ("goal", agent.goal, targets)):
                if not (0 <= x < grid_map.width and 0 <= y < grid_map.height):
                    raise ScenarioError(
                        f"{where}: {kind} (x={x}, y={y}) is off the {grid_map.width}x{grid_map.height} "
                        f"map {grid_map.name!r}"
                    )
                col, row = x, grid_map.height - 1 - y
                if grid_map.blocked[row, col]:
                    raise ScenarioError(
                        f"{where}: {kind} (x={x}, y={y}) is a blocked cell of map {grid_map.name!r}"
                    )
                first = seen[kind].setdefault((x, y), agent.line)
                if first != agent.line:
                    raise ScenarioError(
                        f"{where}: {kind} (x={x}, y={y}) is also the {kind} on line {first}; "
                        f"agents need distinct {kind}s"
                    )
                out[i] = (col, row)
            if labels[starts[i, 1], starts[i, 0]] != labels[targets[i, 1], targets[i, 0]]:
                raise ScenarioError(
                    f"{where}: goal (x={agent.goal[0]}, y={agent.goal[1]}) cannot be reached from start "
                    f"(x={agent.start[0]}, y={agent.start[1]}) on map {grid_map.name!r}"
                )
        return starts, targets


def _field(value: str, column: int, where: str) -> int | float | str:
    name = _COLUMNS[column]
    if name == "map":
        if not value:
            raise ScenarioError(f"{where}: column {column + 1} (map) is empty")
        return value
    try:
        number = float(value) if name == "optimal_length" else int(value)
    except ValueError:
        kind = "a number" if name == "optimal_length" else "an integer"
        raise ScenarioError(f"{where}: column {column + 1} ({name}) must be {kind}, got {value!r}") from None
    if not math.isfinite(number) or number < 0 or (name in ("width", "height") and number < 1):
        bound = ">= 1" if name in ("width", "height") else ">= 0"
        raise ScenarioError(f"{where}: column {column + 1} ({name}) must be {bound}, got {value!r}")
    return number


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """Parse MovingAI ``.scen`` text.

    Columns are tab-separated; a line without tabs is split on whitespace (hand-written files).
    Blank lines are skipped.

    :param text: the file content
    :param source: file name used in error messages
    :raises ScenarioError: naming ``source``, the 1-based line and the value
    """
    if not isinstance(text, str):
        raise TypeError(f"scenario text must be a str, got {type(text).__name__}")
    # split on "\n" only (and strip "\r"): line numbers are the ones an editor shows
    lines = text.removeprefix("\ufeff").split("\n")
    numbered = [(no, line.strip()) for no, line in enumerate(lines, start=1) if line.strip()]
    if not numbered:
        raise ScenarioError(f"{source}: the scenario file is empty")
    version_no, version = numbered[0]
    parts = version.split()
    if len(parts) != 2 or parts[0].lower() != "version" or not _is_number(parts[1]):
        raise ScenarioError(
            f"{source}, line {version_no}: not a MovingAI scenario (expected the header line 'version 1')"
        )
    agents = []
    for no, line in numbered[1:]:
        where = f"{source}, line {no}"
        cols = line.split("\t") if "\t" in line else line.split()
        cols = [c.strip() for c in cols]
        if len(cols) != len(_COLUMNS):
            raise ScenarioError(
                f"{where}: expected {len(_COLUMNS)} tab-separated columns ({' '.join(_COLUMNS)}), "
                f"got {len(cols)}: {quote(line)}"
            )
        bucket, map_file, width, height, sx, sy, gx, gy, length = (
            _field(value, k, where) for k, value in enumerate(cols)
        )
        agents.append(
            ScenarioAgent(bucket, map_file, width, height, (sx, sy), (gx, gy), float(length), line=no)
        )
    if not agents:
        raise ScenarioError(f"{source}: the scenario file has no agent line after the version line")
    return Scenario(tuple(agents), source=source)


def _is_number(value: str) -> bool:
    try:
        return math.isfinite(float(value))
    except ValueError:
        return False


def load_scenario(scenario: str | os.PathLike | Scenario) -> Scenario:
    """Read a ``.scen`` file, or a shipped scenario by name (:data:`SHIPPED_SCENARIOS`, ``.scen`` optional).

    :raises FileNotFoundError: for a name that is neither a file nor a shipped scenario
    :raises ScenarioError: for a malformed file
    """
    if isinstance(scenario, Scenario):
        return scenario
    if not isinstance(scenario, (str, os.PathLike)):
        raise TypeError(
            f"scenario must be a .scen path, a shipped scenario name {list(SHIPPED_SCENARIOS)}, a Scenario "
            f"or a dict {{'starts': ..., 'targets': ...}}, got {type(scenario).__name__}"
        )
    path = Path(scenario)
    if not path.is_file():
        stem = str(scenario).removesuffix(".scen")
        if stem not in SHIPPED_SCENARIOS:
            raise FileNotFoundError(
                f"scenario {str(scenario)!r} is neither a file nor a shipped scenario "
                f"({', '.join(SHIPPED_SCENARIOS)})"
            )
        path = MOVINGAI_DIR / f"{stem}.scen"
    return parse_scenario(read_text(path, "scenario", ScenarioError), source=str(path))


def format_scenario(scenario: Scenario) -> str:
    """The scenario as MovingAI ``.scen`` text (lengths with 8 decimals, like the benchmark's files)."""
    rows = ["version 1"]
    for a in scenario.agents:
        rows.append(
            f"{a.bucket}\t{a.map_file}\t{a.width}\t{a.height}\t{a.start[0]}\t{a.start[1]}"
            f"\t{a.goal[0]}\t{a.goal[1]}\t{a.optimal_length:.8f}"
        )
    return "\n".join(rows) + "\n"


def save_scenario(scenario: Scenario, path: str | os.PathLike) -> Path:
    """Write ``scenario`` as a MovingAI ``.scen`` file; returns the path."""
    path = Path(path)
    path.write_text(format_scenario(scenario), encoding="utf-8")
    return path


def generate_scenario(
    grid_map: GridMap,
    n_agents: int,
    seed: int | np.random.Generator | None = None,
    map_file: str | None = None,
) -> Scenario:
    """A random scenario in the benchmark's format: distinct starts, distinct goals, start != own goal.

    All starts and goals lie in the largest connected region of the map (the first one in
    row-major order on a tie), so every agent can reach its goal. ``optimal_length`` is the exact
    8-connected octile distance without corner cutting (the env's expert distance, which equals the
    benchmark's column on every line of the shipped ``random-32-32-10-random-1.scen``), and
    ``bucket = floor(optimal_length / 4)``.

    :param grid_map: the map
    :param n_agents: number of agent lines (>= 1, at most the size of the largest region, which
        must hold at least 2 cells)
    :param seed: seed or generator
    :param map_file: the map column (default ``<map name>.map``)
    :raises ValueError: if the largest region cannot hold ``n_agents`` agents
    """
    if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)) or n_agents < 1:
        raise ValueError(f"n_agents must be an integer >= 1, got {n_agents!r}")
    rng = np.random.default_rng(seed)
    labels = grid_map.components()
    sizes = np.bincount(labels[labels >= 0])
    region = int(np.argmax(sizes))
    size = int(sizes[region])
    if size < 2 or n_agents > size:
        raise ValueError(
            f"map {grid_map.name!r}: its largest connected region has {size} free cells, so it holds at most "
            f"{size if size >= 2 else 0} agents with distinct starts and goals; got n_agents={n_agents}"
        )
    rows, cols = np.nonzero(labels == region)
    starts = rng.choice(size, n_agents, replace=False)
    goals = rng.choice(size, n_agents, replace=False)
    for i in np.flatnonzero(starts == goals):
        if goals[i] != starts[i]:  # fixed by an earlier swap
            continue
        if n_agents == 1:  # the only goal: draw another cell of the region
            goals[0] = (starts[0] + 1 + rng.integers(size - 1)) % size
        else:
            # goals[j] != starts[i] (goals are distinct) and goals[i] == starts[i] != starts[j]:
            # swapping fixes agent i and keeps agent j valid, whichever j != i.
            j = (i + 1 + rng.integers(n_agents - 1)) % n_agents
            goals[i], goals[j] = goals[j], goals[i]
    map_file = f"{grid_map.name}.map" if map_file is None else map_file
    height = grid_map.height
    agents = []
    for s, g in zip(starts.tolist(), goals.tolist(), strict=True):
        length = float(distance_field(grid_map, (int(cols[g]), int(rows[g])))[rows[s], cols[s]])
        agents.append(
            ScenarioAgent(
                bucket=int(math.floor(length / BUCKET_WIDTH)),
                map_file=map_file,
                width=grid_map.width,
                height=height,
                start=(int(cols[s]), height - 1 - int(rows[s])),
                goal=(int(cols[g]), height - 1 - int(rows[g])),
                optimal_length=length,
            )
        )
    return Scenario(tuple(agents), source=f"generated for {grid_map.name!r}")


def check_explicit(
    scenario: Mapping[str, Sequence], grid_map: GridMap, n_agents: int
) -> tuple[np.ndarray, np.ndarray]:
    """Check ``{"starts": [(col, row), ...], "targets": [...]}`` (env frame) and return it as arrays.

    :raises ValueError: naming the agent and the cell
    """
    if not isinstance(scenario, Mapping) or set(scenario) != {"starts", "targets"}:
        raise ValueError(
            f"scenario must be a dict with exactly the keys 'starts' and 'targets', got {scenario!r}"
        )
    arrays = []
    for key in ("starts", "targets"):
        try:
            arr = np.asarray(scenario[key])
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"scenario[{key!r}] must be a list of (col, row) integer pairs") from None
        if arr.shape != (n_agents, 2) or arr.dtype.kind not in "iu":
            raise ValueError(
                f"scenario[{key!r}] must be {n_agents} (col, row) integer pairs (one per agent), "
                f"got {scenario[key]!r}"
            )
        for i, (c, r) in enumerate(arr.tolist()):
            if not grid_map.is_free(c, r):
                raise ValueError(
                    f"scenario[{key!r}] for agent_{i}: cell {(c, r)} is blocked or outside the "
                    f"{grid_map.width}x{grid_map.height} map {grid_map.name!r}"
                )
        if len({tuple(p) for p in arr.tolist()}) != n_agents:
            raise ValueError(f"scenario[{key!r}] cells must be distinct, got {arr.tolist()}")
        arrays.append(arr.astype(np.int64))
    labels = grid_map.components()
    for i, (s, t) in enumerate(zip(*arrays, strict=True)):
        if labels[s[1], s[0]] != labels[t[1], t[0]]:
            raise ValueError(f"scenario: agent_{i} cannot reach its target {tuple(t)} from {tuple(s)}")
    return arrays[0], arrays[1]


def resolve_scenario(
    scenario: Mapping[str, Sequence] | str | os.PathLike | Scenario,
    grid_map: GridMap,
    n_agents: int,
    offset: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Env-frame ``(starts, targets)`` of an explicit dict, a :class:`Scenario`, a ``.scen`` file or name.

    :param offset: first agent line used of a scenario file (must be 0 for a dict)
    """
    if isinstance(offset, bool) or not isinstance(offset, (int, np.integer)) or offset < 0:
        raise ValueError(f"scenario_offset must be an integer >= 0, got {offset!r}")
    if isinstance(scenario, Mapping):
        if offset:
            raise ValueError(
                f"scenario_offset={offset} selects lines of a scenario file; an explicit "
                "{'starts': ..., 'targets': ...} scenario takes no offset"
            )
        return check_explicit(scenario, grid_map, n_agents)
    return load_scenario(scenario).cells(grid_map, n_agents, int(offset))
