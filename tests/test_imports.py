"""The package's import graph has no cycle and no upward import (the layers of docs/ARCHITECTURE.md), and
``sb3_mapf.load`` reads a model file once and takes the algorithm class from the file.

The graph is read with ``ast`` from every ``import`` / ``from ... import`` of every module, at module
level or inside a function, relative ones included. ``from sb3_mapf import NAME`` of a lazily exported
name counts as an import of the module that defines it (the package's ``_LAZY`` table), as that is what
runs. Names that the method registry and the CLI import by string (``importlib``) are a plug-in
boundary and not part of the graph.
"""

from __future__ import annotations

import ast
import builtins
import io
from pathlib import Path

import pytest
from toy_envs import ToyParallelEnv

import sb3_mapf
from sb3_mapf import MADDPG, MATD3, make_vec_env, models

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "sb3_mapf"

#: The layers, lowest first (docs/ARCHITECTURE.md, "Layers"). A module may import modules of its own
#: part (a subpackage or a top-level module) and of the layers below; parts that share a layer are
#: independent of each other.
LAYERS: list[tuple[str, ...]] = [
    ("untrusted", "defaults"),
    ("plain_data",),
    ("plain_npz",),
    ("envs",),
    ("planners",),
    ("vec_env_copies",),
    ("vec_env",),
    ("maddpg",),
    ("evaluation", "export"),
    ("models",),
    ("methods",),
    ("config_choices",),
    ("config_sections",),
    ("config",),
    ("training",),
    ("benchmark", "tuning", "validation"),
    ("commands",),
    ("__init__",),  # the package's public names (lazy re-exports of lower layers)
    ("cli",),
    ("__main__",),
]

#: Imports that break the layers, each with the reason. No exception is allowed today (the env's teacher,
#: once built from the planners inside the env, is a wrapper of the planners' layer).
ALLOWED_UPWARD: set[tuple[str, str]] = set()


def _modules() -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, is a package ``__init__``)."""
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        found[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return found


MODULES = _modules()


def _lazy_names() -> dict[str, str]:
    """The package's ``_LAZY`` table: public name -> the module that defines it."""
    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.AnnAssign | ast.Assign):
            targets = [node.target] if isinstance(node, ast.AnnAssign) else node.targets
            if any(isinstance(t, ast.Name) and t.id == "_LAZY" for t in targets):
                return ast.literal_eval(node.value)
    raise AssertionError("sb3_mapf/__init__.py has no _LAZY table")


def _owner(name: str) -> str | None:
    """The package module that ``import name`` runs last: ``name`` itself or its nearest parent."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str, source: str | None = None) -> set[str]:
    """The package modules that ``module`` imports (``source``: its text, default: its file's)."""
    path, is_package = MODULES[module]
    lazy = _lazy_names()
    found: set[str | None] = set()
    for node in ast.walk(ast.parse(path.read_text() if source is None else source, str(path))):
        if isinstance(node, ast.Import):
            found.update(_owner(alias.name) for alias in node.names if alias.name.startswith("sb3_mapf"))
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the module's package, one level up per further dot
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                origin = ".".join([*base, *([node.module] if node.module else [])])
            else:
                origin = node.module or ""
            if origin != "sb3_mapf" and not origin.startswith("sb3_mapf."):
                continue
            for alias in node.names:
                if f"{origin}.{alias.name}" in MODULES:  # a submodule
                    found.add(f"{origin}.{alias.name}")
                elif origin == "sb3_mapf" and alias.name in lazy:
                    found.add(lazy[alias.name])
                else:
                    found.add(_owner(origin))
    found.discard(None)
    found.discard(module)
    return found  # type: ignore[return-value]


GRAPH = {module: _imports(module) for module in MODULES}
GRAPH["sb3_mapf"] |= set(_lazy_names().values())  # the package imports them by name when first used


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _layer(module: str) -> int:
    part = _part(module)
    for rank, names in enumerate(LAYERS):
        if part in names:
            return rank
    raise AssertionError(f"{module}: its part {part!r} is in no layer of LAYERS (tests/test_imports.py)")


def test_the_graph_sees_every_kind_of_import():
    """Function-level, ``from package import submodule``, lazy names, relative imports: all are edges."""
    assert "sb3_mapf.evaluation.evaluation" in GRAPH["sb3_mapf.evaluation.plots"]  # inside a function
    assert "sb3_mapf.models" in GRAPH["sb3_mapf.methods"]  # from sb3_mapf import models
    assert "sb3_mapf.vec_env" in GRAPH["sb3_mapf.training.train"]  # from sb3_mapf import make_vec_env
    assert "sb3_mapf.models.loading" in GRAPH["sb3_mapf"]  # the lazy table's modules
    assert "sb3_mapf" in GRAPH["sb3_mapf.cli"]  # from sb3_mapf import __version__
    relative = "from .solvers import solve\nfrom . import validity\nfrom ..envs import maps\nimport os\n"
    expected = {"sb3_mapf.planners.solvers", "sb3_mapf.planners.validity", "sb3_mapf.envs.maps"}
    assert _imports("sb3_mapf.planners", relative) == expected  # a package's __init__
    assert _imports("sb3_mapf.planners.policy", relative) == expected  # a module beside them


def test_no_import_cycle():
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    cycles = []

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        path.append(module)
        for target in sorted(GRAPH[module]):
            if state.get(target) == 1:
                cycles.append([*path[path.index(target) :], target])
            elif target not in state:
                visit(target, path)
        path.pop()
        state[module] = 2

    for module in sorted(GRAPH):
        if module not in state:
            visit(module, [])
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_no_upward_import():
    upward = set()
    for module, targets in GRAPH.items():
        for target in targets:
            same_part = _part(module) == _part(target)
            if not same_part and _layer(target) >= _layer(module):
                upward.add((module, target))
    unexpected = sorted(upward - ALLOWED_UPWARD)
    assert not unexpected, "imports of a layer above (or beside) their own, see LAYERS:\n" + "\n".join(
        f"{a} ({_part(a)}) imports {b} ({_part(b)})" for a, b in unexpected
    )
    stale = sorted(ALLOWED_UPWARD - upward)
    assert not stale, f"ALLOWED_UPWARD lists imports that are gone (remove them): {stale}"


def test_every_part_has_a_layer_and_the_docs_show_the_same_order():
    parts = {_part(m) for m in MODULES}
    listed = [name for names in LAYERS for name in names]
    assert sorted(parts) == sorted(listed), "LAYERS and the package's parts differ"
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text()
    chain = text.split("## Layers", 1)[1].split("```", 2)[1]
    documented = [tuple(p.strip() for p in layer.split(",")) for layer in chain.split("<")]
    assert documented == LAYERS, "docs/ARCHITECTURE.md's layer chain is not LAYERS"


# --------------------------------------------------------------------------- sb3_mapf.load


@pytest.fixture(scope="module")
def matd3_run(tmp_path_factory) -> Path:
    """A run directory whose model.zip holds a MATD3 and whose config.yaml says maddpg: the file decides."""
    venv = make_vec_env(ToyParallelEnv, n_envs=1, seed=0, n_agents=2)
    model = MATD3("MlpPolicy", venv, learning_starts=10, batch_size=8, buffer_size=100, seed=0, device="cpu",
                  policy_kwargs=dict(net_arch=dict(pi=[8], qf=[8])))  # fmt: skip
    model.learn(20)
    run = tmp_path_factory.mktemp("run")
    model.save(run / "model.zip")
    (run / "config.yaml").write_text("algo:\n  name: maddpg\n")
    return run


def _count_opens(monkeypatch, file: Path) -> list[str]:
    """Every open of ``file`` (builtins.open, io.open and so Path.open, zipfile, SB3), as a list of modes."""
    opened: list[str] = []
    target = file.resolve()
    real = io.open

    def counting(name, mode="r", *args, **kwargs):
        if isinstance(name, str | Path) and Path(name).resolve() == target:
            opened.append(mode)
        return real(name, mode, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", counting)
    monkeypatch.setattr(io, "open", counting)
    return opened


@pytest.mark.parametrize("given", ["run directory", "model file", "model file without .zip"])
def test_load_reads_the_file_once_and_takes_the_class_from_it(matd3_run, monkeypatch, given):
    spec = {
        "run directory": str(matd3_run),
        "model file": matd3_run / "model.zip",
        "model file without .zip": str(matd3_run / "model"),
    }[given]
    opened = _count_opens(monkeypatch, matd3_run / "model.zip")
    model = sb3_mapf.load(spec, device="cpu")
    assert opened == ["rb"]
    assert type(model) is MATD3  # the file's record, not the run's config.yaml (maddpg)
    monkeypatch.undo()
    opened = _count_opens(monkeypatch, matd3_run / "model.zip")
    assert type(MATD3.load(matd3_run / "model.zip", device="cpu")) is MATD3 and opened == ["rb"]


def test_a_pretrained_model_is_read_once_checked_and_of_its_recorded_class(monkeypatch):
    file = models.get("movingai").file_path
    opened = _count_opens(monkeypatch, file)
    model = sb3_mapf.load("pretrained:movingai")
    assert opened == ["rb"]  # the SHA-256 is computed from the same bytes
    assert type(model) is MADDPG


def test_a_class_that_disagrees_with_the_file_is_a_clear_error(matd3_run):
    from sb3_mapf.maddpg.model_file import ModelFileError

    path = matd3_run / "model.zip"
    message = f"{path}: the file holds a MATD3 model, not the MADDPG asked for"
    with pytest.raises(ModelFileError, match=message):
        MADDPG.load(path, device="cpu")
    with pytest.raises(ModelFileError, match=message):
        sb3_mapf.load(matd3_run, algorithm=MADDPG)
    assert type(sb3_mapf.load(matd3_run, algorithm=MATD3, device="cpu")) is MATD3
