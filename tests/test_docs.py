"""The README and docs/ pages: short README, working links, importable examples, no tracker labels."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = sorted((ROOT / "docs").rglob("*.md"))  # guides, results/, journal/
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.S)


def test_readme_is_short_and_every_section_links_to_its_page():
    assert README.stat().st_size <= 10_500, "README.md over ~10 KB: move reference material into docs/"
    sections = re.split(r"(?m)^## ", README.read_text())[1:]
    assert sections
    for section in sections:
        assert re.search(r"\]\((docs/|tune/)", section), f"section {section.splitlines()[0]!r} links no page"


@pytest.mark.parametrize("page", [README, *PAGES], ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page: Path):
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        path = (page.parent / target.split("#", 1)[0]).resolve()
        assert path.exists(), f"{page.name}: link to {target} does not exist"


@pytest.mark.parametrize("page", [README, *PAGES], ids=lambda p: str(p.relative_to(ROOT)))
def test_no_page_speaks_of_issue_numbers(page: Path):
    found = re.findall(r"(?i)\bissues?[ -]?#?\d+", page.read_text())
    assert not found, f"{page.name}: tracker labels {found}"


@pytest.mark.parametrize("page", [README, *PAGES], ids=lambda p: str(p.relative_to(ROOT)))
def test_python_examples_parse_and_import_what_they_name(page: Path):
    for block in _python_blocks(page.read_text()):
        tree = ast.parse(block)  # a syntax error in an example fails here
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("sb3_mapf"):
                module = importlib.import_module(node.module)
                for alias in node.names:
                    assert hasattr(module, alias.name) or importlib.util.find_spec(
                        f"{node.module}.{alias.name}"
                    ), f"{page.name}: `from {node.module} import {alias.name}` fails"
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.startswith("sb3_mapf"):
                        importlib.import_module(alias.name)
