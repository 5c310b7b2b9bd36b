"""docs/ARCHITECTURE.md lists every module of the package, and only modules that exist."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def listed_modules() -> set[str]:
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text()
    block = text.split("## Layout", 1)[1].split("```", 2)[1]
    modules, folders = set(), {}
    for line in block.splitlines():
        match = re.match(r"^( *)(\S+)", line)
        if not match or line.strip().startswith("configs/"):
            continue
        depth, name = len(match.group(1)) // 2, match.group(2)
        if name.endswith("/"):
            folders[depth] = name.rstrip("/")
            continue
        parents = [folders[d] for d in range(depth)]
        modules.add("/".join([*parents, name]))
    return modules


def test_architecture_lists_exactly_the_package_modules():
    actual = {p.relative_to(ROOT).as_posix() for p in (ROOT / "sb3_mapf").rglob("*.py")}
    listed = listed_modules()
    assert listed - actual == set(), "docs/ARCHITECTURE.md lists modules that do not exist"
    assert actual - listed == set(), "modules missing from docs/ARCHITECTURE.md"


#: The most lines a module of the package may have: a file longer than this holds more than one room.
MAX_MODULE_LINES = 450
#: The most positional parameters a function may take (numba kernels excepted: they take arrays
#: positionally because numba compiles keyword arguments away anyway, and they are called from one place).
MAX_POSITIONAL = 10


def _package_files() -> list[Path]:
    return sorted((ROOT / "sb3_mapf").rglob("*.py"))


def test_no_module_is_longer_than_the_limit():
    long = {
        p.relative_to(ROOT).as_posix(): n
        for p in _package_files()
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES
    }
    assert not long, f"modules over {MAX_MODULE_LINES} lines: {long}"


def _is_numba_kernel(node: ast.FunctionDef) -> bool:
    for deco in node.decorator_list:
        target = deco.func if isinstance(deco, ast.Call) else deco
        name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
        if name in ("njit", "jit", "vectorize", "guvectorize", "generated_jit"):
            return True
    return False


def test_no_function_takes_more_than_ten_positional_parameters():
    offenders = []
    for path in _package_files():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and not _is_numba_kernel(node):
                positional = [
                    a.arg for a in (*node.args.posonlyargs, *node.args.args) if a.arg not in ("self", "cls")
                ]
                if len(positional) > MAX_POSITIONAL:
                    offenders.append(
                        f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({len(positional)})"
                    )
    assert not offenders, f"functions with more than {MAX_POSITIONAL} positional parameters: {offenders}"
