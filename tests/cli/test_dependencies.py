"""Missing optional dependencies: every command names the extra to install; make-dataset needs no torch."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import tomllib

from spherekit.cli import EXTRAS, install_hint

from .helpers import run_without, smooth_image, write_png

ROOT = Path(__file__).resolve().parents[2]

#: distribution name -> import name, where they differ
_IMPORT_NAMES = {"pillow": "PIL"}


def test_extras_table_matches_pyproject():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    from_pyproject = {}
    for extra in ("torch", "io", "metrics"):
        for requirement in extras[extra]:
            dist = requirement.split(">")[0].split("=")[0].split("[")[0].strip().lower()
            from_pyproject[_IMPORT_NAMES.get(dist, dist)] = extra
    assert EXTRAS == from_pyproject


def test_install_hint():
    exc = ModuleNotFoundError("No module named 'torch'", name="torch")
    assert install_hint(exc).endswith('install it with pip install "spherekit[torch]"')
    exc = ModuleNotFoundError("No module named 'PIL.Image'", name="PIL.Image")
    assert 'needs pillow; install it with pip install "spherekit[io]"' in install_hint(exc)
    assert install_hint(ImportError("reading images needs pillow: pip install 'spherekit[io]'")).count("pip") == 1
    assert install_hint(ModuleNotFoundError("No module named 'foo'", name="foo")).endswith("(a dependency is missing)")


def _one_line_error(res, command: str) -> str:
    assert res.returncode == 2, (res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"spherekit {command}: error: "), res.stderr
    return lines[0]


@pytest.mark.parametrize("argv", [
    ["flow", "a.png", "b.png", "o.flo"],
    ["train", "--dataset", "synthetic", "--save-dir", "run"],
    ["evaluate", "--checkpoint", "c.pth", "--dataset", "synthetic"],
])
def test_model_commands_without_torch_name_the_extra(tmp_path, argv):
    res = run_without(("torch",), argv, cwd=tmp_path)
    line = _one_line_error(res, argv[0])
    assert 'this command needs torch; install it with pip install "spherekit[torch]"' in line
    assert list(tmp_path.iterdir()) == []


def test_flow_help_needs_no_torch(tmp_path):
    """`spherekit flow --help` declares its options without torch (`spherekit.cli._flow_options`)."""
    res = run_without(("torch",), ["flow", "--help"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "--model" in res.stdout and "tanimg-dis" in res.stdout


def test_image_commands_without_pillow_name_the_extra(tmp_path):
    """PNG files need no pillow (spherekit.read_image reads them itself); JPEG files do."""
    pytest.importorskip("PIL")
    write_png(tmp_path / "a.png", smooth_image())
    res = run_without(("PIL",), ["rotate", "a.png", "o.png", "--ortho"], cwd=tmp_path)
    assert res.returncode == 0 and (tmp_path / "o.png").is_file(), res.stderr
    res = run_without(("PIL",), ["rotate", "a.png", "o.jpg", "--ortho"], cwd=tmp_path)
    assert "spherekit[io]" in _one_line_error(res, "rotate")
    assert not (tmp_path / "o.jpg").exists()
    res = run_without(("PIL",), ["make-dataset", "data", "--sequences", "1", "--frames", "2", "--height", "8"],
                      cwd=tmp_path)
    assert "spherekit[io]" in _one_line_error(res, "make-dataset")


def test_make_dataset_without_torch(tmp_path):
    """The writer renders with numpy (and pillow for the frames): torch is never imported."""
    res = run_without(("torch",), ["make-dataset", tmp_path / "d", "--sequences", "1", "--frames", "2",
                                   "--height", "8", "--orthogonal"])
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("imported: []")
    assert "wrote 1 sequence(s) of 2 frames (8 x 16)" in res.stdout
    scene = tmp_path / "d" / "Flow360" / "train" / "synthetic"
    assert sorted(p.relative_to(scene).as_posix() for p in scene.rglob("*.*")) == [
        "flow/000/000000.flo", "flow_orthogonal/000/000000.flo", "img/000/000000.jpg", "img/000/000001.jpg"]


def test_data_package_imports_without_torch():
    code = ("import sys; sys.modules['torch'] = None  # `import torch` fails\n"
            "import spherekit.data as d, spherekit.data.writer as w\n"
            "print(d.sample_motion.__module__, w.write_dataset.__name__)")
    import subprocess

    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["spherekit.data.motion", "write_dataset"]
