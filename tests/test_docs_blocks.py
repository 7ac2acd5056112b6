"""Every python block of README.md and docs/ runs as written.

Page by page, the blocks of one page run in order in one namespace, in a temporary working folder
(so that files a block writes are seen by the next block and nothing lands in the checkout). A
block that needs a file users must bring themselves starts with the line `# not run`.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGES = sorted([REPO / "README.md", *(REPO / "docs").rglob("*.md")])
_BLOCK = re.compile(r"^```python[^\n]*\n(.*?)^```", re.M | re.S)
NOT_RUN = "# not run"


def python_blocks(page: Path) -> list[tuple[int, str]]:
    """The python blocks of ``page``: (first line number, source), in page order."""
    text = page.read_text(encoding="utf-8")
    return [(text.count("\n", 0, m.start(1)) + 1, m.group(1)) for m in _BLOCK.finditer(text)]


def test_the_block_parser_finds_blocks():
    blocks = python_blocks(REPO / "README.md")
    assert blocks and all(src.strip() for _, src in blocks)


@pytest.mark.parametrize("page", [p for p in PAGES if python_blocks(p)], ids=lambda p: str(p.relative_to(REPO)))
def test_page_blocks_run(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__docs__"}
    for line, src in python_blocks(page):
        code = compile(src, f"{page.relative_to(REPO)}:{line}", "exec")  # every block at least parses
        if src.lstrip().startswith(NOT_RUN):
            continue
        try:
            exec(code, namespace)
        except Exception as exc:  # pragma: no cover - the failure message is the point
            pytest.fail(f"{page.relative_to(REPO)}, block at line {line} raised {type(exc).__name__}: {exc}")
