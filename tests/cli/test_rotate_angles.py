"""`spherekit rotate --yaw/--pitch/--roll`: the camera angle convention on the command line."""

from __future__ import annotations

import numpy as np
import pytest

import spherekit as sk

from .helpers import assert_user_error, run_cli, smooth_image, write_png


def _read(path):
    from PIL import Image

    return np.asarray(Image.open(path)).transpose(2, 0, 1)


def test_yaw_pitch_roll_rotate_by_view_rotation(tmp_path, capsys):
    img = smooth_image(16, 32)
    src = write_png(tmp_path / "pano.png", img)
    code, out, err = run_cli(capsys, "rotate", src, tmp_path / "v.png", "--yaw", "30", "--pitch", "20",
                             "--roll", "-10")
    assert code == 0, err
    np.testing.assert_array_equal(_read(tmp_path / "v.png"), sk.rotate_erp(img, sk.view_rotation(30, 20, -10)))


@pytest.mark.parametrize("args, angles", [(["--pitch", "20"], (0, 20, 0)), (["--roll", "15"], (0, 0, 15)),
                                          (["--yaw", "-45", "--degrees"], (-45, 0, 0))])
def test_each_angle_alone_defaults_the_others_to_zero(tmp_path, capsys, args, angles):
    img = smooth_image(16, 32)
    src = write_png(tmp_path / "pano.png", img)
    code, _, err = run_cli(capsys, "rotate", src, tmp_path / "v.png", *args)
    assert code == 0, err
    np.testing.assert_array_equal(_read(tmp_path / "v.png"), sk.rotate_erp(img, sk.view_rotation(*angles)))


def test_the_output_centre_shows_longitude_yaw_latitude_pitch(tmp_path, capsys):
    H, W = 32, 64
    lon, lat = sk.pixel_to_lonlat(*sk.pixel_grid(H, W), H, W)
    spot = np.asarray(sk.lonlat_to_ray(np.radians(90.0), np.radians(45.0)))
    img = np.exp(-30 * (1 - np.asarray(sk.lonlat_to_ray(lon, lat)) @ spot))
    src = write_png(tmp_path / "pano.png", np.round(255 * np.stack([img] * 3)).astype(np.uint8))
    assert run_cli(capsys, "rotate", src, tmp_path / "v.png", "--yaw", "90", "--pitch", "45")[0] == 0
    out = _read(tmp_path / "v.png")[0].astype(float)
    r, c = np.unravel_index(np.argmax(out), out.shape)
    assert abs(r - (H - 1) / 2) <= 1 and abs(c - (W - 1) / 2) <= 1      # the spot is at the centre now


def test_old_options_still_work(tmp_path, capsys):
    img = smooth_image(16, 32)
    src = write_png(tmp_path / "pano.png", img)
    assert run_cli(capsys, "rotate", src, tmp_path / "o.png", "--ortho")[0] == 0
    np.testing.assert_array_equal(_read(tmp_path / "o.png"), sk.orthogonal_view(img))


@pytest.mark.parametrize("args, fragment", [
    (["--yaw", "30", "--ortho"], "not allowed with"),
    (["--pitch", "1", "--euler", "zyx", "1", "2", "3", "--frame", "intrinsic"], "not allowed with"),
    (["--yaw", "nan"], "finite"),
    (["--yaw", "east"], "invalid float value"),
    ([], "--yaw/--pitch/--roll"),
])
def test_bad_angle_options(tmp_path, capsys, args, fragment):
    src = write_png(tmp_path / "pano.png", smooth_image())
    code, _, err = run_cli(capsys, "rotate", src, tmp_path / "o.png", *args)
    assert_user_error(code, err, fragment)
