"""``spherekit viz``: colour coding, legends, error maps against a ground truth, errors and --force."""

from __future__ import annotations

import numpy as np
import pytest

from spherekit.io import write_flow
from spherekit.metrics import epe, sepe
from spherekit.viz import error_map, flow_to_color, saturation_radius

from .helpers import assert_user_error, read_png, rotation_flow_field, run_cli

H, W = 16, 32


def test_colour_coding_equals_flow_to_color(tmp_path, capsys):
    flow = rotation_flow_field(H, W)
    write_flow(tmp_path / "f.flo", flow)
    code, out, err = run_cli(capsys, "viz", tmp_path / "f.flo", tmp_path / "f.png", "--max-radius", "5")
    assert code == 0, err
    assert "saturated at 5 px" in out
    np.testing.assert_array_equal(read_png(tmp_path / "f.png"), flow_to_color(flow, max_radius=5.0))


def test_default_radius_is_the_library_rule(tmp_path, capsys):
    flow = rotation_flow_field(H, W)
    flow[:, 3, 4] = np.nan  # ignored by the rule, black in the picture
    write_flow(tmp_path / "f.pfm", flow)
    code, out, _ = run_cli(capsys, "viz", tmp_path / "f.pfm", tmp_path / "f.png")
    assert code == 0
    np.testing.assert_array_equal(read_png(tmp_path / "f.png"), flow_to_color(flow))
    r = saturation_radius(flow)
    assert r < 0.5 * float(np.nanmax(np.hypot(*flow)))  # not the largest magnitude (next to a pole)
    assert f"saturated at {r:.4g} px, the 95th percentile by solid angle" in out


def _write_pair(tmp_path, region, shift: float) -> tuple[np.ndarray, np.ndarray]:
    """``(pred, gt)``: a rotation flow and a copy shifted by ``shift`` px in ``region``, as pred.flo and gt.flo."""
    gt = rotation_flow_field(H, W)
    pred = gt.copy()
    pred[region] += shift
    write_flow(tmp_path / "gt.flo", gt)
    write_flow(tmp_path / "pred.flo", pred)
    return pred, gt


def test_legend_pictures_equal_the_library(tmp_path, capsys):
    pred, gt = _write_pair(tmp_path, np.s_[:, 2:5, 3:9], 0.7)
    code, _, err = run_cli(capsys, "viz", tmp_path / "pred.flo", tmp_path / "p.png", "--gt", tmp_path / "gt.flo",
                           "--legend")
    assert code == 0, err
    np.testing.assert_array_equal(read_png(tmp_path / "p.png"), flow_to_color(pred, legend=True))
    np.testing.assert_array_equal(read_png(tmp_path / "p_error.png"), error_map(pred, gt, legend=True))
    code, _, err = run_cli(capsys, "viz", tmp_path / "pred.flo", tmp_path / "q.png", "--max-radius", "3",
                           "--legend")
    assert code == 0, err
    np.testing.assert_array_equal(read_png(tmp_path / "q.png"), flow_to_color(pred, max_radius=3.0, legend=True))


def test_sepe_error_map(tmp_path, capsys):
    pred, gt = _write_pair(tmp_path, np.s_[0], 0.8)
    code, out, err = run_cli(capsys, "viz", tmp_path / "pred.flo", tmp_path / "p.png", "--gt", tmp_path / "gt.flo",
                             "--error-metric", "sepe", "--error-scale", "0.5")
    assert code == 0, err
    np.testing.assert_array_equal(read_png(tmp_path / "p_error.png"),
                                  error_map(pred, gt, metric="sepe", scale_px=0.5))
    assert f"mean SEPE {1000 * float(sepe(pred, gt).mean()):.4g} mrad over {H * W} valid pixels" in out


def test_error_map_against_ground_truth(tmp_path, capsys):
    pred, gt = _write_pair(tmp_path, np.s_[:, 2:5, 3:9], 3.0)
    code, out, err = run_cli(capsys, "viz", tmp_path / "pred.flo", tmp_path / "pred.png", "--gt", tmp_path / "gt.flo")
    assert code == 0, err
    np.testing.assert_array_equal(read_png(tmp_path / "pred_error.png"), error_map(pred, gt))
    expected = 3 * np.sqrt(2) * 18 / (H * W)
    assert f"mean EPE {expected:.4g} px" in out
    assert f"mean EPE {float(epe(pred, gt).mean()):.4g} px" in out  # the metrics module's number
    code, _, err = run_cli(capsys, "viz", tmp_path / "pred.flo", tmp_path / "p2.png", "--gt", tmp_path / "gt.flo",
                           "--error-out", tmp_path / "e.png", "--error-scale", "2")
    assert code == 0, err
    np.testing.assert_array_equal(read_png(tmp_path / "e.png"), error_map(pred, gt, scale_px=2.0))


def test_force_checks_both_outputs_first(tmp_path, capsys):
    write_flow(tmp_path / "f.flo", rotation_flow_field(H, W))
    (tmp_path / "f_error.png").write_bytes(b"keep")
    code, _, err = run_cli(capsys, "viz", tmp_path / "f.flo", tmp_path / "f.png", "--gt", tmp_path / "f.flo")
    assert_user_error(code, err, "f_error.png", "--force")
    assert not (tmp_path / "f.png").exists()
    code, _, _ = run_cli(capsys, "viz", tmp_path / "f.flo", tmp_path / "f.png", "--gt", tmp_path / "f.flo", "--force")
    assert code == 0


@pytest.mark.parametrize("extra, fragment", [
    (["--max-radius", "0"], "argument --max-radius: must be a finite number > 0, got 0"),
    (["--max-radius", "x"], "argument --max-radius: must be a number, got 'x'"),
    (["--max-radius", "nan"], "argument --max-radius: must be a finite number"),
    (["--error-scale", "-1"], "argument --error-scale: must be a finite number > 0"),
    (["--error-out", "e.png"], "--error-out needs --gt"),
    (["--gt", "missing.flo"], "--gt not found"),
    (["--gt", "f.flo", "--error-metric", "angular"], "invalid choice: 'angular'"),
])
def test_bad_options(tmp_path, capsys, extra, fragment):
    write_flow(tmp_path / "f.flo", rotation_flow_field(H, W))
    code, _, err = run_cli(capsys, "viz", tmp_path / "f.flo", tmp_path / "f.png", *extra)
    assert_user_error(code, err, fragment)


def test_wrong_inputs(tmp_path, capsys):
    code, _, err = run_cli(capsys, "viz", tmp_path / "nope.flo", tmp_path / "f.png")
    assert_user_error(code, err, "FLOW not found")
    write_flow(tmp_path / "f.flo", rotation_flow_field(H, W))
    code, _, err = run_cli(capsys, "viz", tmp_path / "f.flo", tmp_path / "f.flo2")
    assert_user_error(code, err, "OUT must be a .png or .jpg")
    write_flow(tmp_path / "small.flo", rotation_flow_field(8, 16))
    code, _, err = run_cli(capsys, "viz", tmp_path / "f.flo", tmp_path / "f.png", "--gt", tmp_path / "small.flo")
    assert_user_error(code, err, "differ in size")
    (tmp_path / "g.flo").write_bytes(b"XXXX" + b"\0" * 8)
    code, _, err = run_cli(capsys, "viz", tmp_path / "g.flo", tmp_path / "g.png")
    assert_user_error(code, err, "g.flo")


@pytest.mark.parametrize("channels", [3, 1, 4])
def test_a_picture_is_named_an_image_not_a_flow(tmp_path, capsys, channels):
    from .helpers import smooth_image, write_png

    img = smooth_image(H, W)
    write_png(tmp_path / "photo.png", img[:channels] if channels < 4 else np.concatenate([img, img[:1]]))
    code, _, err = run_cli(capsys, "viz", tmp_path / "photo.png", tmp_path / "f.png")
    assert_user_error(code, err, "photo.png is an image, not a flow", ".flo", "KITTI flow .png")
    assert "16-bit RGB, this one has" not in err
    assert not (tmp_path / "f.png").exists()
    write_png(tmp_path / "photo.jpg", img)
    code, _, err = run_cli(capsys, "viz", tmp_path / "photo.jpg", tmp_path / "f.png")
    assert_user_error(code, err, "photo.jpg is an image, not a flow")


def test_a_kitti_flow_png_still_reads(tmp_path, capsys):
    flow = rotation_flow_field(H, W)
    write_flow(tmp_path / "kitti.png", flow)
    code, out, err = run_cli(capsys, "viz", tmp_path / "kitti.png", tmp_path / "f.png", "--max-radius", "5")
    assert code == 0, err
    from spherekit.io import read_flow

    np.testing.assert_array_equal(read_png(tmp_path / "f.png"), flow_to_color(read_flow(tmp_path / "kitti.png"),
                                                                              max_radius=5.0))
