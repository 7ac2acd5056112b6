"""``spherekit convert-flow``: primitive ⇄ orthogonal and general rotations, files and folders, errors."""

from __future__ import annotations

import numpy as np
import pytest

import spherekit as sk
from spherekit.flowfields import convert_flow, rotation_flow
from spherekit.io import read_flow, write_flow, write_kitti_flow

from .helpers import assert_user_error, rotation_flow_field, run_cli, smooth_image, write_png

H, W = 16, 32
Q = sk.euler_to_matrix(np.array([8.0, 4.0, 0.0]), "zyx", frame="intrinsic", degrees=True)


def test_to_ortho_matches_the_exact_orthogonal_flow(tmp_path, capsys):
    write_flow(tmp_path / "f.flo", rotation_flow_field(H, W))
    code, out, err = run_cli(capsys, "convert-flow", tmp_path / "f.flo", tmp_path / "o.flo", "--to", "ortho")
    assert code == 0, err
    assert "o.flo" in out
    exact = np.asarray(rotation_flow(sk.R_ORTHO.T @ Q @ sk.R_ORTHO, H, W))
    assert np.abs(read_flow(tmp_path / "o.flo") - exact).max() < 0.25


def test_round_trip_and_default_from(tmp_path, capsys):
    flow = rotation_flow_field(32, 64)
    write_flow(tmp_path / "f.npy", flow)
    assert run_cli(capsys, "convert-flow", tmp_path / "f.npy", tmp_path / "o.npz", "--to", "ortho")[0] == 0
    # --to prim defaults to --from ortho
    assert run_cli(capsys, "convert-flow", tmp_path / "o.npz", tmp_path / "b.pfm", "--to", "prim")[0] == 0
    back = read_flow(tmp_path / "b.pfm")
    err = np.hypot(*(back - flow))
    assert err.mean() < 0.02 and err.max() < 0.2


def test_general_rotation_from_ortho(tmp_path, capsys):
    flow = rotation_flow_field(H, W)
    write_flow(tmp_path / "f.flo", flow)
    code, out, err = run_cli(capsys, "convert-flow", tmp_path / "f.flo", tmp_path / "g.flo", "--from", "ortho",
                             "--axis-angle", "0", "0", "20", "--degrees")
    assert code == 0, err
    R = sk.R_ORTHO.T @ sk.rotation_z(np.radians(20))  # from the orthogonal view to the view rotated by R_z(20°)
    np.testing.assert_allclose(read_flow(tmp_path / "g.flo"), np.asarray(convert_flow(flow, R)), atol=1e-4)


def test_kitti_png_keeps_invalid_pixels_invalid(tmp_path, capsys):
    from spherekit.io import read_kitti_flow

    flow = rotation_flow_field(H, W)
    valid = np.ones((H, W), bool)
    valid[5:8, 10:14] = False
    write_kitti_flow(tmp_path / "f.png", flow, valid)
    code, _, err = run_cli(capsys, "convert-flow", tmp_path / "f.png", tmp_path / "o.png", "--to", "ortho")
    assert code == 0, err
    _, v = read_kitti_flow(tmp_path / "o.png")
    assert 0 < (~v).sum() < H * W // 4  # the hole moved into the orthogonal view, the rest is valid


def test_folder_skips_images_and_other_files(tmp_path, capsys):
    src = tmp_path / "data"
    (src / "scene1").mkdir(parents=True)
    write_flow(src / "scene1" / "0001.flo", rotation_flow_field(H, W))
    write_flow(src / "scene1" / "0002.flo", rotation_flow_field(H, W, (3.0, 0.0, 1.0)))
    write_png(src / "scene1" / "0001.png", smooth_image(H, W))  # an 8-bit image, not a KITTI flow
    (src / "README").write_text("x")
    code, out, err = run_cli(capsys, "convert-flow", src, tmp_path / "out", "--to", "ortho")
    assert code == 0, err
    assert "wrote 2 flow(s)" in out and "skipped 2" in out
    assert sorted(p.name for p in (tmp_path / "out" / "scene1").iterdir()) == ["0001.flo", "0002.flo"]


def test_force(tmp_path, capsys):
    write_flow(tmp_path / "f.flo", rotation_flow_field(H, W))
    write_flow(tmp_path / "o.flo", np.zeros((2, H, W), np.float32))
    code, _, err = run_cli(capsys, "convert-flow", tmp_path / "f.flo", tmp_path / "o.flo", "--to", "ortho")
    assert_user_error(code, err, "already exists", "--force")
    assert np.abs(read_flow(tmp_path / "o.flo")).max() == 0
    assert run_cli(capsys, "convert-flow", tmp_path / "f.flo", tmp_path / "o.flo", "--to", "ortho", "--force")[0] == 0
    assert np.abs(read_flow(tmp_path / "o.flo")).max() > 0


@pytest.mark.parametrize("args, fragment", [
    (["--to", "ortho", "--from", "ortho"], "nothing to convert"),
    (["--to", "sideways"], "invalid choice"),
    (["--to", "ortho", "--euler", "zyx", "1", "2", "3"], "not allowed with"),
    ([], "one of the arguments"),
])
def test_bad_options(tmp_path, capsys, args, fragment):
    write_flow(tmp_path / "f.flo", rotation_flow_field(H, W))
    code, _, err = run_cli(capsys, "convert-flow", tmp_path / "f.flo", tmp_path / "o.flo", *args)
    assert_user_error(code, err, fragment)


def test_missing_and_wrong_format(tmp_path, capsys):
    code, _, err = run_cli(capsys, "convert-flow", tmp_path / "nope.flo", tmp_path / "o.flo", "--to", "ortho")
    assert_user_error(code, err, "not found")
    (tmp_path / "f.txt").write_text("1 2 3")
    code, _, err = run_cli(capsys, "convert-flow", tmp_path / "f.txt", tmp_path / "o.flo", "--to", "ortho")
    assert_user_error(code, err, "unsupported file type '.txt'")
    write_flow(tmp_path / "f.flo", rotation_flow_field(H, W))
    code, _, err = run_cli(capsys, "convert-flow", tmp_path / "f.flo", tmp_path / "o.jpg", "--to", "ortho")
    assert_user_error(code, err, "not a flow file")
    (tmp_path / "bad.pfm").write_bytes(b"PF\n4 4\n-1.0\n" + b"\0" * 10)
    code, _, err = run_cli(capsys, "convert-flow", tmp_path / "bad.pfm", tmp_path / "o.flo", "--to", "ortho")
    assert_user_error(code, err, "bad.pfm")
    assert not (tmp_path / "o.flo").exists()
    (tmp_path / "empty").mkdir()
    code, _, err = run_cli(capsys, "convert-flow", tmp_path / "empty", tmp_path / "o", "--to", "ortho")
    assert_user_error(code, err, "no flow files")


@pytest.mark.parametrize("mode", ["nearest", "bicubic"])
def test_mode_reaches_convert_flow(tmp_path, capsys, mode):
    flow = rotation_flow_field(H, W)
    write_flow(tmp_path / "f.flo", flow)
    assert run_cli(capsys, "convert-flow", tmp_path / "f.flo", tmp_path / "c.flo", "--to", "ortho", "--mode", mode)[0] == 0
    assert run_cli(capsys, "rotate", tmp_path / "f.flo", tmp_path / "r.flo", "--ortho", "--mode", mode)[0] == 0
    expected = np.asarray(convert_flow(flow, sk.R_ORTHO, mode=mode))
    np.testing.assert_allclose(read_flow(tmp_path / "c.flo"), expected, atol=1e-4)
    np.testing.assert_allclose(read_flow(tmp_path / "r.flo"), expected, atol=1e-4)


def test_conversion_rotation_without_a_target_is_a_user_error():
    import argparse

    from spherekit.cli import CLIError
    from spherekit.cli.convert_flow import conversion_rotation

    with pytest.raises(CLIError, match="--to, --euler or --axis-angle"):
        conversion_rotation(argparse.Namespace(to=None, from_view=None))
