"""The documentation's figure script runs (the site build itself: tests/test_docs_build.py)."""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_figure_script_runs(tmp_path):
    pytest.importorskip("matplotlib")
    r = subprocess.run([sys.executable, str(REPO / "docs" / "make_figures.py"), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "pixel_grid.png").stat().st_size > 10_000
    assert (tmp_path / "orthogonal_view.png").stat().st_size > 10_000
    assert (tmp_path / "flow_pictures.png").stat().st_size > 10_000
