"""Streaming flow-error summary: `update(pred, gt, valid)` per batch, `compute()`, `reset()`.

The accumulator keeps, per image and region, the float64 weighted sums of
every metric and of the weights (a handful of numbers per image, on the
inputs' device: a torch `update` never synchronises with the host). Each
image's sums are computed alone, the same way whatever batch it comes in, and
`compute()` adds them with `math.fsum`, so the result does not depend
on how the images were split into batches, and
[`spherekit.metrics.flow_metrics`][spherekit.metrics.summary.flow_metrics] (which is one `update` + `compute`)
gives exactly the same numbers.

The region sums are matrix products of the float64 metric maps with the
region weights, over blocks of rows (a few MB of float64 at a time, never a
full-size `(K, H, W)` map); the region masks and row weights of a protocol
and size are built once and shared by every accumulator (a small LRU cache).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._array import array_namespace, check_array, is_torch, to_numpy
from .._cache import LRUCache
from ..errors import InputError, InputTypeError
from ..typing import Array
from .pointwise import check_flow_pair, epe, mpf_rad, outlier_mask, sepe
from .protocols import METRICS, Protocol, ProtocolLike, get_protocol, unit_scale

__all__ = ["FlowMetricAccumulator", "FlowMetrics"]

_UNKNOWN_FLOW = 1e7  # the TanImg code's UNKNOWN_FLOW_THRESH
#: pixels per row block of the region sums: numpy (cache sized), torch on the CPU, torch on an accelerator
_BLOCK_PIXELS = {"numpy": 1 << 14, "cpu": 1 << 17, "device": 1 << 19}


@dataclass(frozen=True)
class _Static:
    """What the region sums of one protocol need at one size, on one device (read-only, shared).

    Attributes:
        masks: `(R, H, W)` bool region masks.
        rows: `(H, 1)` float64 solid angle of each row's pixels, or `None` (not area weighted).
        den: `(R,)` float64 Σ weights of each region when every pixel is valid.
        cnt: `(R,)` float64 pixel count of each region.
    """

    masks: Any
    rows: Any
    den: Any
    cnt: Any


#: region masks and weights per (regions, rounding, polar_lat_deg, area_weighted, H, W, device):
#: about R·H·W bytes each (8 MB for four regions at 1024×2048)
_STATIC: LRUCache[_Static] = LRUCache(4)
_STATIC_LOCK = threading.RLock()


def _static(p: Protocol, H: int, W: int, like: Any) -> _Static:
    """The cached `_Static` of protocol `p` at `H × W` on `like`'s device."""
    device = str(like.device) if is_torch(like) else "numpy"
    key = (p.regions, p.rounding, p.polar_lat_deg, p.area_weighted, H, W, device)

    def to_device() -> _Static:
        import torch

        st = _static(p, H, W, np.empty(0))
        return _Static(*(None if a is None else torch.as_tensor(np.array(a), device=like.device)
                         for a in (st.masks, st.rows, st.den, st.cnt)))

    with _STATIC_LOCK:
        return _STATIC.get(key, (lambda: _build_static(p, H, W)) if device == "numpy" else to_device)


def _build_static(p: Protocol, H: int, W: int) -> _Static:
    """Region masks, row weights, Σ weights and counts of protocol `p` at `H × W` (numpy, read-only)."""
    from ..area import row_areas
    from ..regions import region_masks

    m = region_masks(H, W, p.polar_lat_deg, rounding=p.rounding)
    masks = np.stack([m[r] for r in p.regions])
    per_row = masks.sum(axis=-1, dtype=np.float64)  # (R, H) pixels of each region in each row
    cnt = per_row.sum(axis=-1)
    rows = row_areas(H, W)[:, None] if p.area_weighted else None  # pixel_area is constant along rows
    den = (per_row * rows[:, 0]).sum(axis=-1) if rows is not None else cnt.copy()
    for a in (masks, rows, den, cnt):
        if a is not None:
            a.flags.writeable = False
    return _Static(masks, rows, den, cnt)


@dataclass(frozen=True)
class FlowMetrics:
    """Result of a flow-error summary.

    Attributes:
        values: `values[region][metric]` as Python floats (`nan` when a
            region has no valid pixel). `epe` in pixels, `sepe` in
            `protocol.unit`, `px1`/`px3`/`px5` (EPE below 1/3/5 px) and
            `fl_all` (EPE > 3 px and > 5 % of `|gt|`) as fractions in [0, 1].
        counts: `counts[region]` = `{"images": …, "pixels": …}`, the images
            with at least one valid pixel in the region and the valid pixels.
        protocol: the resolved [`Protocol`][spherekit.metrics.protocols.Protocol] (every choice made).
        size: `(H, W)` of the images.
    """

    values: dict[str, dict[str, float]]
    counts: dict[str, dict[str, int]]
    protocol: Protocol
    size: tuple[int, int]

    def __getitem__(self, region: str) -> dict[str, float]:
        return self.values[region]

    def as_dict(self, sep: str = "/") -> dict[str, float]:
        """Flat `{"region/metric": value}` (handy for loggers)."""
        return {f"{r}{sep}{k}": v for r, d in self.values.items() for k, v in d.items()}

    def __str__(self) -> str:
        p = self.protocol
        head = f"{'region':>8} " + " ".join(f"{k:>10}" for k in METRICS)
        lines = [f"protocol={p.name} unit(sepe)={p.unit} area_weighted={p.area_weighted} endpoint={p.endpoint}",
                 head]
        for r, d in self.values.items():
            lines.append(f"{r:>8} " + " ".join(f"{d[k]:10.4f}" for k in METRICS))
        return "\n".join(lines)


class FlowMetricAccumulator:
    """Accumulate EPE / SEPE / px1-3-5 / Fl-all over images, per region, then summarise.

    Args:
        protocol: a name in `PROTOCOLS`, a
            [`Protocol`][spherekit.metrics.protocols.Protocol], or `None` (`"default"`).
        **overrides: [`Protocol`][spherekit.metrics.protocols.Protocol] fields that replace the protocol's
            (`unit`, `aggregation`, `area_weighted`, `endpoint`, `regions`…;
            `None` values are ignored).

    Examples:
        >>> import numpy as np
        >>> acc = FlowMetricAccumulator(unit="px_equator")
        >>> g = np.zeros((2, 2, 8, 16)); p = g.copy(); p[:, 1] = 0.5
        >>> for b in range(2):
        ...     acc.update(p[b:b + 1], g[b:b + 1])
        >>> r = acc.compute()
        >>> round(r["all"]["epe"], 6), round(r["all"]["sepe"], 6), r.counts["all"]
        (0.5, 0.5, {'images': 2, 'pixels': 256})
    """

    def __init__(self, protocol: ProtocolLike = None, **overrides: Any) -> None:
        self.protocol = get_protocol(protocol).with_(**overrides)
        self.reset()

    def reset(self) -> None:
        """Forget every accumulated image (the protocol is kept)."""
        self._rows: list[Any] = []
        self._size: tuple[int, int] | None = None

    @property
    def n_images(self) -> int:
        """Number of images accumulated so far."""
        return sum(int(r.shape[0]) for r in self._rows)

    def update(self, pred: Array, gt: Array, valid: Array = None) -> None:
        """Add a batch of images.

        Args:
            pred: predicted flows `(..., 2, H, W)` (numpy or torch; any leading dims are images).
            gt: ground-truth flows, same shape and array type.
            valid: optional validity `(..., H, W)` or `(..., 1, H, W)` (bool, or
                numeric with `>= 0.5` valid), broadcastable to the images.
                Pixels with a non-finite ground truth are always invalid.
        """
        _, pred, gt = check_flow_pair(pred, gt)
        H, W = int(pred.shape[-2]), int(pred.shape[-1])
        if self._size is None:
            self._size = (H, W)
        elif self._size != (H, W):
            raise InputError(f"all images must have the same size {self._size}, got {(H, W)}")
        xp = array_namespace(pred)
        if is_torch(pred):
            pred, gt = pred.detach(), gt.detach()
            if valid is not None and is_torch(valid):
                valid = valid.detach()
        batch = tuple(pred.shape[:-3])
        n = int(np.prod(batch)) if batch else 1
        pred_i = xp.reshape(pred, (n, 2, H, W))
        gt_i = xp.reshape(gt, (n, 2, H, W))
        valid_i = self._valid(valid, batch, n, H, W, pred)
        st = _static(self.protocol, H, W, pred)
        rows = [self._image_row(xp, pred_i[b], gt_i[b], None if valid_i is None else valid_i[b], st)
                for b in range(n)]
        if rows:
            self._rows.append(xp.stack(rows, axis=0))
        else:  # an empty batch: no image, but the size is known (compute() gives NaN and zero counts)
            kw = {"device": pred.device} if is_torch(pred) else {}
            self._rows.append(xp.zeros((0, len(self.protocol.regions), len(METRICS) + 2), dtype=xp.float64, **kw))

    def batch_rows(self, pred: Array, gt: Array, valid: Array = None) -> Any:
        """Per-image sums `(n, R, K + 2)` (float64, inputs' device) of a batch, without accumulating them.

        Column `k < K` holds `Σ w·metric_k`, column `K` `Σ w` and column
        `K + 1` the valid pixel count, for each region `R` of the protocol.
        Used by the torchmetrics wrapper;
        [`summarise`][spherekit.metrics.accumulator.FlowMetricAccumulator.summarise] turns stacked rows into a result.
        """
        saved, size = self._rows, self._size
        self._rows = []
        try:
            self.update(pred, gt, valid)
            return self._rows[0]
        finally:
            self._rows, self._size = saved, size if size is not None else self._size

    def _valid(self, valid: Any, batch: tuple[int, ...], n: int, H: int, W: int, like: Any) -> Any:
        if valid is None:
            return None
        check_array(valid, "valid", min_ndim=2)
        if is_torch(valid) != is_torch(like):
            raise InputTypeError(f"valid must be the same array type as pred, got {type(valid).__name__}")
        xp = array_namespace(valid)
        shape = tuple(valid.shape)
        if len(shape) >= 3 and shape[-3] == 1 and len(shape) == len(batch) + 3:
            valid = valid[..., 0, :, :]
            shape = tuple(valid.shape)
        if shape[-2:] != (H, W):
            raise InputError(f"valid must have shape (..., H, W) = (..., {H}, {W}), got shape {tuple(shape)}")
        if is_torch(valid):
            v = valid if valid.dtype == __import__("torch").bool else valid >= 0.5
            v = v.to(like.device)
        else:
            v = valid.astype(bool) if valid.dtype == bool else valid >= 0.5
        try:
            v = xp.broadcast_to(v, batch + (H, W))
        except (ValueError, RuntimeError):
            raise InputError(f"valid of shape {shape} does not broadcast to the images {batch + (H, W)}") from None
        return xp.reshape(v, (n, H, W))

    def _image_row(self, xp: Any, pred: Any, gt: Any, valid: Any, st: _Static) -> Any:
        """`(R, K + 2)` float64 for one image: weighted sums of the K metrics, Σ weights, pixel count."""
        p = self.protocol
        ok = xp.isfinite(gt[0]) & xp.isfinite(gt[1])
        if valid is not None:
            ok = ok & valid
        if p.ignore_zero_gt:
            nonzero = (gt[0] != 0) | (gt[1] != 0)
            small = (xp.abs(gt[0]) <= _UNKNOWN_FLOW) & (xp.abs(gt[1]) <= _UNKNOWN_FLOW)
            ok = ok & nonzero & small
        # numpy: skip the masking when every pixel is valid (torch always masks: no host synchronisation)
        if is_torch(gt) or not bool(ok.all()):
            gt = xp.where(ok, gt, 0.0)
            pred = xp.where(ok, pred, 0.0)
        else:
            ok = None
        # a valid pixel with a NaN or infinite prediction makes every metric of its regions NaN (never a
        # success); it is zeroed here so that the region sums of the other regions stay finite
        bad = _nonfinite(xp, pred)
        if bad is not None:
            pred = xp.where(bad, 0.0, pred)
        if p.sepe_kind == "mpf":
            s = mpf_rad(pred, gt) * (2.0 * math.pi / gt.shape[-1])
        else:
            s = sepe(pred, gt, endpoint=p.endpoint)
        row = _region_sums(xp, pred, gt, s, ok, p.epe_wrap, st)
        if bad is None:
            return row
        K, R = len(METRICS), row.shape[0]
        hit = xp.reshape(xp.any(st.masks & bad, axis=(-2, -1)), (R, 1))
        return xp.concat([xp.where(hit, xp.full_like(row[:, :K], math.nan), row[:, :K]), row[:, K:]], axis=1)

    def compute(self) -> FlowMetrics:
        """Summarise everything accumulated since the last
        [`reset`][spherekit.metrics.accumulator.FlowMetricAccumulator.reset] (does not reset)."""
        if self._size is None or not self._rows:
            raise RuntimeError("compute() called before any update()")
        rows = np.concatenate([to_numpy(r) for r in self._rows], axis=0)
        return self.summarise(rows, self._size)

    def per_image(self) -> list[FlowMetrics]:
        """The metrics of each accumulated image alone, in the order of the updates (computed once, by `update`).

        Each entry equals `flow_metrics(pred_i, gt_i, valid_i, protocol=...)` of that image: the rows
        the accumulator keeps are summarised one image at a time (no metric is recomputed).

        Returns:
            One [`FlowMetrics`][spherekit.metrics.accumulator.FlowMetrics] per image (`counts[...]["images"]`
            is 1, or 0 for a region without valid pixels).

        Raises:
            RuntimeError: before any `update()`.

        Examples:
            >>> import numpy as np
            >>> acc = FlowMetricAccumulator(unit="px_equator")
            >>> g = np.zeros((2, 2, 8, 16)); p = g.copy(); p[0, 1] = 0.5; p[1, 0] = 2.0
            >>> acc.update(p, g)
            >>> [round(m["all"]["epe"], 6) for m in acc.per_image()]
            [0.5, 2.0]
        """
        if self._size is None or not self._rows:
            raise RuntimeError("per_image() called before any update()")
        rows = np.concatenate([to_numpy(r) for r in self._rows], axis=0)
        return [self.summarise(rows[i:i + 1], self._size) for i in range(rows.shape[0])]

    def summarise(self, rows: Any, size: tuple[int, int]) -> FlowMetrics:
        """[`FlowMetrics`][spherekit.metrics.accumulator.FlowMetrics] from stacked per-image rows `(N, R, K + 2)` (see
        [`batch_rows`][spherekit.metrics.accumulator.FlowMetricAccumulator.batch_rows])."""
        p = self.protocol
        rows = to_numpy(rows).astype(np.float64)
        K = len(METRICS)
        if rows.ndim != 3 or rows.shape[1:] != (len(p.regions), K + 2):
            raise InputError(f"rows must have shape (N, {len(p.regions)}, {K + 2}), got {rows.shape}")
        scale = unit_scale(p.unit, int(size[1]))
        values: dict[str, dict[str, float]] = {}
        counts: dict[str, dict[str, int]] = {}
        for ri, region in enumerate(p.regions):
            num = rows[:, ri, :K]
            den = rows[:, ri, K]
            cnt = rows[:, ri, K + 1]
            has = den > 0
            d: dict[str, float] = {}
            for k, metric in enumerate(METRICS):
                if p.aggregation_of(metric) == "pixels":
                    tot = math.fsum(den.tolist())
                    v = math.fsum(num[:, k].tolist()) / tot if tot > 0 else math.nan
                else:
                    means = (num[has, k] / den[has]).tolist()
                    v = math.fsum(means) / len(means) if means else math.nan
                if metric == "sepe":
                    v *= scale
                elif metric != "epe" and v > 1.0:  # a fraction: Σ w·[hit] / Σ w can round one ulp above 1
                    v = 1.0
                d[metric] = v
            values[region] = d
            counts[region] = {"images": int(has.sum()), "pixels": round(math.fsum(cnt.tolist()))}
        return FlowMetrics(values=values, counts=counts, protocol=p, size=(int(size[0]), int(size[1])))


def _region_sums(xp: Any, pred: Any, gt: Any, s: Any, ok: Any, wrap: bool, st: _Static) -> Any:
    """`(R, K + 2)` rows of one image from its flows `(2, H, W)` and SEPE map `s`.

    `ok` is the `(H, W)` validity (the flows are zero where it is false, so
    every map is finite there), or `None` when every pixel is valid: then
    Σ weights and the counts are the cached ones. Per block of rows, the K
    float64 metric maps (and a row of ones) form a `(K [+ 1], n)` matrix
    whose product with the block's region weights `(R, n)` (times `ok`;
    and the masks, for the counts of area-weighted regions) gives every sum at once.
    """
    H, W = int(gt.shape[-2]), int(gt.shape[-1])
    K, R = len(METRICS), int(st.masks.shape[0])
    kw: dict[str, Any] = {"device": gt.device} if is_torch(gt) else {}
    n_maps = K + (ok is not None)
    n_w = R * (2 if ok is not None and st.rows is not None else 1)
    kind = "numpy" if not is_torch(gt) else "cpu" if gt.device.type == "cpu" else "device"
    step = max(1, _BLOCK_PIXELS[kind] // W)  # fixed per size and device: an image's sums never depend on its batch
    total: Any = None
    overflow: Any = None
    for r0 in range(0, H, step):
        r1 = min(H, r0 + step)
        h = r1 - r0
        gb = gt[:, r0:r1]
        e = epe(pred[:, r0:r1], gb, wrap=wrap)
        maps = xp.empty((n_maps, h, W), dtype=xp.float64, **kw)
        maps[0] = e
        maps[1] = s[r0:r1]
        maps[2] = e < 1.0
        maps[3] = e < 3.0
        maps[4] = e < 5.0
        maps[5] = outlier_mask(xp, e, gb)
        m = st.masks[:, r0:r1]
        if ok is not None:
            maps[K] = 1.0
            m = m & ok[r0:r1]
        w = xp.empty((n_w, h, W), dtype=xp.float64, **kw)
        w[:R] = m
        if st.rows is not None:
            w[:R] *= st.rows[r0:r1]
            if n_w > R:
                w[R:] = m
        flat_w = xp.reshape(w, (n_w, h * W)).T
        over = xp.isinf(maps[0])  # an EPE that overflowed (a huge finite flow): 0 · inf must not reach other regions
        if is_torch(gt) or bool(over.any()):
            maps[0] = xp.where(over, xp.zeros_like(maps[0]), maps[0])
            o = xp.reshape(xp.astype(over, xp.float64), (1, h * W)) @ flat_w[:, :R]
            overflow = o if overflow is None else overflow + o
        part = xp.reshape(maps, (n_maps, h * W)) @ flat_w
        total = part if total is None else total + part
    num = total[:K, :R].T
    if overflow is not None:  # the EPE sum of a region with an overflowed pixel is inf
        col = xp.reshape(xp.arange(K, **kw), (1, K)) == 0
        num = xp.where(col & xp.reshape(overflow[0] > 0, (R, 1)), xp.full_like(num, math.inf), num)
    if ok is None:
        den, cnt = st.den, st.cnt
    else:
        den, cnt = total[K, :R], total[K, n_w - R:]
    return xp.concat([num, xp.reshape(den, (R, 1)), xp.reshape(cnt, (R, 1))], axis=1)


def _nonfinite(xp: Any, flow: Any) -> Any:
    """`(H, W)` bool: pixels of `flow (2, H, W)` with a NaN or infinite component; numpy: `None` if none."""
    if not is_torch(flow):
        with np.errstate(over="ignore", invalid="ignore"):
            if np.isfinite(flow.sum()):  # one reduction for the usual case (an overflowing sum looks closer)
                return None
    bad = ~(xp.isfinite(flow[0]) & xp.isfinite(flow[1]))
    return bad if is_torch(flow) or bool(bad.any()) else None
