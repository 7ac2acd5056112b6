"""``spherekit demo``: every file written, readable pictures, sensible numbers, --force, no torch needed."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import spherekit as sk
from spherekit.cli.demo import OUTPUT_FILES, run_demo
from spherekit.io import read_flow
from spherekit.viz import error_map, flow_to_color, saturation_radius

from .helpers import assert_user_error, read_png, run_cli


def test_demo_writes_every_file_and_reports(tmp_path, capsys):
    out = tmp_path / "demo"
    code, stdout, err = run_cli(capsys, "demo", "--out", out, "--size", 16)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    for name in OUTPUT_FILES:
        assert name in stdout
    for key in ("round trip", "mean EPE", "equator", "poles", "sepe (mrad)", "time:"):
        assert key in stdout
    assert read_png(out / "image1.png").shape == (3, 16, 32)
    np.testing.assert_array_equal(read_png(out / "image1_orthogonal.png"),
                                  sk.orthogonal_view(read_png(out / "image1.png")))
    assert read_flow(out / "flow_orthogonal.flo").shape == (2, 16, 32)


def test_demo_numbers(tmp_path):
    lines: list[str] = []
    r = run_demo(tmp_path, 32, echo=lines.append)
    assert r["size"] == (32, 64)
    # the converted flow agrees with the orthogonal ground truth rendered in that view
    assert r["conversion"]["mean"] < 0.05 and r["round_trip"]["mean"] < 0.05
    m = r["metrics"]
    assert set(m.values) >= {"all", "equator", "poles"}
    # 0.5 px noise per component: mean EPE = 0.5 * sqrt(pi / 2) ≈ 0.627 px in every region
    for region in ("all", "equator", "poles"):
        assert abs(m[region]["epe"] - 0.627) < 0.06
    # the same pixel error is a smaller angle near the poles (SEPE in mrad)
    assert m["poles"]["sepe"] < m["equator"]["sepe"]
    pred, gt = read_flow(tmp_path / "pred.flo"), read_flow(tmp_path / "flow.flo")
    assert abs(float(np.hypot(*(pred - gt)).mean()) - m["all"]["epe"]) < 1e-3
    assert any("round trip" in line for line in lines)


def test_demo_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "demo"
    assert run_cli(capsys, "demo", "--out", out, "--size", 8)[0] == 0
    before = (out / "flow.flo").read_bytes()
    code, _, err = run_cli(capsys, "demo", "--out", out, "--size", 16)
    assert_user_error(code, err, "already exists", "--force")
    assert (out / "flow.flo").read_bytes() == before
    assert run_cli(capsys, "demo", "--out", out, "--size", 16, "--force")[0] == 0
    assert read_flow(out / "flow.flo").shape == (2, 16, 32)


def test_demo_bad_arguments(tmp_path, capsys):
    code, _, err = run_cli(capsys, "demo", "--out", tmp_path, "--size", 4)
    assert_user_error(code, err, "argument --size: must be an integer >= 8, got 4")
    code, _, err = run_cli(capsys, "demo", "--out", tmp_path, "--size", "big")
    assert_user_error(code, err, "argument --size: must be an integer, got 'big'")
    code, _, err = run_cli(capsys, "demo", "--out", tmp_path, "--seed", -1)
    assert_user_error(code, err, "argument --seed: must be an integer >= 0, got -1")
    code, _, err = run_cli(capsys, "demo", "--out", tmp_path, "--size", 100000)
    assert_user_error(code, err, "--size 100000:", "needs about", "TiB of memory")
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "file").write_text("x")
    code, _, err = run_cli(capsys, "demo", "--out", tmp_path / "file", "--size", 8)
    assert_user_error(code, err, "must be a folder")


@pytest.mark.parametrize("blocked", [("torch", "kornia"), ("torch", "kornia", "matplotlib")])
def test_demo_runs_without_torch(tmp_path, blocked):
    script = textwrap.dedent(f"""
        import sys

        class _Block:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in {blocked!r}:
                    raise ImportError(name + " is blocked in this test")
                return None

        sys.meta_path.insert(0, _Block())
        from spherekit.cli import main
        code = main(["demo", "--out", {str(tmp_path / "demo")!r}, "--size", "8"])
        assert code == 0, code
        assert not [m for m in sys.modules if m.split(".")[0] in {blocked!r}]
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    if "matplotlib" in blocked:  # the plot is skipped, with a note; everything else is written
        assert f"wrote {len(OUTPUT_FILES) - 1} files" in res.stdout and "matplotlib is not installed" in res.stdout
        assert not (tmp_path / "demo" / "error_vs_latitude.png").exists()
    else:
        assert f"wrote {len(OUTPUT_FILES)} files" in res.stdout


def _bottom_left(png: np.ndarray, image: np.ndarray) -> np.ndarray:
    """The block of ``png`` where ``image`` sits under the title (bottom left)."""
    return png[:, png.shape[1] - image.shape[1]:, :image.shape[2]]


def test_demo_pictures_carry_their_legends(tmp_path, capsys):
    """Titles, colour wheels and colour bars are in the pictures; the colours follow the library's rules."""
    r = run_demo(tmp_path / "demo", 16, echo=lambda line: None)
    out = tmp_path / "demo"
    flow, flow_o = read_flow(out / "flow.flo"), read_flow(out / "flow_orthogonal.flo")
    pred = read_flow(out / "pred.flo")
    radius = saturation_radius(np.stack([flow, flow_o]))  # the default rule, over both views
    assert r["max_flow_px"] == radius
    for name, f in (("flow.png", flow), ("flow_orthogonal.png", flow_o)):
        png, expected = read_png(out / name), flow_to_color(f, max_radius=radius, legend=True)
        assert png.shape[1] > expected.shape[1]  # a title above
        np.testing.assert_array_equal(_bottom_left(png, expected), expected)
    for name, metric in (("pred_error.png", "epe"), ("pred_error_sepe.png", "sepe")):
        png, expected = read_png(out / name), error_map(pred, flow, metric=metric, legend=True)
        np.testing.assert_array_equal(_bottom_left(png, expected), expected)
    # the same data through `spherekit viz --gt --legend` gives the same error map and colour bar
    code, _, err = run_cli(capsys, "viz", out / "pred.flo", tmp_path / "p.png", "--gt", out / "flow.flo", "--legend")
    assert code == 0, err
    np.testing.assert_array_equal(_bottom_left(read_png(out / "pred_error.png"), read_png(tmp_path / "p_error.png")),
                                  read_png(tmp_path / "p_error.png"))
    code, _, err = run_cli(capsys, "viz", out / "flow.flo", tmp_path / "f.png", "--legend", "--max-radius",
                           repr(radius))
    assert code == 0, err
    np.testing.assert_array_equal(_bottom_left(read_png(out / "flow.png"), read_png(tmp_path / "f.png")),
                                  read_png(tmp_path / "f.png"))


def test_demo_shows_tanimg_dis_on_its_pair(tmp_path):
    """The demo estimates its pair's flow with the weight-free tanimg-dis and prints its errors by region.

    Bound: the worst per-pair ratio of tanimg-dis's EPE to zero flow's on the ablations' held-out pairs with
    rotations of 3-8° (docs/baselines.md; the demo turns the camera by 6.7°), by region.
    """
    pytest.importorskip("torch")
    pytest.importorskip("cv2")
    lines: list[str] = []
    r = run_demo(tmp_path, 32, echo=lines.append)
    gt = read_flow(tmp_path / "flow.flo")
    zero = sk.metrics.flow_metrics(np.zeros_like(gt), gt, protocol="prior")
    for region, worst in (("equator", 0.364), ("poles", 0.481), ("all", 0.408)):
        assert r["dis"][region]["epe"] < worst * zero[region]["epe"], region
    assert any(line.startswith("tanimg-dis (OpenCV DIS on 80 tangent images") for line in lines)
    assert "tanimg-dis" in r["seconds"]
