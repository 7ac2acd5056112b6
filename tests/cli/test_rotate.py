"""``spherekit rotate``: images (uint8 kept), flows (converted, not resampled), folders, errors, --force."""

from __future__ import annotations

import numpy as np
import pytest

import spherekit as sk
from spherekit.flowfields import convert_flow, rotation_flow
from spherekit.io import read_flow, write_flow

from .helpers import assert_user_error, read_png, rotation_flow_field, run_cli, smooth_image, write_png


def test_ortho_image_equals_library_and_keeps_uint8(tmp_path, capsys):
    img = smooth_image(16, 32)
    src = write_png(tmp_path / "pano.png", img)
    code, out, err = run_cli(capsys, "rotate", src, tmp_path / "ortho.png", "--ortho")
    assert code == 0, err
    assert "ortho.png" in out
    got = read_png(tmp_path / "ortho.png")
    assert got.dtype == np.uint8
    np.testing.assert_array_equal(got, sk.orthogonal_view(img))


def test_ortho_then_prim_round_trip_is_close(tmp_path, capsys):
    img = smooth_image(32, 64)
    src = write_png(tmp_path / "pano.png", img)
    assert run_cli(capsys, "rotate", src, tmp_path / "o.png", "--ortho", "--mode", "bicubic")[0] == 0
    assert run_cli(capsys, "rotate", tmp_path / "o.png", tmp_path / "b.png", "--prim", "--mode", "bicubic")[0] == 0
    back = read_png(tmp_path / "b.png").astype(float)
    assert np.abs(back - img).mean() < 2.0  # a smooth image survives two resamplings (uint8 steps)


@pytest.mark.parametrize("mode", ["nearest", "bilinear", "bicubic"])
def test_euler_and_axis_angle_name_the_same_rotation(tmp_path, capsys, mode):
    img = smooth_image(16, 32, seed=1)
    src = write_png(tmp_path / "pano.png", img)
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert run_cli(capsys, "rotate", src, a, "--euler", "zyx", "30", "0", "0", "--degrees",
                   "--frame", "intrinsic", "--mode", mode)[0] == 0
    assert run_cli(capsys, "rotate", src, b, "--axis-angle", "0", "0", str(np.radians(30)), "--mode", mode)[0] == 0
    np.testing.assert_array_equal(read_png(a), read_png(b))
    expected = sk.rotate_erp(img, sk.rotation_z(np.radians(30)), mode=mode)
    np.testing.assert_array_equal(read_png(a), expected)


def test_euler_frames_differ_as_documented(tmp_path, capsys):
    img = smooth_image(16, 32, seed=2)
    src = write_png(tmp_path / "pano.png", img)
    angles = ["40", "20", "10"]
    for frame in ("intrinsic", "extrinsic"):
        code, _, err = run_cli(capsys, "rotate", src, tmp_path / f"{frame}.png", "--euler", "zyx", *angles,
                               "--degrees", "--frame", frame)
        assert code == 0, err
        R = sk.euler_to_matrix(np.array([40.0, 20.0, 10.0]), "zyx", frame=frame, degrees=True)
        np.testing.assert_array_equal(read_png(tmp_path / f"{frame}.png"), sk.rotate_erp(img, R))
    assert not np.array_equal(read_png(tmp_path / "intrinsic.png"), read_png(tmp_path / "extrinsic.png"))


@pytest.mark.parametrize("channels", [1, 4])
def test_grey_and_rgba_images_keep_their_channels(tmp_path, capsys, channels):
    img = smooth_image(16, 32)
    img = img[:1] if channels == 1 else np.concatenate([img, img[:1]])
    src = write_png(tmp_path / "pano.png", img)
    assert run_cli(capsys, "rotate", src, tmp_path / "o.png", "--ortho")[0] == 0
    np.testing.assert_array_equal(read_png(tmp_path / "o.png"), sk.orthogonal_view(img))


def test_16_bit_png_stays_16_bit(tmp_path, capsys):
    from spherekit.io import read_png as read_png16
    from spherekit.io import write_png as write_png16

    img = (smooth_image(16, 32).astype(np.uint16) * 257 + 3)  # uses the low byte too
    write_png16(tmp_path / "pano16.png", img)
    assert run_cli(capsys, "rotate", tmp_path / "pano16.png", tmp_path / "o16.png", "--ortho")[0] == 0
    got = read_png16(tmp_path / "o16.png")
    assert got.dtype == np.uint16
    np.testing.assert_array_equal(got, sk.orthogonal_view(img))
    code, _, err = run_cli(capsys, "rotate", tmp_path / "pano16.png", tmp_path / "o16.jpg", "--ortho")
    assert_user_error(code, err, "16-bit image can only be written as PNG")


def test_jpeg_in_and_out(tmp_path, capsys):
    from PIL import Image

    img = smooth_image(16, 32)
    Image.fromarray(img.transpose(1, 2, 0)).save(tmp_path / "pano.jpg", quality=95)
    code, _, err = run_cli(capsys, "rotate", tmp_path / "pano.jpg", tmp_path / "o.jpeg", "--ortho")
    assert code == 0, err
    got = read_png(tmp_path / "o.jpeg")
    assert got.shape == (3, 16, 32)
    ref = sk.orthogonal_view(read_png(tmp_path / "pano.jpg")).astype(float)
    assert np.abs(got - ref).mean() < 4.0  # JPEG is lossy


def test_flow_is_converted_not_resampled(tmp_path, capsys):
    H, W = 16, 32
    flow = rotation_flow_field(H, W)
    write_flow(tmp_path / "f.flo", flow)
    code, _, err = run_cli(capsys, "rotate", tmp_path / "f.flo", tmp_path / "o.pfm", "--ortho")
    assert code == 0, err
    got = read_flow(tmp_path / "o.pfm")
    np.testing.assert_allclose(got, np.asarray(convert_flow(flow, sk.R_ORTHO)), atol=1e-5)
    # the same camera rotation seen from the orthogonal view: R^T Q R (the contract)
    Q = sk.euler_to_matrix(np.array([8.0, 4.0, 0.0]), "zyx", frame="intrinsic", degrees=True)
    exact = np.asarray(rotation_flow(sk.R_ORTHO.T @ Q @ sk.R_ORTHO, H, W))
    assert np.abs(got - exact).max() < 0.25
    # resampling the flow like an image would be wrong: the components live in the old view's axes
    as_image = sk.orthogonal_view(flow)
    assert np.abs(as_image - exact).max() > 1.0


def test_kitti_flow_png_is_converted_as_a_flow(tmp_path, capsys):
    """A 16-bit KITTI flow PNG is detected by its content and converted, never resampled like an image."""
    from spherekit.io import read_kitti_flow, write_kitti_flow

    H, W = 16, 32
    flow = rotation_flow_field(H, W)
    valid = np.ones((H, W), bool)
    valid[3, 5] = False
    write_kitti_flow(tmp_path / "k.png", flow, valid=valid)
    stored = read_flow(tmp_path / "k.png")  # as the file holds it: quantised, NaN where invalid
    for out in ("o.flo", "o.png"):
        code, text, err = run_cli(capsys, "rotate", tmp_path / "k.png", tmp_path / out, "--ortho")
        assert code == 0, err
        assert "KITTI flow, converted" in text
    expected = np.asarray(convert_flow(stored, sk.R_ORTHO))
    got = read_flow(tmp_path / "o.flo")
    np.testing.assert_allclose(got[np.isfinite(expected)], expected[np.isfinite(expected)], atol=1e-5)
    assert np.isnan(got).sum() == np.isnan(expected).sum() > 0  # the invalid pixel stays invalid
    kitti, kitti_valid = read_kitti_flow(tmp_path / "o.png")
    assert kitti_valid.sum() == np.isfinite(expected).all(0).sum()
    np.testing.assert_allclose(kitti[:, kitti_valid], expected[:, kitti_valid], atol=1 / 64)
    # resampled as an image, the 16-bit channels would be the rotated picture of the encoded flow
    code, _, err = run_cli(capsys, "rotate", tmp_path / "k.png", tmp_path / "o.jpg", "--ortho")
    assert_user_error(code, err, "k.png is a flow, so OUT must be one too (got o.jpg)")


def test_folder_recursive_with_progress_and_skips(tmp_path, capsys):
    src = tmp_path / "in"
    (src / "seq").mkdir(parents=True)
    img = smooth_image(16, 32)
    write_png(src / "a.png", img)
    write_png(src / "seq" / "b.png", img[::-1].copy())
    write_flow(src / "seq" / "f.flo", rotation_flow_field(16, 32))
    (src / "notes.txt").write_text("not an image")
    code, out, err = run_cli(capsys, "rotate", src, tmp_path / "out", "--ortho")
    assert code == 0, err
    assert "2 image(s) and 1 flow(s)" in out and "skipped 1" in out
    np.testing.assert_array_equal(read_png(tmp_path / "out" / "seq" / "b.png"), sk.orthogonal_view(img[::-1].copy()))
    assert (tmp_path / "out" / "seq" / "f.flo").exists()
    assert not (tmp_path / "out" / "notes.txt").exists()


def test_force_protects_files(tmp_path, capsys):
    src = write_png(tmp_path / "pano.png", smooth_image())
    dst = tmp_path / "o.png"
    dst.write_bytes(b"keep me")
    code, _, err = run_cli(capsys, "rotate", src, dst, "--ortho")
    assert_user_error(code, err, "already exists", "--force")
    assert dst.read_bytes() == b"keep me"
    assert run_cli(capsys, "rotate", src, dst, "--ortho", "--force")[0] == 0
    assert read_png(dst).shape == (3, 16, 32)


def test_force_protects_folders_before_writing_anything(tmp_path, capsys):
    src = tmp_path / "in"
    src.mkdir()
    write_png(src / "a.png", smooth_image())
    write_png(src / "b.png", smooth_image(seed=3))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "b.png").write_bytes(b"keep me")
    code, _, err = run_cli(capsys, "rotate", src, tmp_path / "out", "--prim")
    assert_user_error(code, err, "b.png", "--force")
    assert not (tmp_path / "out" / "a.png").exists()
    assert (tmp_path / "out" / "b.png").read_bytes() == b"keep me"


def test_missing_input(tmp_path, capsys):
    code, _, err = run_cli(capsys, "rotate", tmp_path / "nope.png", tmp_path / "o.png", "--ortho")
    assert_user_error(code, err, "not found", "nope.png")


@pytest.mark.parametrize("name, content, fragment", [
    ("pano.bmp", b"BM....", "unsupported file type '.bmp'"),
    ("pano.png", b"this is not a png", "not a readable PNG/JPEG"),
    ("flow.flo", b"PIEH\x01\x00", "truncated"),
])
def test_wrong_formats(tmp_path, capsys, name, content, fragment):
    (tmp_path / name).write_bytes(content)
    out = tmp_path / ("o" + (".flo" if name.endswith(".flo") else ".png"))
    code, _, err = run_cli(capsys, "rotate", tmp_path / name, out, "--ortho")
    assert_user_error(code, err, fragment)
    assert not out.exists()


def test_image_to_flow_mismatch(tmp_path, capsys):
    src = write_png(tmp_path / "pano.png", smooth_image())
    code, _, err = run_cli(capsys, "rotate", src, tmp_path / "o.flo", "--ortho")
    assert_user_error(code, err, "an image", "o.flo")


@pytest.mark.parametrize("args, fragment", [
    (["--euler", "zyq", "1", "2", "3", "--frame", "intrinsic"], "three letters"),
    (["--euler", "zyx", "1", "two", "3", "--frame", "intrinsic"], "must be numbers"),
    (["--euler", "zyx", "1", "2", "3"], "--frame"),
    ([], "one of the arguments"),
    (["--ortho", "--prim"], "not allowed with"),
    (["--ortho", "--mode", "cubic"], "invalid choice"),
])
def test_bad_rotation_options(tmp_path, capsys, args, fragment):
    src = write_png(tmp_path / "pano.png", smooth_image())
    code, _, err = run_cli(capsys, "rotate", src, tmp_path / "o.png", *args)
    assert_user_error(code, err, fragment)


def test_debug_shows_the_exception(tmp_path, capsys):
    with pytest.raises(Exception, match="not found"):
        run_cli(capsys, "rotate", tmp_path / "nope.png", tmp_path / "o.png", "--ortho", "--debug")
