"""Flow and error visualisation for ERP images: colour-wheel flow images, error maps, error vs latitude.

All images are channel-first uint8 ``(..., 3, H, W)`` (see the conventions),
returned as the caller's array type (numpy array, or torch tensor on the
input's device). matplotlib and pillow are imported only by the functions that
need them (:func:`plot_error_vs_latitude`, :func:`save_png`).
"""

from __future__ import annotations

import os
from typing import Any, Literal

import numpy as np

from spherekit._array import check_array, check_choice, check_image, check_number, is_torch, to_numpy

__all__ = [
    "make_colorwheel",
    "flow_to_color",
    "error_map",
    "ERROR_MAP_EDGES_PX",
    "ERROR_MAP_COLORS",
    "error_by_latitude",
    "plot_error_vs_latitude",
    "save_png",
]

#: Error-map bin edges in units of ``scale_px`` (KITTI devkit palette bins): 0, 1/16, ..., 16, inf.
ERROR_MAP_EDGES_PX = (0.0, 0.0625, 0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, float("inf"))
#: RGB colour of each error-map bin, from small (blue) to large (red) errors.
ERROR_MAP_COLORS = np.array([
    (49, 54, 149), (69, 117, 180), (116, 173, 209), (171, 217, 233), (224, 243, 248),
    (254, 224, 144), (253, 174, 97), (244, 109, 67), (215, 48, 39), (165, 0, 38)], dtype=np.uint8)


def make_colorwheel() -> np.ndarray:
    """The Middlebury flow colour wheel (Baker et al., 2011).

    Returns:
        ``(55, 3)`` float64 RGB values in ``[0, 255]``: 15 red→yellow, 6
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


def flow_to_color(flow: Any, max_radius: float | None = None) -> Any:
    """Colour a flow field with the Middlebury colour wheel.

    Hue is the flow direction (+u = red, +v (down) = yellow, −u = cyan,
    −v (up) = blue/violet, in the wheel order R→Y→G→C→B→M→R for directions
    turning from +u to +v), saturation the magnitude relative to
    ``max_radius``.

    Convention: two deliberate differences from the Middlebury/``flow_vis``
    code make the colour a continuous function of the flow (so a flow that is
    continuous across the ERP seam has no colour jump there): the wheel is
    interpolated periodically (the last entry blends into the first; the
    reference code leaves a 43-level jump in blue at the +u direction), and
    magnitudes above ``max_radius`` saturate instead of being darkened by
    0.75. Values are rounded, not truncated, to uint8. Non-finite pixels are
    black.

    Args:
        flow: ``(..., 2, H, W)`` numpy array or torch tensor, pixels.
        max_radius: magnitude (px) shown fully saturated. Default: the largest
            finite magnitude of each ``(2, H, W)`` field (1 if it is 0).

    Returns:
        ``(..., 3, H, W)`` uint8 RGB, the caller's array type and device.

    Raises:
        ValueError: wrong shape or a non-positive ``max_radius``.

    Examples:
        >>> import numpy as np
        >>> flow = np.zeros((2, 4, 8)); flow[0] = 1.0  # pure +u
        >>> flow_to_color(flow)[:, 0, 0].tolist()
        [255, 0, 0]
    """
    check_image(flow, "flow", channels=2)
    if max_radius is not None:
        max_radius = check_number(max_radius, "max_radius", positive=True)
    f = np.asarray(to_numpy(flow), dtype=np.float64)
    u, v = f[..., 0, :, :], f[..., 1, :, :]
    finite = np.isfinite(u) & np.isfinite(v)
    with np.errstate(over="ignore"):
        rad = np.where(finite, np.hypot(np.where(finite, u, 0), np.where(finite, v, 0)), 0.0)
    if max_radius is None:
        scale = rad.max(axis=(-2, -1), keepdims=True)
        scale = np.where(scale > 0, scale, 1.0)
    else:
        scale = float(max_radius)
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
    out = np.where(finite[..., None], np.round(255 * col), 0).astype(np.uint8)
    return _like(np.ascontiguousarray(np.moveaxis(out, -1, -3)), flow)


def _check_pair(pred: Any, gt: Any) -> tuple[np.ndarray, np.ndarray]:
    check_image(pred, "pred", channels=2)
    check_image(gt, "gt", channels=2)
    if tuple(pred.shape) != tuple(gt.shape):
        raise ValueError(f"pred and gt must have the same shape (..., 2, H, W), got {tuple(pred.shape)} "
                         f"and {tuple(gt.shape)}")
    if is_torch(pred) != is_torch(gt):
        raise TypeError(f"pred and gt must both be numpy arrays or both torch tensors, got {type(pred).__name__} "
                        f"and {type(gt).__name__}")
    return (np.asarray(to_numpy(pred), dtype=np.float64), np.asarray(to_numpy(gt), dtype=np.float64))


def _valid_mask(valid: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``valid`` broadcast to ``shape`` = ``(..., H, W)`` as bool (None = all valid)."""
    if valid is None:
        return np.ones(shape, bool)
    check_array(valid, "valid")
    m = to_numpy(valid)
    if m.dtype != bool:
        raise TypeError(f"valid must be a boolean mask, got dtype {m.dtype}")
    try:
        return np.broadcast_to(m, shape)
    except ValueError:
        raise ValueError(f"valid of shape {m.shape} does not broadcast to the flow's (..., H, W) = {shape}") from None


def _epe(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Per-pixel endpoint error ``(..., H, W)`` in px (horizontal difference not wrapped)."""
    d = pred - gt
    return np.hypot(d[..., 0, :, :], d[..., 1, :, :])


def _rays(x: np.ndarray, y: np.ndarray, height: int, width: int) -> np.ndarray:
    lon = 2 * np.pi * (x + 0.5) / width - np.pi
    lat = np.pi / 2 - np.pi * (y + 0.5) / height
    return np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=-1)


def _endpoint_angle(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Per-pixel geodesic angle (radians) between the predicted and true endpoint rays."""
    height, width = pred.shape[-2:]
    ys, xs = np.meshgrid(np.arange(height, dtype=np.float64), np.arange(width, dtype=np.float64), indexing="ij")
    a = _rays(xs + pred[..., 0, :, :], ys + pred[..., 1, :, :], height, width)
    b = _rays(xs + gt[..., 0, :, :], ys + gt[..., 1, :, :], height, width)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def error_map(pred: Any, gt: Any, *, valid: Any = None, scale_px: float = 1.0) -> Any:
    """Colour image of the per-pixel endpoint error on a fixed scale.

    The EPE ``|pred − gt|`` (px, horizontal difference not wrapped, as in the
    published tables) is binned by :data:`ERROR_MAP_EDGES_PX` ``× scale_px``
    (``[0, 1/16)``, ``[1/16, 1/8)``, ..., ``[16, ∞)``) and painted with
    :data:`ERROR_MAP_COLORS` (blue = small, red = large; the KITTI devkit
    palette). The scale is fixed, so maps of different images are comparable.
    Invalid or non-finite pixels are black.

    Args:
        pred: predicted flow ``(..., 2, H, W)``, numpy or torch, px.
        gt: ground-truth flow, same shape.
        valid: optional bool mask broadcastable to ``(..., H, W)``.
        scale_px: EPE (px) of one unit of the bin edges.

    Returns:
        ``(..., 3, H, W)`` uint8 RGB, the type and device of ``pred``.

    Examples:
        >>> import numpy as np
        >>> gt = np.zeros((2, 2, 4)); pred = gt.copy(); pred[0, 0, 0] = 20.0
        >>> error_map(pred, gt)[:, 0, :2].T.tolist()
        [[165, 0, 38], [49, 54, 149]]
    """
    scale_px = check_number(scale_px, "scale_px", positive=True)
    p, g = _check_pair(pred, gt)
    err = _epe(p, g)
    ok = _valid_mask(valid, err.shape) & np.isfinite(err)
    edges = np.asarray(ERROR_MAP_EDGES_PX[1:-1]) * scale_px
    idx = np.searchsorted(edges, np.where(ok, err, 0), side="right")
    out = np.where(ok[..., None], ERROR_MAP_COLORS[idx], 0).astype(np.uint8)
    return _like(np.ascontiguousarray(np.moveaxis(out, -1, -3)), pred)


def error_by_latitude(pred: Any, gt: Any, *, bins: int = 18, metric: Literal["epe", "angular"] = "epe",
                      valid: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Mean error in equal-width latitude bands.

    Each pixel row belongs to the band holding its center latitude
    ``φ = π/2 − π (y + 0.5) / H``; a band's value is the mean of its valid,
    finite pixel errors weighted by pixel solid angle (so it estimates the
    mean over that part of the sphere), pooled over any leading batch
    dimensions.

    Args:
        pred: predicted flow ``(..., 2, H, W)``, numpy or torch, px.
        gt: ground-truth flow, same shape.
        bins: number of bands over ``[−90°, 90°]``.
        metric: ``"epe"`` (endpoint error, px) or ``"angular"`` (geodesic
            angle between the predicted and true endpoint rays, degrees).
        valid: optional bool mask broadcastable to ``(..., H, W)``.

    Returns:
        ``(edges_deg, values)``: ``(bins + 1,)`` band edges from −90 to 90
        (south to north) and ``(bins,)`` mean errors, NaN for empty bands.

    Examples:
        >>> import numpy as np
        >>> gt = np.zeros((2, 8, 16)); pred = gt + np.array([3.0, 4.0])[:, None, None]
        >>> edges, values = error_by_latitude(pred, gt, bins=4)
        >>> np.round(values, 12).tolist()
        [5.0, 5.0, 5.0, 5.0]
    """
    bins = check_number(bins, "bins", integer=True, minimum=1)
    check_choice(metric, "metric", ("epe", "angular"))
    p, g = _check_pair(pred, gt)
    err = _epe(p, g) if metric == "epe" else np.degrees(_endpoint_angle(p, g))
    height, width = err.shape[-2:]
    ok = _valid_mask(valid, err.shape) & np.isfinite(err)
    edges_lat = np.pi / 2 - np.pi * np.arange(height + 1) / height  # row edges, north to south
    row_area = (2 * np.pi / width) * (np.sin(edges_lat[:-1]) - np.sin(edges_lat[1:]))
    lat_deg = 90.0 - 180.0 * (np.arange(height) + 0.5) / height
    band = np.minimum(((lat_deg + 90.0) / 180.0 * bins).astype(np.int64), bins - 1)
    w = np.where(ok, row_area[:, None], 0.0).reshape(-1, height, width).sum(axis=(0, 2))
    s = np.where(ok, err * row_area[:, None], 0.0).reshape(-1, height, width).sum(axis=(0, 2))
    num = np.bincount(band, weights=s, minlength=bins)
    den = np.bincount(band, weights=w, minlength=bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        values = np.where(den > 0, num / den, np.nan)
    return np.linspace(-90.0, 90.0, bins + 1), values


def plot_error_vs_latitude(pred: Any, gt: Any, path: str | os.PathLike[str] | None = None, ax: Any = None,
                           bins: int = 18, metric: Literal["epe", "angular", "both"] = "both",
                           valid: Any = None, label: str | None = None) -> Any:
    """Plot the mean error per latitude band (see :func:`error_by_latitude`).

    Latitude (degrees, south to north) is on the x axis. With
    ``metric="both"`` the EPE (px) uses the left axis and the angular error
    (degrees) a twin right axis.

    Args:
        pred: predicted flow ``(..., 2, H, W)``, numpy or torch, px.
        gt: ground-truth flow, same shape.
        path: if given, the figure is saved there (format from the extension).
        ax: matplotlib Axes to draw on; default a new figure (created without
            pyplot, so no display backend is needed).
        bins: number of latitude bands.
        metric: ``"epe"``, ``"angular"`` or ``"both"``.
        valid: optional bool mask broadcastable to ``(..., H, W)``.
        label: legend label for the curve(s).

    Returns:
        The matplotlib Axes drawn on (``ax.figure`` is its figure).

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
    metrics = ["epe", "angular"] if metric == "both" else [metric]
    names = {"epe": "EPE (px)", "angular": "angular error (deg)"}
    axes = [ax, ax.twinx()] if metric == "both" else [ax]
    for i, (m, a) in enumerate(zip(metrics, axes)):
        edges, values = error_by_latitude(pred, gt, bins=bins, metric=m, valid=valid)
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
        ax.figure.savefig(path, dpi=120)
    return ax


def save_png(path: str | os.PathLike[str], image: Any) -> None:
    """Save a uint8 channel-first image as an 8-bit PNG with pillow.

    Args:
        path: file to write (overwritten).
        image: ``(C, H, W)`` uint8, C = 1 (grey), 3 (RGB) or 4 (RGBA); numpy
            or torch (e.g. the output of :func:`flow_to_color`).

    Raises:
        ImportError: pillow is not installed.
        TypeError: dtype other than uint8.
        ValueError: wrong shape.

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
        raise TypeError(f"image must have dtype uint8, got {arr.dtype} (use flow_to_color / error_map output "
                        "or convert with rounding)")
    if arr.ndim != 3 or arr.shape[0] not in (1, 3, 4) or arr.shape[1] < 1 or arr.shape[2] < 1:
        raise ValueError(f"image must have shape (C, H, W) with C in (1, 3, 4), got shape {tuple(arr.shape)}")
    try:
        from PIL import Image
    except ImportError as exc:
        raise ImportError("save_png needs pillow: pip install 'spherekit[io]' (or pip install pillow)") from exc
    hwc = np.ascontiguousarray(arr.transpose(1, 2, 0))
    Image.fromarray(hwc[..., 0] if arr.shape[0] == 1 else hwc).save(path)
