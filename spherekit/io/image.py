"""Image files: `read_image` / `write_image` for PNG (8 and 16 bit) and JPEG, in any image layout.

Images come back as numpy arrays in the layout `channel_axis` names
([Image layout][image-layout]): `(C, H, W)` by default, `(H, W, C)` for `channel_axis=-1`, `(H, W)` for
`channel_axis=None` (single-channel files only). Grey (1 channel), grey + alpha (2), RGB (3)
and RGBA (4) images keep their channels, alpha included; palette and 1-bit images are
expanded to RGB(A) and grey, CMYK JPEGs to RGB.

Values: 8-bit files read as uint8 and 16-bit PNGs as uint16, or, with a floating `dtype`,
scaled to `[0, 1]` (divided by 255 or 65535). `write_image` writes uint8 images as 8-bit
files and uint16 as 16-bit PNGs; floating images are taken to be in `[0, 1]` and written as
8-bit files (16-bit PNGs with `bits=16`), `round(v · 255)` half up (`0.5 / 255` → 1, the
rounding of every float-to-integer conversion in spherekit, `round_to_dtype`); finite values
outside `[0, 1]` are clipped with a `UserWarning`, NaN and infinities raise `ValueError`. JPEGs
are written at quality `JPEG_QUALITY` (95) with 4:4:4 chroma (`JPEG_SUBSAMPLING`), by
`write_image` and by every spherekit writer built on it.

Codecs: 16-bit PNGs are read and written by spherekit's own PNG codec (`spherekit.io.png`:
pillow reads 16-bit RGB PNGs as 8-bit and cannot write them); JPEG and 8-bit PNG files go
through pillow (`pip install "spherekit[io]"`). Without pillow, 8-bit PNGs are still read and
written by spherekit's codec (palette, low-bit-depth and interlaced PNGs then need pillow).

Examples:
    >>> import numpy as np, os, tempfile
    >>> import spherekit as sk
    >>> p = os.path.join(tempfile.mkdtemp(), "pano.png")
    >>> sk.write_image(p, np.zeros((16, 32, 3), np.uint8), channel_axis=-1)
    >>> sk.read_image(p).shape, sk.read_image(p, channel_axis=-1, dtype=np.float32).dtype
    ((3, 16, 32), dtype('float32'))
"""

from __future__ import annotations

import errno
import os
import warnings
from typing import Any

import numpy as np

from spherekit._array import check_channel_axis, check_number, image_layout, round_to_dtype, to_numpy
from spherekit._files import atomic_path
from spherekit.errors import InputError, InputTypeError
from spherekit.io._common import FlowFileError, PathLike, check_path, file_extension
from spherekit.io.png import read_png, write_png

from ..typing import Array, ChannelAxis, DType

__all__ = ["IMAGE_EXTENSIONS", "JPEG_QUALITY", "JPEG_SUBSAMPLING", "MAX_IMAGE_PIXELS", "ImageFileError", "read_image",
           "write_image", "png_header"]

IMAGE_EXTENSIONS: tuple[str, ...] = (".png", ".jpg", ".jpeg")
"""File extensions `read_image` and `write_image` understand (case-insensitive)."""

JPEG_QUALITY: int = 95
"""The JPEG quality every spherekit writer uses by default (pillow's scale, 1 to 95 useful)."""
JPEG_SUBSAMPLING: int = 0
"""pillow's chroma subsampling of every JPEG spherekit writes: `0` is 4:4:4 (colour at full resolution)."""

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_JPEG_SIGNATURE = b"\xff\xd8\xff"

MAX_IMAGE_PIXELS: int = 178_956_970
"""The most pixels (`W · H`) a file's header may declare: `read_image` refuses larger ones (decompression
bombs) before decoding them, with or without pillow. pillow's own limit (twice its
`PIL.Image.MAX_IMAGE_PIXELS`, this number by default) applies too."""
_PIL_CHANNELS = {"L": 1, "LA": 2, "RGB": 3, "RGBA": 4}
_INSTALL = 'pip install "spherekit[io]"'


class ImageFileError(InputError):
    """An image file is truncated, corrupt or of a kind `read_image` does not read.

    Attributes:
        path: the file, as given by the caller.
        reason: what is wrong with it.
    """

    def __init__(self, path: Any, reason: str) -> None:
        self.path = os.fsdecode(path) if isinstance(path, (str, bytes, os.PathLike)) else str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


def png_header(path: PathLike) -> tuple[int, int] | None:
    """`(bit depth, colour type)` from a PNG file's IHDR chunk; None when the file is no PNG.

    Returns:
        `(bit_depth, colour_type)` as the PNG header stores them, or `None` for a file that is not a PNG.

    Examples:
        >>> import numpy as np, os, tempfile
        >>> p = os.path.join(tempfile.mkdtemp(), "a.png")
        >>> write_image(p, np.zeros((3, 2, 2), np.uint16))
        >>> png_header(p)                       # 16 bits, colour type 2 (RGB)
        (16, 2)
    """
    with open(check_path(path), "rb") as f:
        head = f.read(26)
    if len(head) < 26 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        return None
    return head[24], head[25]


def _sniff(path: PathLike) -> tuple[str, tuple[int, int] | None]:
    """`(kind, (W, H))` of an image file from its content: kind `"png"` or `"jpeg"` (the extension is not
    trusted), the size its header declares (None where a JPEG has no frame header before its end).

    Raises:
        ImageFileError: neither a PNG nor a JPEG file, or a header that declares more than `MAX_IMAGE_PIXELS`.
    """
    with open(check_path(path), "rb") as f:
        head = f.read(26)
        if head[:8] == _PNG_SIGNATURE:
            kind = "png"
            size = (int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")) if len(head) >= 24 \
                else None
        elif head[:3] == _JPEG_SIGNATURE:
            kind = "jpeg"
            f.seek(2)
            size = _jpeg_frame_size(f)
        else:
            raise ImageFileError(path, f"not a readable PNG/JPEG image: neither signature (it starts with {head[:8]!r})")
    if size is not None and size[0] * size[1] > MAX_IMAGE_PIXELS:
        raise ImageFileError(path, f"its {kind.upper()} header declares {size[0]} x {size[1]} = {size[0] * size[1]} "
                                   f"pixels, more than the limit of {MAX_IMAGE_PIXELS} (a decompression bomb?)")
    return kind, size


#: JPEG markers without a length field (RST0-7, SOI, EOI, TEM) and the frame headers (SOF0-15 but DHT, JPG, DAC)
_JPEG_BARE = {0x01, *range(0xD0, 0xDA)}
_JPEG_SOF = set(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def _jpeg_frame_size(f: Any) -> tuple[int, int] | None:
    """`(W, H)` of the first frame header of a JPEG file read from just after its SOI marker (None: none found)."""
    while True:
        byte = f.read(1)
        while byte == b"\xff":          # fill bytes before a marker
            byte = f.read(1)
        if not byte:
            return None
        marker = byte[0]
        if marker in _JPEG_BARE:
            if marker == 0xD9:          # EOI
                return None
            continue
        seg = f.read(2)
        if len(seg) < 2:
            return None
        length = int.from_bytes(seg, "big")
        if marker in _JPEG_SOF:
            body = f.read(5)
            if len(body) < 5:
                return None
            return int.from_bytes(body[3:5], "big"), int.from_bytes(body[1:3], "big")
        if marker == 0xDA or length < 2:  # the scan data starts: no frame header before it
            return None
        f.seek(length - 2, os.SEEK_CUR)
        if f.read(1) != b"\xff":
            return None


def _extension(path: PathLike) -> str:
    return file_extension(path, IMAGE_EXTENSIONS, "image")


def _pillow(what: str, required: bool) -> Any:
    """pillow's `Image` module; None when it is missing and not `required`, else `ImportError` naming the install."""
    try:
        from PIL import Image
    except ImportError as exc:
        if not required:
            return None
        raise ImportError(f"{what} needs pillow: {_INSTALL} (or pip install pillow)") from exc
    return Image


def _float_dtype(dtype: Any) -> np.dtype | None:
    if dtype is None:
        return None
    try:
        dt = np.dtype(dtype)
    except TypeError:
        dt = None
    if dt is None or dt.kind != "f":
        raise InputTypeError(f"dtype must be None (the file's uint8 or uint16) or a numpy floating dtype "
                        f"(values scaled to [0, 1]), got {dtype!r}")
    return dt


def read_image(path: PathLike, *, channel_axis: ChannelAxis = -3, dtype: DType = None) -> np.ndarray:
    """Read a PNG (8 or 16 bit) or JPEG file as a numpy image.

    Args:
        path: the file (`.png`, `.jpg` or `.jpeg`, any case).
        channel_axis: the layout of the result: `-3` (default) `(C, H, W)`, `-1` `(H, W, C)`
            (what pillow and OpenCV use), `None` `(H, W)` for single-channel files.
        dtype: None for the file's values (uint8, or uint16 for a 16-bit PNG), or a numpy
            floating dtype for values scaled to `[0, 1]` (divided by 255 or 65535).

    Returns:
        `C` = 1 (grey), 2 (grey + alpha), 3 (RGB) or 4 (RGBA) channels in the `channel_axis`
        layout, C-contiguous.

    Raises:
        FileNotFoundError: no such file.
        ValueError: an unknown extension, or `channel_axis=None` for a file of several channels.
        ImageFileError: a corrupt or truncated file, one of a kind spherekit does not read, or
            one whose header declares more than `MAX_IMAGE_PIXELS` pixels (a `ValueError`).
            The kind is read from the content (a PNG named `.jpg` is read as the PNG it is).
        ImportError: pillow is missing and the file needs it (JPEG).
        TypeError: a `dtype` that is not floating.

    Examples:
        >>> import numpy as np, os, tempfile
        >>> p = os.path.join(tempfile.mkdtemp(), "grey.png")
        >>> write_image(p, np.full((4, 8), 1.0), channel_axis=None)
        >>> img = read_image(p, channel_axis=None)
        >>> img.shape, img.dtype, int(img.max())
        ((4, 8), dtype('uint8'), 255)
    """
    _extension(path)                        # one of IMAGE_EXTENSIONS (the content decides the format)
    ca = check_channel_axis(channel_axis)
    dt = _float_dtype(dtype)
    name = os.fsdecode(path)
    if not os.path.exists(path):
        raise FileNotFoundError(errno.ENOENT, "image file not found", name)
    if os.path.isdir(path):
        raise IsADirectoryError(errno.EISDIR, "is a folder, not an image file", name)
    kind, _ = _sniff(path)                  # the content decides, not the extension
    header = png_header(path) if kind == "png" else None
    if header is not None and header[0] == 16:
        hwc = _read_with_codec(path)
    else:
        Image = _pillow("reading a JPEG file" if kind == "jpeg" else "reading this PNG file", kind == "jpeg")
        hwc = _read_with_pillow(path, Image) if Image is not None else _read_with_codec(path, need_pillow=True)
    if ca is None and hwc.shape[-1] != 1:
        raise InputError(f"{name} has {hwc.shape[-1]} channels, but channel_axis=None reads single-channel "
                         "images (..., H, W): pass channel_axis=-3 or -1")
    if dt is not None:
        scale = 65535.0 if hwc.dtype == np.uint16 else 255.0
        work = np.float64 if dt == np.float64 else np.float32
        hwc = (hwc.astype(work) / scale).astype(dt, copy=False)  # a Python float keeps the float32 work dtype
    if ca == -1:
        return np.ascontiguousarray(hwc)
    if ca is None:
        return np.ascontiguousarray(hwc[..., 0])
    return np.ascontiguousarray(hwc.transpose(2, 0, 1))


def _read_with_codec(path: PathLike, need_pillow: bool = False) -> np.ndarray:
    """A PNG read by spherekit's codec, `(H, W, C)`."""
    try:
        return read_png(path).transpose(1, 2, 0)
    except FlowFileError as exc:
        hint = f" (without pillow, spherekit reads 8- and 16-bit PNGs only: {_INSTALL})" if need_pillow else ""
        raise ImageFileError(path, f"not a readable PNG/JPEG image: {exc.reason}{hint}") from None


def _read_with_pillow(path: PathLike, Image: Any) -> np.ndarray:
    """An 8-bit file read by pillow (palette, 1-bit and CMYK images expanded), `(H, W, C)`."""
    from PIL import UnidentifiedImageError

    try:
        with Image.open(os.fsdecode(path)) as im:
            im.load()
            mode = im.mode
            if mode in ("P", "PA"):
                im = im.convert("RGBA" if mode == "PA" or "transparency" in im.info else "RGB")
            elif mode == "1":
                im = im.convert("L")
            elif mode == "CMYK":
                im = im.convert("RGB")
            elif mode not in _PIL_CHANNELS:
                raise ImageFileError(path, f"unsupported image mode {mode!r} (spherekit reads 8-bit grey, grey + "
                                           "alpha, RGB and RGBA images and 16-bit PNGs)")
            arr = np.asarray(im)
    except Image.DecompressionBombError as exc:   # pillow's own limit, when a caller lowered it
        raise ImageFileError(path, f"refused by pillow's decompression-bomb limit ({exc})") from None
    except (UnidentifiedImageError, SyntaxError, OSError) as exc:
        if getattr(exc, "errno", None) is not None:   # the system's errors (permissions, ...) as they are
            raise
        raise ImageFileError(path, f"not a readable PNG/JPEG image ({' '.join(str(exc).split())})") from None
    return arr[:, :, None] if arr.ndim == 2 else arr


def write_image(path: PathLike, image: Array, *, channel_axis: ChannelAxis = -3, bits: int | None = None,
                quality: int = JPEG_QUALITY) -> None:
    """Write an image as a PNG (8 or 16 bit, lossless) or JPEG (8 bit, 4:4:4), from the extension.

    Args:
        path: the file to write (`.png`, `.jpg` or `.jpeg`; overwritten).
        image: numpy array or torch tensor with `C` = 1 (grey), 2 (grey + alpha), 3 (RGB) or
            4 (RGBA) channels (JPEG: 1 or 3), in the `channel_axis` layout: `(C, H, W)` (default),
            `(H, W, C)` for `-1`, `(H, W)` for `None`. uint8 is written as is (8 bit), uint16 as a
            16-bit PNG; floating images hold values in `[0, 1]`, written as `round(v · 255)` (or
            `round(v · 65535)`, `bits=16`), half up.
        channel_axis: `-3`, `-1` or `None` ([Image layout][image-layout]).
        bits: 8 or 16 bits per sample for floating images (default 8; 16 for PNG only); for
            integer images None or the bits of their dtype.
        quality: the JPEG quality, an int in `[1, 100]` (default `JPEG_QUALITY`, 95); PNGs are lossless
            and ignore it.

    Raises:
        ValueError: an unknown extension, a wrong shape (the message names `channel_axis`), a
            channel count the format cannot hold, NaN or infinite values, 16 bits for a JPEG.
        TypeError: a dtype other than uint8, uint16 or floating.
        ImportError: pillow is missing for a JPEG file.

    A finite floating value outside `[0, 1]` is clipped into it, with a `UserWarning` that says
    how many were.

    Examples:
        >>> import numpy as np, os, tempfile
        >>> p = os.path.join(tempfile.mkdtemp(), "rgb16.png")
        >>> write_image(p, np.full((3, 2, 4), 0.5), bits=16)
        >>> read_image(p)[:, 0, 0].tolist()                  # round(0.5 * 65535) = 32768
        [32768, 32768, 32768]
    """
    ext = _extension(path)
    q = check_number(quality, "quality", integer=True, minimum=1)
    if q > 100:
        raise InputError(f"quality must be an int in [1, 100], got {quality!r}")
    img, layout = image_layout(image, channel_axis)
    if img.ndim != 3:
        raise InputError(f"image must be one image {layout.form.replace('..., ', '')} for channel_axis="
                         f"{layout.channel_axis}, got shape {tuple(image.shape)}")
    C = int(img.shape[0])
    allowed = (1, 3) if ext != ".png" else (1, 2, 3, 4)
    if C not in allowed:
        what = "JPEG holds grey or RGB images (1 or 3 channels; write a .png for alpha)" if ext != ".png" else \
            "PNG holds 1 (grey), 2 (grey + alpha), 3 (RGB) or 4 (RGBA) channels"
        raise InputError(f"{what}, got {C} channels: image of shape {tuple(image.shape)} with channel_axis="
                         f"{layout.channel_axis} ({layout.form})")
    samples = _samples(to_numpy(img), bits)
    if samples.dtype == np.uint16 and ext != ".png":
        raise InputError(f"{os.fsdecode(path)}: a 16-bit image can only be written as PNG (JPEG holds 8 bits)")
    if samples.dtype == np.uint16:
        write_png(path, samples)
        return
    Image = _pillow("writing a JPEG file", ext != ".png")
    if Image is None:
        write_png(path, samples)
        return
    hwc = np.ascontiguousarray(samples.transpose(1, 2, 0))
    pil = Image.fromarray(hwc[..., 0] if C == 1 else hwc)
    with atomic_path(path) as tmp:
        if ext == ".png":
            pil.save(os.fsdecode(tmp), format="PNG")
        else:
            pil.save(os.fsdecode(tmp), format="JPEG", quality=q, subsampling=JPEG_SUBSAMPLING)


def _samples(arr: np.ndarray, bits: int | None) -> np.ndarray:
    """`(C, H, W)` values as the uint8 or uint16 samples of the file (floats scaled, rounded and clipped)."""
    kind = arr.dtype.kind
    if bits is not None and (isinstance(bits, bool) or bits not in (8, 16)):
        raise InputError(f"bits must be None, 8 or 16, got {bits!r}")
    if kind in "iu":
        if arr.dtype not in (np.uint8, np.uint16):
            raise InputTypeError(f"image must have dtype uint8, uint16 or a floating dtype (values in [0, 1]), got "
                            f"{arr.dtype}: convert it explicitly (e.g. np.clip(image, 0, 255).astype(np.uint8))")
        if bits is not None and bits != 8 * arr.dtype.itemsize:
            raise InputError(f"bits={bits} does not match the image's dtype {arr.dtype}; integer images are "
                             "written as they are (convert the values first)")
        return arr
    if kind != "f":
        raise InputTypeError(f"image must have dtype uint8, uint16 or a floating dtype (values in [0, 1]), got {arr.dtype}")
    top = 65535.0 if bits == 16 else 255.0
    work = arr.astype(np.float64, copy=False)              # float32 would misround some 16-bit levels
    if not bool(np.isfinite(work).all()):
        raise InputError("image has NaN or infinite values, which an image file cannot hold (replace them first)")
    outside = int(np.count_nonzero((work < 0) | (work > 1)))
    if outside:
        warnings.warn(f"image has {outside} values outside [0, 1] (from {float(work.min()):.4g} to "
                      f"{float(work.max()):.4g}); they are clipped to [0, 1]", UserWarning, stacklevel=3)
    return round_to_dtype(np.clip(work, 0.0, 1.0) * top, np.empty(0, np.uint16 if bits == 16 else np.uint8))
