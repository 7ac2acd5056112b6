"""The documentation builds without warnings (mkdocs --strict), and its figure script runs."""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_mkdocs_build_strict(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(tmp_path / "site")],
                       cwd=REPO, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "site" / "index.html").exists()


def test_figure_script_runs(tmp_path):
    pytest.importorskip("matplotlib")
    r = subprocess.run([sys.executable, str(REPO / "docs" / "make_figures.py"), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "pixel_grid.png").stat().st_size > 10_000
    assert (tmp_path / "orthogonal_view.png").stat().st_size > 10_000
    assert (tmp_path / "flow_pictures.png").stat().st_size > 10_000
