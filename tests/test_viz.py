"""Tests for spherekit.viz: colour wheel, saturation rule, legends, colour bars, error maps, latitude plots, PNGs."""

from __future__ import annotations

import colorsys
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

import spherekit as sk
from spherekit._font import text_mask
from spherekit.area import pixel_area
from spherekit.metrics import epe, sepe
from spherekit.viz import (
    ERROR_MAP_COLORS,
    ERROR_MAP_EDGES_PX,
    ERROR_SCALE_PX,
    INVALID_COLOR,
    SATURATION_PERCENTILE,
    add_title,
    color_wheel,
    error_by_latitude,
    error_map,
    flow_to_color,
    make_colorwheel,
    plot_error_vs_latitude,
    saturation_radius,
    save_png,
)


def _hue_deg(rgb) -> float:
    r, g, b = (np.asarray(rgb, dtype=float) / 255).tolist()
    return 360 * colorsys.rgb_to_hsv(r, g, b)[0]


def _direction_flow(theta: np.ndarray, radius: float = 1.0) -> np.ndarray:
    """Flow (2, 1, N) pointing in direction theta (0 = +u, pi/2 = +v = down)."""
    return np.stack([radius * np.cos(theta), radius * np.sin(theta)])[:, None, :]


# --------------------------------------------------------------------------- wheel

def test_colorwheel_segments() -> None:
    wheel = make_colorwheel()
    assert wheel.shape == (55, 3) and wheel.min() == 0 and wheel.max() == 255
    starts = {0: (255, 0, 0), 15: (255, 255, 0), 21: (0, 255, 0), 25: (0, 255, 255), 36: (0, 0, 255),
              49: (255, 0, 255)}
    for k, rgb in starts.items():
        assert tuple(wheel[k]) == rgb


def test_hue_order_follows_the_middlebury_wheel() -> None:
    """Directions turning from +u towards +v run through R, Y, G, C, B, M and back to R."""
    starts = [0, 15, 21, 25, 36, 49]
    theta = 2 * np.pi * np.array(starts) / 55
    colors = flow_to_color(_direction_flow(theta))[:, 0, :].T
    hues = [_hue_deg(c) for c in colors]
    np.testing.assert_allclose(hues, [0, 60, 120, 180, 240, 300], atol=1.5)
    fine = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    hue = np.unwrap(np.radians([_hue_deg(c) for c in flow_to_color(_direction_flow(fine))[:, 0, :].T]))
    assert np.all(np.diff(hue) > -1e-2)  # monotone (up to rounding)
    assert np.degrees(hue[-1] - hue[0]) > 355


def test_named_directions() -> None:
    colors = flow_to_color(_direction_flow(np.array([0, np.pi / 2, np.pi, 3 * np.pi / 2])))[:, 0, :].T
    right, down, left, up = (c.astype(int) for c in colors)
    assert right.tolist() == [255, 0, 0]
    assert down[0] == 255 and down[1] > 150 and down[2] == 0  # yellow-orange
    assert left[0] == 0 and left[2] > 100 and left[1] > 100  # cyan-blue
    assert up[2] == 255 and up[1] == 0 and up[0] > 50  # blue-violet
    # tiny +/- v around +u stays red on both sides (no branch-cut jump)
    eps = flow_to_color(np.array([[[1.0, 1.0]], [[1e-9, -1e-9]]]))[:, 0, :].T
    np.testing.assert_array_equal(eps[0], eps[1])


# --------------------------------------------------------------------------- flow_to_color

@pytest.mark.parametrize("shape", [(2, 3, 5), (4, 2, 3, 5), (2, 2, 2, 3, 5)])
def test_flow_to_color_shapes_and_dtype(shape) -> None:
    flow = np.random.default_rng(0).standard_normal(shape)
    out = flow_to_color(flow)
    assert isinstance(out, np.ndarray) and out.dtype == np.uint8
    assert out.shape == shape[:-3] + (3,) + shape[-2:]


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_flow_to_color_torch_parity(dtype) -> None:
    flow = torch.randn(3, 2, 8, 16, dtype=dtype) * 4
    flow[0, :, 2, 3] = float("nan")
    out = flow_to_color(flow, max_radius=5.0)
    assert isinstance(out, torch.Tensor) and out.dtype == torch.uint8 and out.device == flow.device
    np.testing.assert_array_equal(out.numpy(), flow_to_color(flow.numpy(), max_radius=5.0))
    np.testing.assert_array_equal(flow_to_color(flow).numpy(), flow_to_color(flow.numpy()))


def test_flow_to_color_radius() -> None:
    assert flow_to_color(np.zeros((2, 2, 2)))[:, 0, 0].tolist() == [255, 255, 255]
    half = np.zeros((2, 1, 1))
    half[0] = 1.0
    assert flow_to_color(half, max_radius=2.0)[:, 0, 0].tolist() == [255, 128, 128]
    sat = flow_to_color(half * 5, max_radius=2.0)
    np.testing.assert_array_equal(sat, flow_to_color(half * 2, max_radius=2.0))  # saturates, no darkening
    rng = np.random.default_rng(1)
    one = rng.standard_normal((2, 4, 6))
    batch = np.stack([one, 10 * one])  # automatic radius is per image
    out = flow_to_color(batch)
    np.testing.assert_array_equal(out[0], out[1])
    assert out[0].min() < 40  # the flows above the percentile are fully saturated
    np.testing.assert_array_equal(out[1], flow_to_color(10 * one, max_radius=saturation_radius(10 * one)))


def test_flow_to_color_non_finite_and_errors() -> None:
    flow = np.ones((2, 3, 3))
    flow[0, 1, 1] = np.nan
    flow[1, 0, 0] = np.inf
    out = flow_to_color(flow)
    assert out[:, 1, 1].tolist() == [0, 0, 0] and out[:, 0, 0].tolist() == [0, 0, 0]
    np.testing.assert_array_equal(out[:, 2, 2], flow_to_color(np.ones((2, 1, 1)))[:, 0, 0])
    huge = np.full((2, 1, 2), 1e308)
    huge[:, 0, 1] = 1.0
    assert flow_to_color(huge)[:, 0, 0].tolist() == flow_to_color(np.ones((2, 1, 1)))[:, 0, 0].tolist()
    with pytest.raises(ValueError, match=r"flow must have shape \(\.\.\., 2, H, W\).*got shape \(3, 4, 2\)"):
        flow_to_color(np.zeros((3, 4, 2)))
    with pytest.raises(ValueError, match="max_radius"):
        flow_to_color(flow, max_radius=0.0)
    with pytest.raises(TypeError, match="numpy array or a torch tensor"):
        flow_to_color([[0.0]])


def _seam_diff(colors: np.ndarray) -> tuple[int, int]:
    c = colors.astype(int)
    seam = np.abs(c[..., 0] - c[..., -1]).max()
    interior = np.abs(np.diff(c, axis=-1)).max()
    return int(seam), int(interior)


def test_no_colour_jump_at_the_seam() -> None:
    """A seam-periodic smooth flow whose direction crosses the +u branch cut exactly at the seam."""
    H, W = 32, 256
    lon = 2 * np.pi * (np.arange(W) + 0.5) / W - np.pi  # seam between column W-1 and 0 is lon = +-pi
    lat = np.pi / 2 - np.pi * (np.arange(H) + 0.5) / H
    u = 3 + np.cos(lon)[None, :] * np.cos(lat)[:, None]
    v = 0.8 * np.sin(lon)[None, :] * np.ones((H, 1))  # changes sign at the seam while u > 0
    seam, interior = _seam_diff(flow_to_color(np.stack([u, v]), max_radius=5.0))
    assert seam <= max(interior, 3)
    assert seam <= 3  # the reference (non-periodic) wheel jumps by 43 levels in blue here


def test_full_turn_of_direction_is_continuous() -> None:
    W = 512
    alpha = 2 * np.pi * (np.arange(W) + 0.5) / W
    flow = np.stack([np.cos(alpha), np.sin(alpha)])[:, None, :].repeat(4, axis=1)
    seam, interior = _seam_diff(flow_to_color(flow))
    assert interior <= 8 and seam <= interior


# --------------------------------------------------------------------------- saturation rule

def _saturation(img: np.ndarray) -> np.ndarray:
    """HSV saturation ``1 - min / max`` of a ``(3, H, W)`` uint8 image, ``(H, W)``."""
    c = img.astype(float)
    return 1.0 - c.min(axis=0) / np.maximum(c.max(axis=0), 1.0)


def _rotation(deg, H: int = 64) -> np.ndarray:
    """The exact flow of a camera rotation (intrinsic z-y-x degrees) at ``H × 2H``."""
    Q = sk.euler_to_matrix(np.array(deg, dtype=float), "zyx", frame="intrinsic", degrees=True)
    return np.asarray(sk.rotation_flow(Q, H, 2 * H))


@pytest.mark.parametrize("deg, at_least", [((8.0, 4.0, 0.0), 0.5), ((0.0, 10.0, 0.0), 0.25)])
def test_rotation_flow_is_not_near_white(deg, at_least) -> None:
    """Regression: saturated at the largest magnitude (≈ W/2 next to a pole) the picture was nearly white."""
    flow = _rotation(deg)
    lat = 90 - 180 * (np.arange(64) + 0.5) / 64
    band = np.abs(lat) < 30
    sat = np.median(_saturation(flow_to_color(flow))[band])
    assert sat > at_least
    old = np.median(_saturation(flow_to_color(flow, max_radius=float(np.hypot(*flow).max())))[band])
    assert old < 0.06  # the old default, for comparison
    # about 5 % of the sphere (by solid angle) is fully saturated
    saturated = np.hypot(*flow) >= saturation_radius(flow)
    frac = float((pixel_area(64, 128) * saturated).sum() / (4 * np.pi))
    assert 0.04 < frac < 0.07


def _weighted_fractions(flow: np.ndarray, r: float) -> tuple[float, float]:
    """Solid-angle fractions of the finite pixels with magnitude ≤ r and < r (leading dims pooled)."""
    mag = np.hypot(flow[..., 0, :, :], flow[..., 1, :, :])
    w = np.broadcast_to(pixel_area(*flow.shape[-2:]), mag.shape)
    fin = np.isfinite(mag)
    total = w[fin].sum()
    return float(w[fin & (mag <= r)].sum() / total), float(w[fin & (mag < r)].sum() / total)


@given(st.integers(2, 12), st.integers(2, 16), st.integers(1, 3), st.floats(1.0, 100.0), st.integers(0, 2**31))
def test_saturation_radius_is_the_weighted_percentile(H, W, n, q, seed) -> None:
    rng = np.random.default_rng(seed)
    flow = rng.standard_normal((n, 2, H, W)) * rng.uniform(0.1, 10)
    flow[rng.random((n, 2, H, W)) < 0.1] = np.nan
    r = saturation_radius(flow, percentile=q)
    mags = np.hypot(flow[:, 0], flow[:, 1])
    if not np.isfinite(mags).any():
        assert r == 1.0
        return
    assert r in mags  # one of the magnitudes
    at_most, below = _weighted_fractions(flow, r)
    assert at_most >= q / 100 - 1e-12 and below < q / 100 + 1e-12


def test_saturation_radius_edge_cases_and_errors() -> None:
    flow = np.zeros((2, 8, 16))
    assert saturation_radius(flow) == 1.0  # no motion: 1 px, as flow_to_color's radius
    flow[0] = np.nan
    assert saturation_radius(flow) == 1.0  # no finite pixel
    flow = np.ones((2, 8, 16))
    flow[0, 0, 0] = 1e3
    flow[1, 3, 3] = np.inf
    assert saturation_radius(flow) == pytest.approx(np.sqrt(2))
    assert saturation_radius(flow, percentile=100) == pytest.approx(np.hypot(1e3, 1))  # largest finite
    pair = np.stack([np.ones((2, 8, 16)), 3 * np.ones((2, 8, 16))])
    assert saturation_radius(pair) == pytest.approx(3 * np.sqrt(2))  # pooled over the batch
    assert saturation_radius(torch.from_numpy(pair)) == saturation_radius(pair)
    assert SATURATION_PERCENTILE == 95.0
    for bad in (0, -1, 100.5, float("nan")):
        with pytest.raises(ValueError, match=r"percentile must be in \(0, 100\]"):
            saturation_radius(pair, percentile=bad)
    for bad in ("95", None, True):
        with pytest.raises(TypeError, match="percentile must be a number"):
            saturation_radius(pair, percentile=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"flow must have shape \(\.\.\., 2, H, W\)"):
        saturation_radius(np.zeros((3, 4, 4)))


def test_non_finite_pixels_are_black_and_ignored_by_the_rule() -> None:
    flow = _rotation((8.0, 4.0, 0.0))
    bad = flow.copy()
    bad[:, 30:34, 60:70] = np.nan
    bad[0, 5, 5] = -np.inf
    out = flow_to_color(bad)
    assert INVALID_COLOR == (0, 0, 0)
    assert (out[:, 30:34, 60:70] == 0).all() and out[:, 5, 5].tolist() == [0, 0, 0]
    r = saturation_radius(bad)
    np.testing.assert_array_equal(out[:, 40:], flow_to_color(flow, max_radius=r)[:, 40:])


# --------------------------------------------------------------------------- legends and titles

def _find(haystack: np.ndarray, needle: np.ndarray) -> list[tuple[int, int]]:
    """Top-left corners where the 2-D array ``needle`` occurs in ``haystack``."""
    if needle.shape[0] > haystack.shape[0] or needle.shape[1] > haystack.shape[1]:
        return []
    win = np.lib.stride_tricks.sliding_window_view(haystack, needle.shape)
    return [tuple(int(i) for i in p) for p in np.argwhere((win == needle).all(axis=(-2, -1)))]


def _ink(img: np.ndarray) -> np.ndarray:
    return (img == 0).all(axis=0)


def _has_text(img: np.ndarray, text: str, scale: int = 1) -> bool:
    """Whether ``text`` (its ink, cropped to the ink's bounding box) is written in black in ``img``."""
    mask = text_mask(text, scale)
    rows, cols = np.nonzero(mask)
    return bool(_find(_ink(img), mask[rows.min():rows.max() + 1, cols.min():cols.max() + 1]))


def test_color_wheel_is_the_colour_coding() -> None:
    for size in (1, 2, 33, 64):
        wheel = color_wheel(size)
        assert wheel.shape == (3, size, size) and wheel.dtype == np.uint8
        c = np.arange(size) + 0.5 - size / 2
        dx, dy = np.meshgrid(c, c)
        inside = np.hypot(dx, dy) <= size / 2
        coded = flow_to_color(np.stack([dx, dy]), max_radius=max(size / 2 - 0.5, 0.5))
        np.testing.assert_array_equal(wheel[:, inside], coded[:, inside])
        assert (wheel[:, ~inside] == 255).all()
    wheel = color_wheel(33)
    assert wheel[:, 16, 32].tolist() == [255, 0, 0]  # right = +u, saturated at the rim
    assert wheel[:, 16, 16].tolist() == [255, 255, 255]  # centre = no motion
    np.testing.assert_array_equal(wheel[:, 32, 16], flow_to_color(np.array([0.0, 1.0]).reshape(2, 1, 1))[:, 0, 0])
    with pytest.raises(ValueError, match="size must be >= 1"):
        color_wheel(0)
    with pytest.raises(TypeError, match="size must be an int"):
        color_wheel(8.0)  # type: ignore[arg-type]


@pytest.mark.parametrize("H", [16, 64, 256])
def test_flow_legend_shows_the_wheel_and_the_radius(H) -> None:
    flow = _rotation((8.0, 4.0, 0.0), H)
    plain = flow_to_color(flow)
    out = flow_to_color(flow, legend=True)
    assert out.dtype == np.uint8 and out.shape[1] >= H and out.shape[2] > 2 * H
    np.testing.assert_array_equal(out[:, :H, :2 * H], plain)  # the picture itself is unchanged
    assert (out[:, H:, :2 * H] == 255).all()  # padded below with white when the panel is taller
    panel = out[:, :, 2 * H:]
    # the coloured part of the panel is exactly a colour wheel of this coding
    coloured = (panel.max(axis=0) - panel.min(axis=0)) > 0
    rows, cols = np.nonzero(coloured)
    y0, y1, x0, x1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    assert y1 - y0 == x1 - x0
    np.testing.assert_array_equal(panel[:, y0:y1, x0:x1], color_wheel(int(y1 - y0)))
    s = max(1, H // 128)
    assert _has_text(panel, f"{saturation_radius(flow):.3g} px", s) and _has_text(panel, "rim:", s)
    assert _has_text(flow_to_color(flow, max_radius=12.5, legend=True)[:, :, 2 * H:], "12.5 px", s)


def test_legend_for_batches_and_torch() -> None:
    one = _rotation((5.0, 2.0, 0.0), 16)
    batch = np.stack([one, 100 * one])  # labels of different lengths: panels padded to one size
    out = flow_to_color(batch, legend=True)
    assert out.shape[:2] == (2, 3)
    for i in range(2):
        single = flow_to_color(batch[i], legend=True)
        np.testing.assert_array_equal(out[i, :, :single.shape[1], :single.shape[2]], single)
        assert (out[i, :, single.shape[1]:] == 255).all() and (out[i, :, :, single.shape[2]:] == 255).all()
    t = flow_to_color(torch.from_numpy(batch), legend=True)
    assert isinstance(t, torch.Tensor) and t.dtype == torch.uint8
    np.testing.assert_array_equal(t.numpy(), out)
    with pytest.raises(TypeError, match="legend must be True or False"):
        flow_to_color(one, legend="yes")  # type: ignore[arg-type]


def test_add_title() -> None:
    img = flow_to_color(np.ones((2, 8, 128)))
    out = add_title(img, "Flow: 1.5 px, 45°")
    assert out.shape[1] > 8 and out.shape[2] == 128
    np.testing.assert_array_equal(out[:, -8:], img)
    assert _has_text(out[:, :-8], "Flow: 1.5 px, 45°")
    wide = add_title(img, "a title much wider than the picture it is written above")
    assert wide.shape[2] > 128 and (wide[:, -8:, 128:] == 255).all()
    np.testing.assert_array_equal(wide[:, -8:, :128], img)
    big = add_title(np.zeros((3, 256, 512), np.uint8), "x")  # font pixels grow with the picture
    assert _has_text(big[:, :-256], "x", 2)
    batch = add_title(torch.from_numpy(np.stack([img, img])), "t")
    assert isinstance(batch, torch.Tensor) and batch.shape[:2] == (2, 3)
    with pytest.raises(ValueError, match="font lacks"):
        add_title(img, "flow \u2192 1 px")
    with pytest.raises(TypeError, match="uint8"):
        add_title(img.astype(np.float32), "t")
    with pytest.raises(TypeError, match="title must be a string"):
        add_title(img, 3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="3 channels"):
        add_title(np.zeros((2, 4, 4), np.uint8), "t")


# --------------------------------------------------------------------------- error maps

def test_error_map_bins_and_masks() -> None:
    edges = np.asarray(ERROR_MAP_EDGES_PX)
    errors = np.concatenate([(edges[:-2] + edges[1:-1]) / 2, [100.0]])  # one value per bin
    gt = np.zeros((2, 1, errors.size))
    pred = gt.copy()
    pred[1, 0] = errors
    out = error_map(pred, gt)
    assert out.shape == (3, 1, 10) and out.dtype == np.uint8
    np.testing.assert_array_equal(out[:, 0].T, ERROR_MAP_COLORS)
    np.testing.assert_array_equal(error_map(pred * 2, gt, scale_px=2.0), out)  # fixed scale in scale_px units
    valid = np.ones((1, 10), bool)
    valid[0, 3] = False
    pred[0, 0, 5] = np.nan
    masked = error_map(pred, gt, valid=valid)
    assert masked[:, 0, 3].tolist() == [0, 0, 0] and masked[:, 0, 5].tolist() == [0, 0, 0]
    np.testing.assert_array_equal(masked[:, 0, 0], ERROR_MAP_COLORS[0])
    with pytest.raises(ValueError, match="same shape"):
        error_map(np.zeros((2, 2, 2)), np.zeros((2, 2, 3)))
    with pytest.raises(ValueError, match="scale_px"):
        error_map(pred, gt, scale_px=-1.0)
    with pytest.raises(ValueError, match="does not broadcast"):
        error_map(pred, gt, valid=np.ones((2, 10), bool))


def test_error_map_torch_and_batch() -> None:
    pred = torch.randn(2, 2, 4, 6) * 3
    gt = torch.zeros(2, 2, 4, 6)
    out = error_map(pred, gt)
    assert isinstance(out, torch.Tensor) and out.shape == (2, 3, 4, 6) and out.dtype == torch.uint8
    np.testing.assert_array_equal(out.numpy(), error_map(pred.numpy(), gt.numpy()))


def test_error_map_equals_the_metrics_module() -> None:
    rng = np.random.default_rng(3)
    gt = rng.standard_normal((2, 2, 16, 32)) * 4
    pred = gt + rng.standard_normal(gt.shape) * 0.6
    edges = np.asarray(ERROR_MAP_EDGES_PX[1:-1])
    np.testing.assert_array_equal(error_map(pred, gt), np.moveaxis(ERROR_MAP_COLORS[np.searchsorted(
        edges, epe(pred, gt), side="right")], -1, -3))
    sepe_px = sepe(pred, gt) * 32 / (2 * np.pi)  # equatorial pixels
    np.testing.assert_array_equal(error_map(pred, gt, metric="sepe", scale_px=0.5), np.moveaxis(ERROR_MAP_COLORS[
        np.searchsorted(edges * 0.5, sepe_px, side="right")], -1, -3))
    assert ERROR_SCALE_PX == 1.0
    with pytest.raises(ValueError, match="metric must be one of \\[.epe., .sepe.\\]"):
        error_map(pred, gt, metric="angular")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="legend must be True or False"):
        error_map(pred, gt, legend=1)  # type: ignore[arg-type]


def test_sepe_map_shows_smaller_angles_near_the_poles() -> None:
    H, W = 32, 64
    gt = np.zeros((2, H, W))
    pred = gt.copy()
    pred[0] = 1.5  # the same 1.5 px east everywhere
    e = error_map(pred, gt, metric="sepe")
    assert e[:, H // 2, 0].tolist() == ERROR_MAP_COLORS[5].tolist()  # [1, 2) equatorial px at the equator
    assert e[:, 0, 0].tolist() == ERROR_MAP_COLORS[1].tolist()  # cos(87.2°) × 1.5 px: [1/16, 1/8) at the pole
    assert (error_map(pred, gt) == ERROR_MAP_COLORS[5][:, None, None]).all()  # EPE: the same everywhere


def _bar_boxes(panel: np.ndarray) -> list[float]:
    """Mean row of the pixels of each ERROR_MAP_COLORS entry in a colour-bar panel."""
    rows = []
    for c in ERROR_MAP_COLORS:
        ys, _ = np.nonzero((panel == c[:, None, None]).all(axis=0))
        assert ys.size, c
        rows.append(float(ys.mean()))
    return rows


@pytest.mark.parametrize("metric, scale, unit, labels", [
    ("epe", 1.0, "px", ["0", "0.0625", "0.125", "1", "16"]),
    ("epe", 2.0, "px", ["0.125", "2", "32"]),
    ("sepe", 1.0, "mrad", ["0", "98.2", "196", "12.3"]),  # 1 equatorial px of W = 512 is 12.27 mrad
])
def test_error_colour_bar(metric, scale, unit, labels) -> None:
    rng = np.random.default_rng(4)
    gt = rng.standard_normal((2, 8, 512))
    pred = gt + rng.standard_normal(gt.shape)
    pred[:, 0, :3] = np.nan
    plain = error_map(pred, gt, metric=metric, scale_px=scale)
    out = error_map(pred, gt, metric=metric, scale_px=scale, legend=True)
    np.testing.assert_array_equal(out[:, :8, :512], plain)
    panel = out[:, :, 512:]
    rows = _bar_boxes(panel)
    assert rows == sorted(rows, reverse=True)  # small errors at the bottom, large at the top
    assert _has_text(panel, f"{metric.upper()} ({unit})")
    for t in labels + ["invalid"]:
        assert _has_text(panel, t), t
    swatch = _find(_ink(panel), np.ones((8, 8), bool))  # the invalid colour, below the bar
    assert swatch and min(y for y, _ in swatch) > rows[0]


def test_error_map_legend_torch_batch() -> None:
    pred = torch.randn(2, 2, 8, 16) * 3
    gt = torch.zeros(2, 2, 8, 16)
    out = error_map(pred, gt, legend=True)
    assert isinstance(out, torch.Tensor) and out.shape[:2] == (2, 3) and out.shape[-1] > 16
    np.testing.assert_array_equal(out.numpy(), error_map(pred.numpy(), gt.numpy(), legend=True))
    np.testing.assert_array_equal(out[0, :, :8, :16].numpy(), error_map(pred[0], gt[0]).numpy())


# --------------------------------------------------------------------------- error vs latitude

def test_error_by_latitude_bands() -> None:
    H, W = 18, 36
    gt = np.zeros((2, H, W))
    pred = gt.copy()
    pred[0, :3] = 2.0  # error only in the northernmost 3 rows (lat > 60 deg)
    values, edges = error_by_latitude(pred, gt, bins=6)  # the order of regions.latitude_bands: (per band, edges)
    np.testing.assert_allclose(edges, [-90, -60, -30, 0, 30, 60, 90])
    np.testing.assert_array_equal(edges, sk.regions.latitude_bands(H, W, 6)[1])
    np.testing.assert_allclose(values, [0, 0, 0, 0, 0, 2.0])
    pred[0, 0] = 5.0  # area weighting inside a band: the polar row counts less
    values, _ = error_by_latitude(pred, gt, bins=6)
    lat_edges = np.radians(90 - 10 * np.arange(4))
    area = np.sin(lat_edges[:-1]) - np.sin(lat_edges[1:])
    np.testing.assert_allclose(values[-1], (5 * area[0] + 2 * area[1] + 2 * area[2]) / area.sum())
    values, _ = error_by_latitude(pred, gt, bins=36)  # more bands than rows: empty bands are NaN
    assert np.isnan(values).sum() == 18
    valid = np.zeros((H, W), bool)
    valid[H // 2:] = True  # southern half only
    values, _ = error_by_latitude(pred, gt, bins=2, valid=valid)
    assert values[0] == 0 and np.isnan(values[1])


def test_error_by_latitude_angular_closed_form() -> None:
    H, W = 16, 32
    gt = np.zeros((1, 2, H, W))
    pred = gt.copy()
    pred[:, 0] = 1.0  # one pixel east: same latitude, longitude differs by 2 pi / W
    values, _ = error_by_latitude(pred, gt, bins=H, metric="angular")
    lat = np.pi / 2 - np.pi * (np.arange(H)[::-1] + 0.5) / H  # bands run south to north
    dlon = 2 * np.pi / W
    expected = np.degrees(np.arccos(np.sin(lat) ** 2 + np.cos(lat) ** 2 * np.cos(dlon)))
    np.testing.assert_allclose(values, expected, rtol=1e-9)
    tiny = gt.copy()
    tiny[:, 1] = 1e-7  # the atan2 formula stays accurate for tiny angles
    values, _ = error_by_latitude(tiny, gt, bins=1, metric="angular")
    np.testing.assert_allclose(values, np.degrees(1e-7 * np.pi / H), rtol=1e-6)
    tiny[:, 1] = 1e-10  # regression: the angle of the endpoint rays themselves kept only ~5 digits here
    values, _ = error_by_latitude(tiny, gt, bins=1, metric="angular")
    np.testing.assert_allclose(values, np.degrees(1e-10 * np.pi / H), rtol=1e-9)
    with pytest.raises(ValueError, match="metric"):
        error_by_latitude(pred, gt, metric="sepe")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="bins"):
        error_by_latitude(pred, gt, bins=0)


def test_error_by_latitude_torch_matches_numpy() -> None:
    pred, gt = torch.randn(2, 2, 8, 16), torch.randn(2, 2, 8, 16)
    for metric in ("epe", "angular"):
        a = error_by_latitude(pred, gt, bins=4, metric=metric)[0]
        b = error_by_latitude(pred.numpy(), gt.numpy(), bins=4, metric=metric)[0]
        np.testing.assert_array_equal(a, b)


def test_error_by_latitude_equals_the_metrics_module() -> None:
    """Band means are the solid-angle-weighted means of `metrics.epe` / `metrics.sepe` over the bands' rows."""
    rng = np.random.default_rng(5)
    H, W = 24, 48
    gt = rng.standard_normal((3, 2, H, W)) * 5
    pred = gt + rng.standard_normal(gt.shape)
    pred[0, :, 0] += 30.0  # endpoints beyond the north pole: sepe's "sphere" rule
    valid = rng.random((3, H, W)) > 0.2
    masks, edges = sk.regions.latitude_bands(H, W, 6)
    area = pixel_area(H, W)
    for metric, per_pixel in (("epe", epe(pred, gt)), ("angular", np.degrees(sepe(pred, gt)))):
        values, got_edges = error_by_latitude(pred, gt, bins=6, metric=metric, valid=valid)
        np.testing.assert_array_equal(got_edges, edges)
        expected = [(per_pixel * area * (valid & m)).sum() / (area * (valid & m)).sum() for m in masks]
        np.testing.assert_allclose(values, expected, rtol=1e-12)


@pytest.mark.parametrize("metric", ["epe", "angular", "both"])
def test_plot_error_vs_latitude_writes_file(tmp_path: Path, metric: str) -> None:
    rng = np.random.default_rng(2)
    gt = rng.standard_normal((2, 16, 32))
    pred = gt + rng.standard_normal((2, 16, 32)) * 0.3
    path = tmp_path / f"lat_{metric}.png"
    ax = plot_error_vs_latitude(torch.from_numpy(pred), torch.from_numpy(gt), path=path, bins=8, metric=metric,
                                label="model")
    assert path.exists() and path.stat().st_size > 1000
    assert ax.get_xlabel() == "latitude (deg)"
    assert len(ax.figure.axes) == (2 if metric == "both" else 1)
    line = ax.get_lines()[0]
    np.testing.assert_allclose(line.get_xdata(), np.linspace(-78.75, 78.75, 8))


def test_plot_on_given_axes_and_errors(tmp_path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.add_subplot()
    gt = np.zeros((2, 8, 16))
    assert plot_error_vs_latitude(gt + 1, gt, ax=ax, bins=4, metric="epe") is ax
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), np.sqrt(2))
    with pytest.raises(ValueError, match="metric"):
        plot_error_vs_latitude(gt, gt, metric="sepe")  # type: ignore[arg-type]


def test_plot_without_matplotlib_is_a_clear_import_error(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(ImportError, match="needs matplotlib"):
        plot_error_vs_latitude(np.zeros((2, 4, 8)), np.zeros((2, 4, 8)))


# --------------------------------------------------------------------------- save_png

def test_save_png_round_trip(tmp_path: Path) -> None:
    from PIL import Image

    img = flow_to_color(torch.randn(2, 6, 12))
    save_png(tmp_path / "c.png", img)
    with Image.open(tmp_path / "c.png") as im:
        assert im.mode == "RGB"
        np.testing.assert_array_equal(np.asarray(im).transpose(2, 0, 1), img.numpy())
    grey = np.arange(12, dtype=np.uint8).reshape(1, 3, 4)
    save_png(tmp_path / "g.png", grey)
    with Image.open(tmp_path / "g.png") as im:
        assert im.mode == "L"
        np.testing.assert_array_equal(np.asarray(im), grey[0])


def test_save_png_errors(tmp_path: Path, monkeypatch) -> None:
    with pytest.raises(TypeError, match="uint8, got float64"):
        save_png(tmp_path / "a.png", np.zeros((3, 2, 2)))
    with pytest.raises(ValueError, match=r"\(C, H, W\) with C in \(1, 3, 4\), got shape \(2, 2, 3\)"):
        save_png(tmp_path / "a.png", np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(ValueError, match=r"unknown image file extension '\.bmp'"):
        save_png(tmp_path / "a.bmp", np.zeros((3, 2, 2), np.uint8))
    assert not (tmp_path / "a.png").exists() and not (tmp_path / "a.bmp").exists()


def _blank_after_first_run(row: np.ndarray) -> int:
    """Blank pixels between the first run of ink in a boolean row and the next ink."""
    ink = np.flatnonzero(row)
    end = ink[0] + int(np.argmin(np.diff(np.append(ink, -1)) == 1)) + 1  # one past the first run
    later = ink[ink > end]
    assert later.size, "no ink after the first run"
    return int(later[0] - end)


@pytest.mark.parametrize("H", [8, 256])  # label scales 1 and 2
def test_error_colour_bar_ticks_do_not_read_as_minus_signs(H) -> None:
    gt = np.zeros((2, H, 2 * H))
    out = error_map(gt, gt, legend=True)
    panel = out[:, :, 2 * H:]
    s = max(1, H // 128)
    on_box = np.zeros(panel.shape[1:], bool)
    for c in ERROR_MAP_COLORS:
        on_box |= (panel == c[:, None, None]).all(axis=0)
    box_end = int(np.nonzero(on_box)[1].max()) + 1
    ink = (panel == 0).all(axis=0)
    bar_rows = np.flatnonzero(on_box.any(axis=1))
    tick_rows = np.flatnonzero(ink[:, box_end])
    tick_rows = tick_rows[(tick_rows >= bar_rows[0]) & (tick_rows <= bar_rows[-1] + s)]  # not the header
    groups = np.split(tick_rows, np.flatnonzero(np.diff(tick_rows) > 1) + 1)
    labels = [f"{e:.3g}" for e in ERROR_MAP_EDGES_PX[:-1]]
    assert len(groups) == len(labels)
    for rows, label in zip(sorted(groups, key=lambda g: -g[0]), labels, strict=True):  # bottom (0) to top
        # the blank a space leaves between a minus sign and the label, in columns
        needed = _blank_after_first_run(text_mask("- " + label, s).any(axis=0))
        # the tick and its label's columns, on rows the labels above and below do not reach
        band = ink[rows[0] - 3 * s:rows[-1] + 2 * s + 1, box_end - 1:].any(axis=0)
        assert _blank_after_first_run(band) >= needed, label
