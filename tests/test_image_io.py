"""`read_image` / `write_image`: PNG (8/16 bit) and JPEG, grey to RGBA, floats, layouts, pillow or not, errors."""

from __future__ import annotations

import io
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import spherekit as sk
from spherekit.io import IMAGE_EXTENSIONS, ImageFileError, png_header, read_image, read_png, write_image, write_png

Image = pytest.importorskip("PIL.Image")


def _smooth(C: int = 3, H: int = 16, W: int = 32, seed: int = 0) -> np.ndarray:
    """A smooth float image `(C, H, W)` in [0.1, 0.9] (JPEG-friendly)."""
    d = np.asarray(sk.erp_rays(H, W))
    A = np.random.default_rng(seed).normal(size=(C, 3))
    return 0.5 + 0.4 * np.tanh(np.einsum("cj,hwj->chw", A, d))


def _as_layout(chw: np.ndarray, ca):
    if ca is None:
        return chw[0]
    return np.ascontiguousarray(np.moveaxis(chw, 0, -1)) if ca == -1 else chw


def _hide_pillow(monkeypatch) -> None:
    """pillow seen as not installed (until the test ends)."""
    for name in [m for m in sys.modules if m == "PIL" or m.startswith("PIL.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "PIL", None)


@pytest.fixture
def no_pillow(monkeypatch):
    _hide_pillow(monkeypatch)


# ---------------------------------------------------------------------------- round trips
@settings(deadline=None, max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(C=st.sampled_from([1, 2, 3, 4]), H=st.integers(1, 9), W=st.integers(1, 9),
       dtype=st.sampled_from([np.uint8, np.uint16]), ca=st.sampled_from([-3, -1, None]),
       seed=st.integers(0, 2**16))
def test_png_round_trips_exactly(tmp_path_factory, C, H, W, dtype, ca, seed):
    """Property: any grey/GA/RGB/RGBA 8- or 16-bit image is read back exactly, in every layout."""
    if ca is None:
        C = 1
    img = np.random.default_rng(seed).integers(0, np.iinfo(dtype).max, (C, H, W), endpoint=True).astype(dtype)
    p = tmp_path_factory.mktemp("png") / "a.png"
    write_image(p, _as_layout(img, ca), channel_axis=ca)
    assert png_header(p) == (8 * np.dtype(dtype).itemsize, {1: 0, 2: 4, 3: 2, 4: 6}[C])
    got = read_image(p, channel_axis=ca)
    assert got.dtype == dtype and got.flags.c_contiguous
    np.testing.assert_array_equal(got, _as_layout(img, ca))
    np.testing.assert_array_equal(read_image(p), img)                         # default: (C, H, W)


@settings(deadline=None, max_examples=30, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(C=st.sampled_from([1, 3, 4]), bits=st.sampled_from([8, 16]), fdtype=st.sampled_from([np.float32, np.float64]),
       seed=st.integers(0, 2**16))
def test_float_images_round_trip_to_half_a_level(tmp_path_factory, C, bits, fdtype, seed):
    """Property: floats in [0, 1] come back within half a quantisation level, and read as `round(v · max)`."""
    img = np.random.default_rng(seed).random((C, 5, 7)).astype(fdtype)
    img[0, 0, :3] = [0.0, 1.0, 0.5]
    p = tmp_path_factory.mktemp("float") / "f.png"
    write_image(p, img, bits=bits)
    top = 2**bits - 1
    raw = read_image(p)
    assert raw.dtype == (np.uint16 if bits == 16 else np.uint8)
    np.testing.assert_array_equal(raw, np.floor(img.astype(np.float64) * top + 0.5))
    back = read_image(p, dtype=np.float64)
    assert back.dtype == np.float64 and back.min() >= 0 and back.max() <= 1
    assert np.abs(back - img).max() <= 0.5 / top + 1e-7
    assert read_image(p, dtype="float32").dtype == np.float32
    assert read_image(p, dtype=np.float16).dtype == np.float16


@pytest.mark.parametrize("ca", [-3, -1, None])
@pytest.mark.parametrize("ext", [".jpg", ".jpeg", ".JPG"])
def test_jpeg_round_trip_is_close(tmp_path: Path, ca, ext):
    img = _smooth(1 if ca is None else 3)
    p = tmp_path / f"pano{ext}"
    write_image(p, _as_layout(img.astype(np.float32), ca), channel_axis=ca)
    got = read_image(p, channel_axis=ca, dtype=np.float32)
    assert got.shape == _as_layout(img, ca).shape
    assert np.abs(got - _as_layout(img, ca)).mean() < 4 / 255     # quality 95 (4:2:0 chroma) on a smooth image
    with Image.open(p) as im:
        assert im.format == "JPEG" and im.mode == ("L" if ca is None else "RGB")


def test_torch_tensors_are_written(tmp_path: Path):
    torch = pytest.importorskip("torch")
    img = torch.rand(3, 8, 16)
    write_image(tmp_path / "t.png", img.movedim(0, -1), channel_axis=-1)
    np.testing.assert_array_equal(read_image(tmp_path / "t.png"), np.floor(img.numpy() * 255 + 0.5))
    write_image(tmp_path / "b.png", img.to(torch.bfloat16))           # bfloat16: computed in float32
    assert read_image(tmp_path / "b.png").shape == (3, 8, 16)


def test_the_photo_of_the_bug_report_is_read_and_rotated_without_pillow_or_transposes(tmp_path: Path):
    """Regression: a user needed PIL and a transpose to get a panorama into `orthogonal_view`."""
    rgb = (_smooth() * 255).round().astype(np.uint8)
    Image.fromarray(np.ascontiguousarray(rgb.transpose(1, 2, 0))).save(tmp_path / "pano.png")
    pano = read_image(tmp_path / "pano.png", channel_axis=-1)
    assert pano.shape == (16, 32, 3)
    np.testing.assert_array_equal(np.moveaxis(sk.orthogonal_view(pano, channel_axis=-1), -1, 0),
                                  sk.orthogonal_view(rgb))


# ---------------------------------------------------------------------------- pillow interplay
def test_files_of_other_programs_are_read(tmp_path: Path):
    """Palette (with and without transparency), 1-bit, grey + alpha, RGBA and CMYK files."""
    rgb = (_smooth() * 255).round().astype(np.uint8).transpose(1, 2, 0).copy()
    pim = Image.fromarray(rgb)
    pal = pim.quantize(16)
    pal.save(tmp_path / "pal.png")
    np.testing.assert_array_equal(read_image(tmp_path / "pal.png", channel_axis=-1), np.asarray(pal.convert("RGB")))
    pal.save(tmp_path / "palt.png", transparency=0)
    assert read_image(tmp_path / "palt.png").shape == (4, 16, 32)
    bw = pim.convert("1")
    bw.save(tmp_path / "bw.png")
    got = read_image(tmp_path / "bw.png", channel_axis=None)
    assert got.dtype == np.uint8 and set(np.unique(got)) <= {0, 255}
    np.testing.assert_array_equal(got, np.asarray(bw.convert("L")))
    for mode, C in (("LA", 2), ("RGBA", 4)):
        pim.convert(mode).save(tmp_path / f"{mode}.png")
        np.testing.assert_array_equal(read_image(tmp_path / f"{mode}.png", channel_axis=-1),
                                      np.asarray(pim.convert(mode)).reshape(16, 32, C))
    pim.convert("CMYK").save(tmp_path / "cmyk.jpg")
    assert read_image(tmp_path / "cmyk.jpg").shape == (3, 16, 32)


def test_written_files_are_read_by_pillow(tmp_path: Path):
    img = (_smooth(4) * 255).round().astype(np.uint8)
    write_image(tmp_path / "rgba.png", img)
    with Image.open(tmp_path / "rgba.png") as im:
        assert im.mode == "RGBA"
        np.testing.assert_array_equal(np.asarray(im), img.transpose(1, 2, 0))


def test_16_bit_pngs_keep_their_low_bytes(tmp_path: Path):
    """pillow reads 16-bit RGB PNGs as 8-bit; spherekit's codec keeps all 16 bits, in and out."""
    img = (np.arange(3 * 4 * 8).reshape(3, 4, 8) * 257 + 3).astype(np.uint16)
    write_image(tmp_path / "a.png", img)
    np.testing.assert_array_equal(read_png(tmp_path / "a.png"), img)
    np.testing.assert_array_equal(read_image(tmp_path / "a.png", channel_axis=-1), img.transpose(1, 2, 0))
    write_png(tmp_path / "g.png", img[:1])
    np.testing.assert_array_equal(read_image(tmp_path / "g.png", channel_axis=None), img[0])


def test_without_pillow_pngs_still_work_and_jpegs_say_what_to_install(tmp_path: Path, no_pillow):
    img = (np.random.default_rng(0).random((3, 4, 8)) * 255).astype(np.uint8)
    write_image(tmp_path / "a.png", img)
    np.testing.assert_array_equal(read_image(tmp_path / "a.png"), img)
    with pytest.raises(ImportError, match=r'pip install "spherekit\[io\]"'):
        write_image(tmp_path / "a.jpg", img)
    (tmp_path / "b.jpg").write_bytes(b"\xff\xd8\xff")
    with pytest.raises(ImportError, match=r'reading a JPEG file needs pillow: pip install "spherekit\[io\]"'):
        read_image(tmp_path / "b.jpg")


def test_without_pillow_palette_pngs_name_the_install(tmp_path: Path, monkeypatch):
    Image.fromarray(np.zeros((4, 8, 3), np.uint8)).quantize(4).save(tmp_path / "pal.png")
    _hide_pillow(monkeypatch)
    with pytest.raises(ImageFileError, match=r"colour type 3.*pip install \"spherekit\[io\]\""):
        read_image(tmp_path / "pal.png")


# ---------------------------------------------------------------------------- values outside the range
def test_out_of_range_floats_are_clipped_with_a_warning(tmp_path: Path):
    img = np.array([[[-0.25, 0.5, 1.5, 1.0]]])
    with pytest.warns(UserWarning, match=r"2 values outside \[0, 1\] \(from -0\.25 to 1\.5\); they are clipped"):
        write_image(tmp_path / "c.png", img)
    np.testing.assert_array_equal(read_image(tmp_path / "c.png"), [[[0, 128, 255, 255]]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        write_image(tmp_path / "ok.png", np.clip(img, 0, 1))               # in range: no warning


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_floats_are_refused(tmp_path: Path, bad):
    img = np.zeros((1, 2, 2))
    img[0, 1, 1] = bad
    with pytest.raises(ValueError, match="NaN or infinite values, which an image file cannot hold"):
        write_image(tmp_path / "n.png", img)
    assert not (tmp_path / "n.png").exists()


# ---------------------------------------------------------------------------- errors
def test_missing_files_folders_and_extensions(tmp_path: Path):
    with pytest.raises(FileNotFoundError, match="image file not found") as info:
        read_image(tmp_path / "nope.png")
    assert info.value.filename == str(tmp_path / "nope.png")
    (tmp_path / "dir.png").mkdir()
    with pytest.raises(IsADirectoryError):
        read_image(tmp_path / "dir.png")
    for name in ("a.bmp", "a", "a.tif"):
        with pytest.raises(ValueError, match=r"unknown image file extension .* supported: \.png, \.jpg, \.jpeg"):
            read_image(tmp_path / name)
        with pytest.raises(ValueError, match="unknown image file extension"):
            write_image(tmp_path / name, np.zeros((1, 2, 2), np.uint8))
    with pytest.raises(TypeError, match="path must be a file name"):
        read_image(3)
    assert IMAGE_EXTENSIONS == (".png", ".jpg", ".jpeg")


@pytest.mark.parametrize("name, content", [("bad.png", b"this is not a png"), ("bad.jpg", b"\xff\xd8\xff\xe0 junk"),
                                           ("empty.png", b"")])
def test_corrupt_files_are_image_file_errors(tmp_path: Path, name, content):
    (tmp_path / name).write_bytes(content)
    with pytest.raises(ImageFileError, match=rf"{name}: not a readable PNG/JPEG image") as info:
        read_image(tmp_path / name)
    assert isinstance(info.value, ValueError) and info.value.path == str(tmp_path / name)


def test_truncated_files_are_image_file_errors(tmp_path: Path):
    write_image(tmp_path / "a.png", (_smooth() * 255).astype(np.uint8))
    write_image(tmp_path / "b.jpg", (_smooth() * 255).astype(np.uint8))
    write_image(tmp_path / "c.png", (_smooth() * 65535).astype(np.uint16))
    for name in ("a.png", "b.jpg", "c.png"):
        data = (tmp_path / name).read_bytes()
        (tmp_path / f"cut_{name}").write_bytes(data[: len(data) // 2])
        with pytest.raises(ImageFileError, match="not a readable PNG/JPEG image"):
            read_image(tmp_path / f"cut_{name}")


def test_shapes_name_the_layout(tmp_path: Path):
    p = tmp_path / "a.png"
    with pytest.raises(ValueError, match=r"at least 3 dimensions .*; pass channel_axis=None"):
        write_image(p, np.zeros((4, 8), np.uint8))
    with pytest.raises(ValueError, match=r"looks channels-last .* pass channel_axis=-1"):
        write_image(p, np.zeros((16, 32, 3), np.uint8))
    with pytest.raises(ValueError, match=r"image must be one image \(C, H, W\) for channel_axis=-3, got shape "
                                         r"\(2, 3, 4, 8\)"):
        write_image(p, np.zeros((2, 3, 4, 8), np.uint8))
    with pytest.raises(ValueError, match=r"image must be one image \(H, W\) for channel_axis=None"):
        write_image(p, np.zeros((2, 4, 8), np.uint8), channel_axis=None)
    with pytest.raises(ValueError, match=r"PNG holds 1 \(grey\), 2 .* got 5 channels.*channel_axis=-1"):
        write_image(p, np.zeros((4, 8, 5), np.uint8), channel_axis=-1)
    with pytest.raises(ValueError, match="JPEG holds grey or RGB images .* got 4 channels"):
        write_image(tmp_path / "a.jpg", np.zeros((4, 4, 8), np.uint8))
    with pytest.raises(ValueError, match="a 16-bit image can only be written as PNG"):
        write_image(tmp_path / "a.jpg", np.zeros((3, 4, 8), np.uint16))
    with pytest.raises(ValueError, match="a 16-bit image can only be written as PNG"):
        write_image(tmp_path / "a.jpg", np.zeros((3, 4, 8)), bits=16)
    write_image(p, np.zeros((3, 4, 8), np.uint8))
    with pytest.raises(ValueError, match=r"has 3 channels, but channel_axis=None reads single-channel"):
        read_image(p, channel_axis=None)
    with pytest.raises(ValueError, match="channel_axis must be -3, -1 or None"):
        read_image(p, channel_axis=0)


def test_dtypes_and_bits_are_checked(tmp_path: Path):
    p = tmp_path / "a.png"
    for dtype in (np.int16, np.int32, np.uint32):
        with pytest.raises(TypeError, match=rf"uint8, uint16 or a floating dtype .* got {np.dtype(dtype).name}"):
            write_image(p, np.zeros((1, 2, 2), dtype))
    with pytest.raises(TypeError, match="real floating or integer"):
        write_image(p, np.zeros((1, 2, 2), bool))
    with pytest.raises(TypeError, match="numpy array or a torch tensor"):
        write_image(p, [[[0]]])
    with pytest.raises(ValueError, match="bits must be None, 8 or 16, got 12"):
        write_image(p, np.zeros((1, 2, 2)), bits=12)
    with pytest.raises(ValueError, match=r"bits=16 does not match the image's dtype uint8"):
        write_image(p, np.zeros((1, 2, 2), np.uint8), bits=16)
    write_image(p, np.zeros((1, 2, 2), np.uint8), bits=8)
    for dtype in (np.uint8, int, "uint16", "pixels"):
        with pytest.raises(TypeError, match="dtype must be None .* or a numpy floating dtype"):
            read_image(p, dtype=dtype)
    assert not list(tmp_path.glob("*.jpg"))


# ---------------------------------------------------------------------------- users of the library's reader
def test_the_flow_command_reads_rgb_like_pillow_and_16_bit_files_in_full(tmp_path: Path):
    pytest.importorskip("torch")
    from spherekit.cli import CLIError
    from spherekit.cli._flow_run import _read_rgb

    rgba = (_smooth(4) * 255).round().astype(np.uint8)
    pim = Image.fromarray(np.ascontiguousarray(rgba.transpose(1, 2, 0)))
    for mode in ("L", "LA", "RGB", "RGBA"):
        pim.convert(mode).save(tmp_path / f"{mode}.png")
        want = np.asarray(pim.convert(mode).convert("RGB"), np.float32).transpose(2, 0, 1)
        got, shape = _read_rgb(str(tmp_path / f"{mode}.png"))
        assert got.dtype.is_floating_point and tuple(got.shape) == (3, 16, 32)
        assert shape == (1 if mode in ("L", "LA") else 3, 16, 32)  # grey or colour, for check_frame_pair
        np.testing.assert_array_equal(got.numpy(), want)
    deep = (_smooth() * 65535).round().astype(np.uint16)
    write_image(tmp_path / "deep.png", deep)
    np.testing.assert_allclose(_read_rgb(str(tmp_path / "deep.png"))[0].numpy(), deep * (255 / 65535), rtol=1e-6)
    with pytest.raises(CLIError, match="IMAGE not found"):
        _read_rgb(str(tmp_path / "missing.png"))


def test_the_command_line_helpers_are_the_library_functions(tmp_path: Path):
    from spherekit.cli._common import CLIError
    from spherekit.cli._common import read_image as cli_read
    from spherekit.cli._common import write_image as cli_write

    img = (_smooth() * 255).round().astype(np.uint8)
    cli_write(tmp_path / "a.png", img)
    np.testing.assert_array_equal(cli_read(tmp_path / "a.png"), read_image(tmp_path / "a.png"))
    np.testing.assert_array_equal(read_image(tmp_path / "a.png"), img)
    with pytest.raises(CLIError, match="input file not found"):
        cli_read(tmp_path / "nope.png")
    with pytest.raises(CLIError, match=r"images are written as \.png, \.jpg, \.jpeg, not '\.bmp'"):
        cli_write(tmp_path / "a.bmp", img)


# ---------------------------------------------------------------------------- forged headers, mislabelled files
def _png_declaring(W: int, H: int) -> bytes:
    """A valid 2 x 2 RGB PNG whose IHDR (CRC fixed) declares `W x H` pixels."""
    import struct
    import zlib

    buf = io.BytesIO()
    Image.fromarray(np.zeros((2, 2, 3), np.uint8)).save(buf, "PNG")
    data = bytearray(buf.getvalue())
    data[16:24] = struct.pack(">II", W, H)
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])))
    return bytes(data)


def _jpeg_declaring(W: int, H: int) -> bytes:
    """A valid 8 x 8 baseline JPEG whose frame header (SOF0) declares `W x H` pixels."""
    import struct

    buf = io.BytesIO()
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(buf, "JPEG")
    data = bytearray(buf.getvalue())
    i = data.index(b"\xff\xc0")
    data[i + 5:i + 9] = struct.pack(">HH", H, W)
    return bytes(data)


@pytest.mark.parametrize("pillow", [True, False])
@pytest.mark.parametrize("name, blob, declared", [
    ("bomb.png", lambda: _png_declaring(100_000, 100_000), "100000 x 100000"),
    ("bomb.jpg", lambda: _jpeg_declaring(65_500, 65_500), "65500 x 65500"),
    ("png-bomb.jpg", lambda: _png_declaring(100_000, 100_000), "100000 x 100000"),   # the content decides
])
def test_decompression_bombs_are_image_file_errors_naming_size_and_limit(tmp_path: Path, monkeypatch, pillow, name,
                                                                          blob, declared):
    """Regression: pillow's DecompressionBombError escaped read_image (and the CLI exited 1)."""
    from spherekit.io.image import MAX_IMAGE_PIXELS

    path = tmp_path / name
    path.write_bytes(blob())
    if not pillow:
        _hide_pillow(monkeypatch)
    with pytest.raises(ImageFileError, match=rf"{name}: its (PNG|JPEG) header declares {declared} = \d+ pixels, "
                                             rf"more than the limit of {MAX_IMAGE_PIXELS}"):
        read_image(path)


def test_decompression_bombs_are_user_errors_of_the_command_line(tmp_path: Path, capsys):
    from .cli.helpers import assert_user_error, run_cli

    (tmp_path / "bomb.png").write_bytes(_png_declaring(100_000, 100_000))
    code, _, err = run_cli(capsys, "rotate", tmp_path / "bomb.png", tmp_path / "out.png", "--yaw", "10")
    assert_user_error(code, err, "bomb.png", "100000 x 100000")
    assert not (tmp_path / "out.png").exists()


def test_genuine_headers_below_the_limit_are_read(tmp_path: Path):
    (tmp_path / "a.jpg").write_bytes(_jpeg_declaring(8, 8))
    assert read_image(tmp_path / "a.jpg").shape == (3, 8, 8)


@pytest.mark.parametrize("pillow", [True, False])
def test_files_are_read_by_their_content_not_their_extension(tmp_path: Path, monkeypatch, pillow):
    """Regression: a 16-bit PNG named .jpg went to pillow and came back as uint8 (1000 -> 3)."""
    deep = np.array([[[1000, 65535], [0, 257]]], np.uint16)
    write_image(tmp_path / "deep.png", deep)
    (tmp_path / "deep.png").rename(tmp_path / "deep.jpg")
    if not pillow:
        _hide_pillow(monkeypatch)
    got = read_image(tmp_path / "deep.jpg")
    assert got.dtype == np.uint16
    np.testing.assert_array_equal(got, deep)
    (tmp_path / "text.png").write_bytes(b"GIF89a, not a PNG or a JPEG")
    with pytest.raises(ImageFileError, match=r"text\.png: not a readable PNG/JPEG image: neither signature "
                                             r"\(it starts with b'GIF89a, '\)"):
        read_image(tmp_path / "text.png")
