"""The README and docs/ pages: short README, working links, importable examples, no tracker labels."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import re
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = sorted((ROOT / "docs").rglob("*.md"))  # guides, results/, journal/
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.S)


def test_every_readme_section_links_to_its_page():  # its size and commands: tests/test_doc_kinds.py
    sections = re.split(r"(?m)^## ", README.read_text())[1:]
    assert sections
    for section in sections:
        assert re.search(r"\]\((docs/|tune/)", section), f"section {section.splitlines()[0]!r} links no page"


def _anchors(text: str) -> Iterator[str]:
    """The anchors GitHub gives a page's headings: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"(?ms)^```.*?^```", "", text)  # a "# comment" in a code block is no heading
    seen: dict[str, int] = {}
    for heading in re.findall(r"(?m)^#{1,6} (.+)$", text):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        seen[slug] = seen.get(slug, -1) + 1
        yield slug if seen[slug] == 0 else f"{slug}-{seen[slug]}"


@pytest.mark.parametrize("page", [README, *PAGES], ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page: Path):
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", target):
            continue
        file, _, anchor = target.partition("#")
        path = (page.parent / file).resolve() if file else page
        assert path.exists(), f"{page.name}: link to {target} does not exist"
        if anchor and path.suffix == ".md":
            assert anchor in set(_anchors(path.read_text())), f"{page.name}: {target} names no heading"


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
