"""Flow and error visualisation for ERP images: colour-wheel flow images, error maps, error vs latitude.

All images are channel-first uint8 `(..., 3, H, W)` (see the conventions),
returned as the caller's array type (numpy array, or torch tensor on the
input's device). Legends (`flow_to_color(..., legend=True)`, `color_wheel`),
colour bars (`error_map(..., legend=True)`) and titles (`add_title`) are drawn
with numpy and a built-in bitmap font; matplotlib and pillow are imported only
by the functions that need them (`plot_error_vs_latitude`, `save_png`).

Errors come from `spherekit.metrics` (`epe`, `sepe`), latitude bands from
`spherekit.regions.latitude_bands` and pixel solid angles from `spherekit.area`.
"""

from __future__ import annotations

import math
import os
from typing import Any, Literal

import numpy as np

from spherekit._array import (
    check_array,
    check_choice,
    check_flag,
    check_flow,
    check_image,
    check_number,
    check_pair,
    is_torch,
    to_numpy,
)
from spherekit._files import atomic_path
from spherekit._font import GLYPH_WIDTH, LINE_HEIGHT, text_mask, text_width
from spherekit.area import pixel_area, row_areas
from spherekit.io.image import write_image
from spherekit.metrics import epe, sepe
from spherekit.regions import band_means, latitude_bands

from .errors import InputError, InputTypeError
from .typing import Array

__all__ = [
    "ERROR_MAP_COLORS",
    "ERROR_MAP_EDGES_PX",
    "ERROR_SCALE_PX",
    "INVALID_COLOR",
    "SATURATION_PERCENTILE",
    "add_title",
    "color_wheel",
    "error_by_latitude",
    "error_map",
    "flow_to_color",
    "make_colorwheel",
    "plot_error_vs_latitude",
    "saturation_radius",
    "save_png",
]

SATURATION_PERCENTILE = 95.0
"""Default saturation rule of `flow_to_color`: this percentile of the finite flow magnitudes, each pixel
weighted by its solid angle (so 5 % of the sphere is shown fully saturated).
"""
ERROR_SCALE_PX = 1.0
"""Default error (px, or equatorial pixels for SEPE) of one unit of `ERROR_MAP_EDGES_PX`, shared by
`error_map`, `spherekit viz --gt` and `spherekit demo`.
"""
INVALID_COLOR = (0, 0, 0)
"""RGB colour of a non-finite flow pixel (`flow_to_color`) and of an invalid or non-finite error (`error_map`)."""
ERROR_MAP_EDGES_PX = (0.0, 0.0625, 0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, float("inf"))
"""Error-map bin edges in units of `scale_px` (KITTI devkit palette bins): 0, 1/16, ..., 16, inf."""
ERROR_MAP_COLORS = np.array([
    (49, 54, 149), (69, 117, 180), (116, 173, 209), (171, 217, 233), (224, 243, 248),
    (254, 224, 144), (253, 174, 97), (244, 109, 67), (215, 48, 39), (165, 0, 38)], dtype=np.uint8)
"""RGB colour of each error-map bin, from small (blue) to large (red) errors."""


def make_colorwheel() -> np.ndarray:
    """The Middlebury flow colour wheel (Baker et al., 2011).

    Returns:
        `(55, 3)` float64 RGB values in `[0, 255]`: 15 red→yellow, 6
        yellow→green, 4 green→cyan, 11 cyan→blue, 13 blue→magenta and 6
        magenta→red entries.

    Examples:
        >>> make_colorwheel()[0].tolist()
        [255.0, 0.0, 0.0]
    """
    segments = [(15, 0, 1, True), (6, 1, 0, False), (4, 1, 2, True), (11, 2, 1, False), (13, 2, 0, True),
                (6, 0, 2, False)]  # (length, channel held at 255, ramped channel, ramp up?)
    rows = []
    for n, full, ramp, up in segments:
        seg = np.zeros((n, 3))
        seg[:, full] = 255
        r = np.floor(255 * np.arange(n) / n)
        seg[:, ramp] = r if up else 255 - r
        rows.append(seg)
    return np.concatenate(rows)


_WHEEL = make_colorwheel()


def _like(out: np.ndarray, ref: Any) -> Any:
    if is_torch(ref):
        import torch

        return torch.from_numpy(out).to(ref.device)
    return out


def _radius(f: np.ndarray, percentile: float) -> float:
    """`saturation_radius` of a float64 `(..., 2, H, W)` numpy flow, pooled over the leading dimensions."""
    H, W = f.shape[-2:]
    u, v = f[..., 0, :, :], f[..., 1, :, :]
    finite = np.isfinite(u) & np.isfinite(v)
    mags = np.hypot(u[finite], v[finite])
    if mags.size == 0:
        return 1.0
    weights = np.broadcast_to(row_areas(H, W)[:, None], finite.shape)[finite]
    order = np.argsort(mags)  # ties share one magnitude, so their order does not matter
    cum = np.cumsum(weights[order])
    k = min(int(np.searchsorted(cum, percentile / 100.0 * cum[-1], side="left")), mags.size - 1)
    r = float(mags[order[k]])
    return r if r > 0 else 1.0


def saturation_radius(flow: Array, *, percentile: float = SATURATION_PERCENTILE) -> float:
    """The default saturation radius of `flow_to_color`: a solid-angle-weighted percentile of the flow magnitude.

    The radius `r` is the smallest finite magnitude `|flow|` such that the
    pixels with a magnitude `≤ r` cover at least `percentile` % of the solid
    angle of all finite pixels (each pixel weighted by
    `spherekit.area.pixel_area`), pooled over every `(2, H, W)` field given.
    Near the poles a small motion on the sphere is a large `du` (up to `W/2`),
    on few rows; the largest magnitude (or an unweighted percentile) would
    wash the rest of the picture out to white.

    Args:
        flow: `(..., 2, H, W)` numpy array or torch tensor, pixels.
        percentile: in `(0, 100]`; 100 is the largest finite magnitude.

    Returns:
        The radius in pixels; 1.0 when it is 0 or no pixel is finite.

    Raises:
        ValueError: wrong shape or `percentile` outside `(0, 100]`.
        TypeError: `percentile` is not a number.

    Examples:
        >>> import numpy as np
        >>> flow = np.zeros((2, 8, 16)); flow[0] = 2.0; flow[0, 0] = 50.0  # a fast polar row
        >>> saturation_radius(flow), saturation_radius(flow, percentile=100)
        (2.0, 50.0)
    """
    check_flow(flow)
    if isinstance(percentile, bool) or not isinstance(percentile, (int, float, np.integer, np.floating)):
        raise InputTypeError(f"percentile must be a number in (0, 100], got {type(percentile).__name__}")
    if not 0 < percentile <= 100:
        raise InputError(f"percentile must be in (0, 100], got {percentile}")
    return _radius(np.asarray(to_numpy(flow), dtype=np.float64), float(percentile))


def flow_to_color(flow: Array, max_radius: float | None = None, *, legend: bool = False) -> Any:
    """Colour a flow field with the Middlebury colour wheel.

    Hue is the flow direction (+u = red, +v (down) = yellow, −u = cyan,
    −v (up) = blue/violet, in the wheel order R→Y→G→C→B→M→R for directions
    turning from +u to +v), saturation the magnitude relative to
    `max_radius` (white = no motion, full colour = `max_radius` or more).

    Convention: two deliberate differences from the Middlebury/`flow_vis`
    code make the colour a continuous function of the flow (so a flow that is
    continuous across the ERP seam has no colour jump there): the wheel is
    interpolated periodically (the last entry blends into the first; the
    reference code leaves a 43-level jump in blue at the +u direction), and
    magnitudes above `max_radius` saturate instead of being darkened by
    0.75. Values are rounded, not truncated, to uint8. Non-finite pixels get
    `INVALID_COLOR` (black).

    Args:
        flow: `(..., 2, H, W)` numpy array or torch tensor, pixels.
        max_radius: magnitude (px) shown fully saturated. Default: the
            `saturation_radius` of each `(2, H, W)` field (the
            `SATURATION_PERCENTILE` = 95th percentile of its finite magnitudes,
            pixels weighted by solid angle; 1 if it is 0).
        legend: append a legend panel on the right of each image: the colour
            wheel of this coding (`color_wheel`) with the saturation radius
            written under it (`rim: 5.04 px`). Images shorter than the panel
            are padded below with white.

    Returns:
        `(..., 3, H, W)` uint8 RGB (with `legend=True`, `(..., 3, H', W + P)`
        with `H' ≥ H`: the image at the top left, the panel on the right), the
        caller's array type and device.

    Raises:
        ValueError: wrong shape or a non-positive `max_radius`.

    Examples:
        >>> import numpy as np
        >>> flow = np.zeros((2, 4, 8)); flow[0] = 1.0  # pure +u
        >>> flow_to_color(flow)[:, 0, 0].tolist()
        [255, 0, 0]
    """
    check_flow(flow)
    if max_radius is not None:
        max_radius = check_number(max_radius, "max_radius", positive=True)
    legend = check_flag(legend, "legend")
    f = np.asarray(to_numpy(flow), dtype=np.float64)
    batch = f.shape[:-3]
    if max_radius is None:
        fields = f.reshape((-1,) + f.shape[-3:])
        radii = np.array([_radius(x, SATURATION_PERCENTILE) for x in fields]).reshape(batch)
    else:
        radii = np.full(batch, float(max_radius))
    out = _colorize(f, radii[..., None, None])
    if legend:
        out = _with_panels(out, [_flow_panel(float(r), _label_scale(f.shape[-2])) for r in radii.ravel()])
    return _like(out, flow)


def _colorize(f: np.ndarray, scale: Any) -> np.ndarray:
    """Channel-first uint8 colour coding of a float64 `(..., 2, H, W)` flow saturated at `scale` px."""
    u, v = f[..., 0, :, :], f[..., 1, :, :]
    finite = np.isfinite(u) & np.isfinite(v)
    with np.errstate(over="ignore"):
        rad = np.where(finite, np.hypot(np.where(finite, u, 0), np.where(finite, v, 0)), 0.0)
    with np.errstate(over="ignore", invalid="ignore"):
        rn = np.nan_to_num(np.clip(rad / scale, 0.0, 1.0), nan=1.0)  # nan: inf / inf from overflowing magnitudes
    angle = np.arctan2(-np.where(finite, v, 0), -np.where(finite, u, 0)) / np.pi  # in [-1, 1]
    ncols = len(_WHEEL)
    fk = (angle + 1) / 2 * ncols
    k0f = np.floor(fk)
    frac = (fk - k0f)[..., None]
    k0 = k0f.astype(np.int64) % ncols
    k1 = (k0 + 1) % ncols
    col = ((1 - frac) * _WHEEL[k0] + frac * _WHEEL[k1]) / 255.0
    col = 1 - rn[..., None] * (1 - col)
    out = np.where(finite[..., None], np.round(255 * col), np.asarray(INVALID_COLOR)).astype(np.uint8)
    return np.ascontiguousarray(np.moveaxis(out, -1, -3))


def color_wheel(size: int = 64) -> np.ndarray:
    """The colour wheel of `flow_to_color` as a picture: the legend of its colour coding.

    The pixel whose centre is at offset `(dx, dy)` from the picture's centre
    (pixels, `dy` down, as in the images) has the colour `flow_to_color` gives
    a flow `(dx, dy)` saturated at `size / 2 − 0.5` (the offset of the
    outermost pixel centres): the rim is fully saturated, the centre white,
    and a pixel moving right (+u) is red. Pixels farther than `size / 2` from
    the centre are white.

    Args:
        size: width and height in pixels (>= 1).

    Returns:
        `(3, size, size)` uint8 RGB numpy array.

    Examples:
        >>> w = color_wheel(33)  # centre pixel 16: no motion; the rightmost pixel: +u at the full radius
        >>> w.shape, w[:, 16, 16].tolist(), w[:, 16, 32].tolist(), w[:, 0, 0].tolist()
        ((3, 33, 33), [255, 255, 255], [255, 0, 0], [255, 255, 255])
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)):
        raise InputTypeError(f"size must be an int, got {type(size).__name__}")
    if size < 1:
        raise InputError(f"size must be >= 1, got {size}")
    c = np.arange(size, dtype=np.float64) + 0.5 - size / 2
    dx, dy = np.broadcast_arrays(c[None, :], c[:, None])
    out = _colorize(np.stack([dx, dy]), max(size / 2 - 0.5, 0.5))
    out[:, np.hypot(dx, dy) > size / 2] = 255
    return out


def _label_scale(height: int) -> int:
    """Pixel size of the legend font for an image `height` rows tall (1 up to 255 rows, then 1 per 128)."""
    return max(1, int(height) // 128)


def _format(value: float) -> str:
    return f"{value:.3g}"


def _draw_text(canvas: np.ndarray, text: str, x: int, y: int, scale: int) -> None:
    """Write `text` in black into the uint8 `(3, h, w)` `canvas` with its top-left corner at `(x, y)`."""
    ink = text_mask(text, scale)
    h = min(ink.shape[0], canvas.shape[1] - y)
    w = min(ink.shape[1], canvas.shape[2] - x)
    canvas[:, y:y + h, x:x + w][:, ink[:h, :w]] = 0


def _flow_panel(radius: float, s: int) -> np.ndarray:
    """Legend panel: the colour wheel with `rim: <radius> px` under it."""
    lines = ["rim:", f"{_format(radius)} px"]
    d = 42 * s
    m = 3 * s
    width = max(d, max(text_width(t, s) for t in lines)) + 2 * m
    panel = np.full((3, 2 * m + d + s + len(lines) * LINE_HEIGHT * s, width), 255, np.uint8)
    x0 = (width - d) // 2
    panel[:, m:m + d, x0:x0 + d] = color_wheel(d)
    for i, t in enumerate(lines):
        _draw_text(panel, t, (width - text_width(t, s)) // 2, m + d + s + i * LINE_HEIGHT * s, s)
    return panel


def _with_panels(images: np.ndarray, panels: list[np.ndarray]) -> np.ndarray:
    """Each `(3, H, W)` image of `images` `(..., 3, H, W)` with its panel on the right, on white, stacked back."""
    flat: np.ndarray = images.reshape((-1,) + images.shape[-3:])
    H, W = flat.shape[-2:]
    gap = 3 * _label_scale(H)
    ph = max(p.shape[1] for p in panels)
    pw = max(p.shape[2] for p in panels)
    out = np.full((flat.shape[0], 3, max(H, ph), W + gap + pw), 255, np.uint8)
    out[:, :, :H, :W] = flat
    for o, p in zip(out, panels, strict=False):
        o[:, :p.shape[1], W + gap:W + gap + p.shape[2]] = p
    return out.reshape(images.shape[:-3] + out.shape[1:])


def add_title(image: Array, title: str) -> Any:
    """The image with a line of text above it, on white (for pictures a person reads without a caption).

    The text is drawn in black with the built-in 5×7 font (printable ASCII
    and `°×±≥·`), `max(1, H // 128)` pixels per font pixel, two font pixels
    from the left edge; the picture is widened on the right (white) when the
    title is wider than it.

    Args:
        image: `(..., 3, H, W)` uint8 numpy array or torch tensor (e.g. the output of `flow_to_color`).
        title: one line of text.

    Returns:
        `(..., 3, H + T, max(W, text width))` uint8, the caller's array type and device.

    Raises:
        TypeError: `image` not uint8, or `title` not a string.
        ValueError: wrong shape, or a character the font lacks.

    Examples:
        >>> import numpy as np
        >>> add_title(np.zeros((3, 4, 8), np.uint8), "flow").shape
        (3, 15, 27)
    """
    check_image(image, "image", channels=3)
    if not isinstance(title, str):
        raise InputTypeError(f"title must be a string, got {type(title).__name__}")
    img = np.asarray(to_numpy(image))
    if img.dtype != np.uint8:
        raise InputTypeError(f"image must have dtype uint8, got {img.dtype}")
    H, W = img.shape[-2:]
    s = _label_scale(H)
    text_w = text_width(title, s) + 2 * s
    strip = np.full((3, LINE_HEIGHT * s, max(W, text_w)), 255, np.uint8)
    _draw_text(strip, title, 2 * s, 0, s)
    out = np.full(img.shape[:-2] + (H + strip.shape[1], strip.shape[2]), 255, np.uint8)
    out[..., :strip.shape[1], :] = strip
    out[..., strip.shape[1]:, :W] = img
    return _like(out, image)


def _check_pair(pred: Any, gt: Any) -> tuple[np.ndarray, np.ndarray]:
    check_flow(pred, "pred")
    check_flow(gt, "gt")
    check_pair(pred, gt)
    return (np.asarray(to_numpy(pred), dtype=np.float64), np.asarray(to_numpy(gt), dtype=np.float64))


def _valid_mask(valid: Any, shape: tuple[int, ...]) -> np.ndarray:
    """`valid` broadcast to `shape` = `(..., H, W)` as bool (None = all valid)."""
    if valid is None:
        return np.ones(shape, bool)
    check_array(valid, "valid")
    m = to_numpy(valid)
    if m.dtype != bool:
        raise InputTypeError(f"valid must be a boolean mask, got dtype {m.dtype}")
    try:
        return np.broadcast_to(m, shape)
    except ValueError:
        raise InputError(f"valid of shape {m.shape} does not broadcast to the flow's (..., H, W) = {shape}") from None


def error_map(pred: Array, gt: Array, *, valid: Array = None, scale_px: float = ERROR_SCALE_PX,
              metric: Literal["epe", "sepe"] = "epe", legend: bool = False) -> Any:
    """Colour image of the per-pixel flow error on a fixed scale.

    The error (`metric="epe"`: `spherekit.metrics.epe`, `|pred − gt|` in px,
    horizontal difference not wrapped, as in the published tables;
    `metric="sepe"`: `spherekit.metrics.sepe`, the geodesic angle between
    the endpoint rays, counted in equatorial pixels `2π/W` rad) is binned by
    `ERROR_MAP_EDGES_PX` `× scale_px` (`[0, 1/16)`, `[1/16, 1/8)`, ...,
    `[16, ∞)`) and painted with `ERROR_MAP_COLORS` (blue = small, red =
    large; the KITTI devkit palette). The scale is fixed, so maps of different
    images are comparable; `spherekit viz --gt` and `spherekit demo` use the
    same default `ERROR_SCALE_PX`. Invalid or non-finite pixels get
    `INVALID_COLOR` (black).

    Args:
        pred: predicted flow `(..., 2, H, W)`, numpy or torch, px.
        gt: ground-truth flow, same shape.
        valid: optional bool mask broadcastable to `(..., H, W)`.
        scale_px: error of one unit of the bin edges: px for EPE, equatorial
            pixels (`2π/W` rad each) for SEPE.
        metric: `"epe"` or `"sepe"`.
        legend: append a colour bar on the right of each image: the bins with
            their edges in the metric's unit (px for EPE, mrad for SEPE) and
            the invalid colour. Images shorter than the bar are padded below with white.

    Returns:
        `(..., 3, H, W)` uint8 RGB (with `legend=True`, `(..., 3, H', W + P)`,
        `H' ≥ H`), the type and device of `pred`.

    Examples:
        >>> import numpy as np
        >>> gt = np.zeros((2, 2, 4)); pred = gt.copy(); pred[0, 0, 0] = 20.0
        >>> error_map(pred, gt)[:, 0, :2].T.tolist()
        [[165, 0, 38], [49, 54, 149]]
    """
    scale_px = check_number(scale_px, "scale_px", positive=True)
    check_choice(metric, "metric", ("epe", "sepe"))
    legend = check_flag(legend, "legend")
    p, g = _check_pair(pred, gt)
    H, W = p.shape[-2:]
    px_rad = 2 * math.pi / W  # one equatorial pixel, radians
    err = epe(p, g) if metric == "epe" else sepe(p, g) / px_rad
    ok = _valid_mask(valid, err.shape) & np.isfinite(err)
    edges = np.asarray(ERROR_MAP_EDGES_PX[1:-1]) * scale_px
    idx = np.searchsorted(edges, np.where(ok, err, 0), side="right")
    out = np.where(ok[..., None], ERROR_MAP_COLORS[idx], np.asarray(INVALID_COLOR)).astype(np.uint8)
    out = np.ascontiguousarray(np.moveaxis(out, -1, -3))
    if legend:
        unit, per_px = ("px", 1.0) if metric == "epe" else ("mrad", 1000.0 * px_rad)
        panel = _error_panel(metric.upper(), unit, scale_px * per_px, _label_scale(H))
        out = _with_panels(out, [panel] * int(np.prod(out.shape[:-3], dtype=np.int64)))
    return _like(out, pred)


def _error_panel(name: str, unit: str, unit_value: float, s: int) -> np.ndarray:
    """Colour bar of `error_map`: the bins bottom (small) to top (large), their edges × `unit_value` in `unit`."""
    n = len(ERROR_MAP_COLORS)
    box_w, box_h, m = 8 * s, 8 * s, 3 * s
    line = LINE_HEIGHT * s
    tick_w = 2 * s
    # a space (one character advance) between a tick and its label, as between two words, so that the
    # tick does not read as a minus sign of the label ("-0.5")
    label_x = m + box_w + tick_w + (GLYPH_WIDTH + 1) * s
    header = f"{name} ({unit})"
    labels = [_format(e * unit_value) for e in ERROR_MAP_EDGES_PX[:-1]]
    label_w = max(text_width(t, s) for t in labels + ["invalid"])
    width = max(text_width(header, s), label_x - m + label_w) + 2 * m
    bar_top = m + line + line // 2  # room for the header and half a label above the top box
    bar_bottom = bar_top + n * box_h
    height = bar_bottom + line // 2 + s + box_h + m
    panel = np.full((3, height, width), 255, np.uint8)
    _draw_text(panel, header, m, m, s)
    for i in range(n):  # bin i (from the bottom) spans rows bar_bottom - (i + 1) box_h .. bar_bottom - i box_h
        y1 = bar_bottom - i * box_h
        panel[:, y1 - box_h:y1, m:m + box_w] = ERROR_MAP_COLORS[i][:, None, None]
        panel[:, y1 - (s + 1) // 2:y1 + s // 2, m + box_w:m + box_w + tick_w] = 0  # tick at the bin's lower edge
        _draw_text(panel, labels[i], label_x, y1 - line // 2, s)
    y = bar_bottom + line // 2 + s
    panel[:, y:y + box_h, m:m + box_w] = np.asarray(INVALID_COLOR, np.uint8)[:, None, None]
    _draw_text(panel, "invalid", label_x, y + (box_h - line) // 2, s)
    return panel


def error_by_latitude(pred: Array, gt: Array, *, bins: int = 18, metric: Literal["epe", "angular"] = "epe",
                      valid: Array = None) -> tuple[np.ndarray, np.ndarray]:
    """Mean error in equal-width latitude bands.

    Each pixel row belongs to the band holding its center latitude
    `φ = π/2 − π (y + 0.5) / H` (`spherekit.regions.latitude_bands`); a
    band's value is the mean of its valid, finite pixel errors weighted by
    pixel solid angle (`spherekit.area.pixel_area`, so it estimates the mean
    over that part of the sphere), pooled over any leading batch dimensions
    (`spherekit.regions.band_means`).

    Args:
        pred: predicted flow `(..., 2, H, W)`, numpy or torch, px.
        gt: ground-truth flow, same shape.
        bins: number of bands over `[−90°, 90°]`.
        metric: `"epe"` (`spherekit.metrics.epe`, px) or `"angular"`
            (`spherekit.metrics.sepe`, the geodesic angle between the
            predicted and true endpoint rays, in degrees).
        valid: optional bool mask broadcastable to `(..., H, W)`.

    Returns:
        `(values, edges_deg)`, in the order of `latitude_bands`' `(masks, edges)`:
        `(bins,)` mean errors (NaN for empty bands) and the `(bins + 1,)` band
        edges from −90 to 90 (south to north). (Earlier versions returned
        `(edges_deg, values)`.)

    Examples:
        >>> import numpy as np
        >>> gt = np.zeros((2, 8, 16)); pred = gt + np.array([3.0, 4.0])[:, None, None]
        >>> values, edges = error_by_latitude(pred, gt, bins=4)
        >>> np.round(values, 12).tolist(), edges.tolist()
        ([5.0, 5.0, 5.0, 5.0], [-90.0, -45.0, 0.0, 45.0, 90.0])
    """
    bins = check_number(bins, "bins", integer=True, minimum=1)
    check_choice(metric, "metric", ("epe", "angular"))
    p, g = _check_pair(pred, gt)
    err = epe(p, g) if metric == "epe" else np.degrees(sepe(p, g))
    height, width = err.shape[-2:]
    ok = _valid_mask(valid, err.shape) & np.isfinite(err)
    masks, edges = latitude_bands(height, width, int(bins))
    weights = np.where(ok, pixel_area(height, width), 0.0).reshape(-1, height, width)
    return band_means(np.where(ok, err, 0.0).reshape(-1, height, width), masks, weights=weights), edges


def plot_error_vs_latitude(pred: Array, gt: Array, path: str | os.PathLike[str] | None = None, ax: Any = None,
                           bins: int = 18, metric: Literal["epe", "angular", "both"] = "both",
                           valid: Array = None, label: str | None = None) -> Any:
    """Plot the mean error per latitude band (see [`error_by_latitude`][spherekit.viz.error_by_latitude]).

    Latitude (degrees, south to north) is on the x axis. With
    `metric="both"` the EPE (px) uses the left axis and the angular error
    (degrees) a twin right axis.

    Args:
        pred: predicted flow `(..., 2, H, W)`, numpy or torch, px.
        gt: ground-truth flow, same shape.
        path: if given, the figure is saved there (format from the extension).
        ax: matplotlib Axes to draw on; default a new figure (created without
            pyplot, so no display backend is needed).
        bins: number of latitude bands.
        metric: `"epe"`, `"angular"` or `"both"`.
        valid: optional bool mask broadcastable to `(..., H, W)`.
        label: legend label for the curve(s).

    Returns:
        The matplotlib Axes drawn on (`ax.figure` is its figure).

    Raises:
        ImportError: matplotlib is not installed.

    Examples:
        >>> import numpy as np
        >>> gt = np.zeros((2, 8, 16)); pred = gt + 1.0
        >>> ax = plot_error_vs_latitude(pred, gt, bins=4, metric="epe")
        >>> ax.get_xlabel()
        'latitude (deg)'
    """
    check_choice(metric, "metric", ("epe", "angular", "both"))
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError("plot_error_vs_latitude needs matplotlib: pip install 'spherekit[io]' "
                          "(or pip install matplotlib)") from exc
    if ax is None:
        ax = Figure(figsize=(6.0, 3.5), layout="constrained").add_subplot()
    metrics: list[Literal["epe", "angular"]] = ["epe", "angular"] if metric == "both" else [metric]
    names = {"epe": "EPE (px)", "angular": "angular error (deg)"}
    axes = [ax, ax.twinx()] if metric == "both" else [ax]
    for i, (m, a) in enumerate(zip(metrics, axes, strict=False)):
        values, edges = error_by_latitude(pred, gt, bins=bins, metric=m, valid=valid)
        centers = (edges[:-1] + edges[1:]) / 2
        a.plot(centers, values, marker="o", ms=3, color=f"C{i}", ls="-" if i == 0 else "--",
               label=f"{label} {names[m]}" if label else names[m])
        a.set_ylabel(names[m], **({"color": f"C{i}"} if metric == "both" else {}))
    ax.set_xlabel("latitude (deg)")
    ax.set_xlim(-90, 90)
    ax.set_xticks(np.arange(-90, 91, 30))
    ax.grid(True, alpha=0.3)
    if label or metric == "both":
        handles = [h for a in axes for h in a.get_legend_handles_labels()[0]]
        ax.legend(handles=handles, loc="best", fontsize="small")
    if path is not None:
        save_figure(ax.figure, path)
    return ax


def save_png(path: str | os.PathLike[str], image: Array) -> None:
    """Save a uint8 channel-first image as an 8-bit PNG with [`write_image`][spherekit.io.image.write_image].

    Args:
        path: file to write (overwritten).
        image: `(C, H, W)` uint8, C = 1 (grey), 3 (RGB) or 4 (RGBA); numpy
            or torch (e.g. the output of [`flow_to_color`][spherekit.viz.flow_to_color]).

    Raises:
        TypeError: dtype other than uint8.
        ValueError: wrong shape, or an extension other than `.png` (or `.jpg` / `.jpeg`, RGB and grey).

    Examples:
        >>> import numpy as np, tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), "flow.png")
        >>> save_png(p, flow_to_color(np.ones((2, 4, 8))))
        >>> os.path.getsize(p) > 0
        True
    """
    check_array(image, "image")
    arr = to_numpy(image)
    if arr.dtype != np.uint8:
        raise InputTypeError(f"image must have dtype uint8, got {arr.dtype} (use flow_to_color / error_map output "
                             "or convert with rounding)")
    if arr.ndim != 3 or arr.shape[0] not in (1, 3, 4) or arr.shape[1] < 1 or arr.shape[2] < 1:
        raise InputError(f"image must have shape (C, H, W) with C in (1, 3, 4), got shape {tuple(arr.shape)}")
    write_image(path, arr)


def save_figure(figure: Any, path: str | os.PathLike[str], dpi: int = 120) -> None:
    """`figure.savefig(path)` through a temporary file (`spherekit._files.atomic_path`): never a cut-short file.

    The format comes from the extension of `path` (as for `savefig`).
    """
    with atomic_path(path) as tmp:
        figure.savefig(tmp, dpi=dpi, format=os.path.splitext(os.fspath(path))[1][1:].lower() or None)
