"""ruff and mypy report nothing (each test skips, naming the tool, when it is not installed)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINTED = ["spherekit", "tests", "benchmarks", "examples"]


def _tool(name: str) -> list[str]:
    """The command that runs `name`: its module with this interpreter, else the executable on PATH."""
    try:
        __import__(name)
        return [sys.executable, "-m", name]
    except ImportError:
        exe = shutil.which(name)
        if exe is None:
            pytest.skip(f"{name} is not installed (pip install spherekit[test])")
        return [exe]


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_ruff_reports_nothing():
    res = _run(_tool("ruff") + ["check", *LINTED])
    assert res.returncode == 0, res.stdout + res.stderr


@pytest.mark.slow
def test_mypy_reports_nothing():
    res = _run(_tool("mypy"))  # files and settings: [tool.mypy] in pyproject.toml
    assert res.returncode == 0, res.stdout + res.stderr
