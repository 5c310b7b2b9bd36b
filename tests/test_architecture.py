"""docs/ARCHITECTURE.md lists every module of the package, and only modules that exist."""

from __future__ import annotations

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
