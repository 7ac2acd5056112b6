"""User documentation and docstrings read as the site renders them, and cite only what a clone has.

* No page or docstring cites the development checkout's outside files (`shared/...`,
  `CONVENTIONS.md`): the contract is docs/conventions.md, the fixtures are in tests/fixtures/.
* Docstrings are Markdown: no reStructuredText double backticks or Sphinx roles (`:func:` ...),
  which the site would show literally.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGES = sorted([REPO / "README.md", *(REPO / "docs").rglob("*.md")])
SOURCES = sorted((REPO / "spherekit").rglob("*.py"))
OUTSIDE = re.compile(r"shared/|CONVENTIONS\.md")
REST = re.compile(r"``|:(?:py:)?(?:func|meth|class|data|attr|mod|exc|obj|const|ref):`")
# Converted by the same script in a later change; every other module is Markdown already.


def rel(path: Path) -> str:
    return path.relative_to(REPO).as_posix()


def hits(path: Path, pattern: re.Pattern) -> list[str]:
    """`file:line: text` for every line of `path` that `pattern` matches."""
    lines = path.read_text(encoding="utf-8").splitlines()
    return [f"{rel(path)}:{i}: {line.strip()}" for i, line in enumerate(lines, 1) if pattern.search(line)]


def test_the_patterns_catch_what_they_are_for():
    assert OUTSIDE.search("see ../shared/fixtures/README.txt") and OUTSIDE.search("(`CONVENTIONS.md`)")
    assert not OUTSIDE.search("the contract is docs/conventions.md; shared by both branches")
    assert REST.search("``x``") and REST.search(":func:`spherekit.rotate_erp`")
    assert REST.search(":class:`~spherekit.ERP`") and REST.search(":py:meth:`grid.prepare`")
    assert not REST.search("[`rotate_erp`][spherekit.rotate_erp] and `code`")


@pytest.mark.parametrize("path", PAGES + SOURCES, ids=rel)
def test_no_outside_paths(path):
    found = hits(path, OUTSIDE)
    assert not found, "cite docs/conventions.md or tests/fixtures/ instead:\n" + "\n".join(found)


@pytest.mark.parametrize("path", SOURCES, ids=rel)
def test_docstrings_are_markdown(path):
    found = hits(path, REST)
    assert not found, "use `code` and [`name`][spherekit.full.name] (mkdocstrings autorefs):\n" + "\n".join(found)
