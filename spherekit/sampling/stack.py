"""Stacks of ERP maps sampled in torch: one plane per batch entry or per query, windows, seam and pole padding.

The flow networks' cost lookups and feature warps sample many ERP maps at once:
a cost-volume level is a stack of `N = B·h·w` one-channel maps (one per
first-frame pixel), each read in a window around its own end point; a feature
warp reads each of `B` maps at its own positions; a cross-view lookup reads
the window of another view, mapped through a rotation. `ERPStack` pads such a
stack once and samples it any number of times, differentiably (with respect
to the maps and the positions) and on any device.

Rules: those of every spherekit sampler (`SamplingGrid` with
`boundary="sphere"`, bilinear), so that results agree with
`spherekit.sample_erp` to float rounding:

* columns wrap with period `W`;
* row `-1 - r` beyond the north pole is row `r` shifted by `W // 2` columns,
  likewise row `2H - 1 - r` in the south (the padding of `pad_erp`);
* a position beyond a pole is first folded across it: `y → -1 - y` (north) or
  `2H - 1 - y` (south) with `x → x + W/2`, then the four neighbours are read;
* a position that is NaN, infinite or beyond `±2**24` px in either coordinate
  samples NaN in every channel (docs/conventions.md, "Non-finite values"), with a
  zero gradient.

For odd `W` the shift of the padded rows is `W // 2` columns, half a pixel short
of the fold's `W/2` (as in the numpy and numba kernels).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from .._array import array_namespace
from .._cache import LRUCache
from .._rules import MAX_POSITION
from ..errors import InputError, InputTypeError
from ..typing import Array, RotationLike

__all__ = ["ERPStack", "canonical_positions", "pad_erp", "sample_erp_stack"]

#: flat source indices (and row signs) of `pad_erp`, per size, padding and device
_PAD_MAPS: LRUCache[tuple[Any, Any]] = LRUCache(64)


def _torch() -> Any:
    import torch

    return torch


def _check_maps(maps: Any, name: str = "maps", ndim: int | None = None) -> None:
    torch = _torch()
    if not isinstance(maps, torch.Tensor):
        raise InputTypeError(f"{name} must be a torch.Tensor, got {type(maps).__name__}")
    if ndim is not None and maps.dim() != ndim:
        raise InputError(f"{name} must have shape (N, C, H, W), got shape {tuple(maps.shape)}")
    if maps.dim() < 2 or maps.shape[-1] < 1 or maps.shape[-2] < 1:
        raise InputError(f"{name} must have shape (..., H, W) with H, W >= 1, got shape {tuple(maps.shape)}")


def _pads(pad: Any) -> tuple[int, int, int, int]:
    if isinstance(pad, (int, np.integer)) and not isinstance(pad, bool):
        pads: tuple[Any, ...] = (pad,) * 4
    elif isinstance(pad, (tuple, list)) and len(pad) == 4:
        pads = tuple(pad)
    else:
        raise InputTypeError(f"pad must be an int or a tuple (left, right, top, bottom), got {pad!r}")
    for p in pads:
        if isinstance(p, bool) or not isinstance(p, (int, np.integer)) or p < 0:
            raise InputError(f"pad must hold non-negative ints, got {pad!r}")
    return int(pads[0]), int(pads[1]), int(pads[2]), int(pads[3])


def _pad_map(H: int, W: int, pads: tuple[int, int, int, int], device: Any) -> tuple[Any, Any]:
    """Flat index into `H·W` of every padded pixel and the `±1` sign of every padded row."""
    torch = _torch()
    left, right, top, bottom = pads
    rows = torch.arange(-top, H + bottom, device=device)
    t = torch.remainder(rows, 2 * H)
    reflected = t >= H  # an odd number of pole crossings
    row = torch.where(reflected, 2 * H - 1 - t, t)
    cols = torch.arange(-left, W + right, device=device)
    col = torch.remainder(cols[None, :] + reflected[:, None].long() * (W // 2), W)
    sign = 1.0 - 2.0 * reflected.double()
    return (row[:, None] * W + col).reshape(-1), sign


def pad_erp(maps: Array, pad: int | tuple[int, int, int, int], *, vector: bool = False) -> Any:
    """Pad ERP maps across the seam and the poles.

    Args:
        maps: `(..., H, W)` torch tensor, any dtype and device.
        pad: pixels added on every side, or `(left, right, top, bottom)` like `torch.nn.functional.pad`.
            Any size: rows further than `H` beyond a pole fold again (period `2H`).
        vector: the maps are a tangent vector field in pixel units (a flow `(du, dv)`):
            across a pole both the east and the north directions reverse, so the
            rows reached across a pole are negated.

    Returns:
        `(..., H + top + bottom, W + left + right)`: column `c` is column `c mod W`; row
        `-1 - r` is row `r` shifted by `W // 2` columns (and `2H - 1 - r` likewise).
        Differentiable (a gather).

    Examples:
        >>> import torch
        >>> row = torch.arange(4.0).view(1, 4)          # H = 1, W = 4
        >>> pad_erp(row, 1)
        tensor([[1., 2., 3., 0., 1., 2.],
                [3., 0., 1., 2., 3., 0.],
                [1., 2., 3., 0., 1., 2.]])
    """
    _check_maps(maps)
    pads = _pads(pad)
    H, W = maps.shape[-2:]
    left, right, top, bottom = pads
    if left <= W and right <= W and top <= H and bottom <= H and maps.dim() >= 3:
        return _pad_by_slices(maps, pads, vector)
    key = (H, W, pads, str(maps.device))
    index, sign = _PAD_MAPS.get(key, lambda: _pad_map(H, W, pads, maps.device))
    Hp, Wp = H + pads[2] + pads[3], W + pads[0] + pads[1]
    flat = maps.reshape(*maps.shape[:-2], H * W)
    out = flat.index_select(-1, index).view(*maps.shape[:-2], Hp, Wp)
    if vector:
        out = out * sign.to(out.dtype).view(Hp, 1)
    return out


def _pad_by_slices(maps: Any, pads: tuple[int, int, int, int], vector: bool) -> Any:
    """`pad_erp` for pads within one period: one copy of the maps and slices of it, no gather (~10x faster)."""
    torch = _torch()
    left, right, top, bottom = pads
    H, W = maps.shape[-2:]
    out = maps.new_empty(*maps.shape[:-2], H + top + bottom, W + left + right)
    out[..., top:top + H, left:left + W] = maps
    half = W // 2
    # rows across a pole: mirrored (row -1 - r is row r, row H + r is row H - 1 - r), half a turn away
    for start, rows in ((0, torch.arange(top - 1, -1, -1, device=maps.device)),
                        (top + H, torch.arange(H - 1, H - 1 - bottom, -1, device=maps.device))):
        if rows.numel():
            mirrored = maps.index_select(-2, rows)
            mirrored = torch.cat([mirrored[..., half:], mirrored[..., :half]], dim=-1)
            out[..., start:start + rows.numel(), left:left + W] = -mirrored if vector else mirrored
    if left:  # columns across the seam (rows across the poles included)
        out[..., :, :left] = out[..., :, W:W + left]
    if right:
        out[..., :, left + W:] = out[..., :, left:left + right]
    return out


def canonical_positions(x: Array, y: Array, H: int, W: int) -> tuple[Any, Any]:
    """Fold positions beyond a pole across it and wrap the columns: `x ∈ [0, W]`, `y ∈ [-0.5, H - 0.5]`.

    The same point of the sphere (the same ray): a row beyond the north pole becomes
    `-1 - y` with the column moved by `W/2`, likewise in the south; rows any distance
    away fold with period `2H`. NaN stays NaN. (`x` can round to `W` itself for tiny
    negative inputs.)

    Returns:
        `(x, y)`: the canonical positions, same shapes and array type as the inputs.

    Examples:
        >>> import torch
        >>> canonical_positions(torch.tensor([9.0, 1.0]), torch.tensor([0.0, -1.5]), 4, 8)
        (tensor([1., 5.]), tensor([0.0000, 0.5000]))
    """
    xp = array_namespace(x)
    t = xp.remainder(y + 0.5, 2.0 * H)
    flip = t > H
    y = xp.where(flip, 2.0 * H - t, t) - 0.5
    x = xp.remainder(xp.where(flip, x + W / 2.0, x), float(W))
    return x, y


class ERPStack:
    """A stack of ERP maps `(N, C, H, W)`, padded once across the seam and the poles, for repeated bilinear sampling.

    Args:
        maps: `(N, C, H, W)` floating torch tensor (any device; gradients flow back to it).
        pad: rows and columns of padding (`pad_erp`), at least 1.

    Sampling (see the module docstring for the rules):

    * `sample(x, y)`: the points of plane `n` are `x[n], y[n]`;
    * `sample(x, y, plane=p)`: each point reads its own plane `p` (any shapes that broadcast);
    * `sample_windows(cx, cy, radius, R=None)`: a square window of integer offsets around one
      centre per plane, optionally read through a rotation (the cross-view cost lookup).

    The padded copy is `(H + 2 pad)(W + 2 pad) / (H W)` times the maps' memory.

    Examples:
        >>> import torch
        >>> stack = ERPStack(torch.arange(8.0).view(1, 1, 1, 8))     # one row, W = 8
        >>> stack.sample(torch.tensor([[7.5, -0.5]]), torch.tensor([[0.0, 0.0]]))
        tensor([[[3.5000, 3.5000]]])
    """

    def __init__(self, maps: Array, *, pad: int = 1) -> None:
        _check_maps(maps, ndim=4)
        if not maps.is_floating_point():
            raise InputTypeError(f"maps must be a floating tensor, got dtype {maps.dtype}")
        if maps.shape[0] < 1:
            raise InputError(f"maps must hold at least one plane, shape (N, C, H, W) with N >= 1, got shape "
                             f"{tuple(maps.shape)}")
        if isinstance(pad, bool) or not isinstance(pad, (int, np.integer)) or pad < 1:
            raise InputError(f"pad must be an int >= 1, got {pad!r}")
        self.num_planes, self.channels, H, W = (int(s) for s in maps.shape)
        self.size = (H, W)
        self.pad = int(pad)
        self.padded = pad_erp(maps, self.pad)
        self._flat: Any = None

    def __repr__(self) -> str:
        return (f"ERPStack(planes={self.num_planes}, channels={self.channels}, size={self.size}, pad={self.pad}, "
                f"dtype={self.padded.dtype}, device={self.padded.device})")

    @property
    def dtype(self) -> Any:
        """The maps' dtype."""
        return self.padded.dtype

    @property
    def device(self) -> Any:
        """The maps' device."""
        return self.padded.device

    # ------------------------------------------------------------------ checks
    def _positions(self, x: Any, y: Any) -> tuple[Any, Any]:
        torch = _torch()
        for name, v in (("x", x), ("y", y)):
            if not isinstance(v, torch.Tensor):
                raise InputTypeError(f"{name} must be a torch.Tensor, got {type(v).__name__}")
            if v.dtype.is_complex or v.dtype == torch.bool:
                raise InputTypeError(f"{name} must be a real tensor, got dtype {v.dtype}")
        if x.shape != y.shape:
            raise InputError(f"x and y must have the same shape, got {tuple(x.shape)} and {tuple(y.shape)}")
        dt = self.dtype
        return x.to(device=self.device, dtype=dt), y.to(device=self.device, dtype=dt)

    @staticmethod
    def _valid(x: Any, y: Any) -> tuple[Any, Any, Any]:
        """`(x, y, bad)`: positions NaN, infinite or beyond `±MAX_POSITION` in either coordinate (`bad`) moved to 0.

        They are sampled there and set to NaN afterwards (`_nan_where`): no host synchronisation, a
        zero gradient, and NaN on every device (`grid_sample` does not promise NaN at NaN positions).
        """
        torch = _torch()
        bad = ~((x.abs() <= MAX_POSITION) & (y.abs() <= MAX_POSITION))
        zero = torch.zeros((), dtype=x.dtype, device=x.device)
        return torch.where(bad, zero, x), torch.where(bad, zero, y), bad

    @staticmethod
    def _nan_where(out: Any, bad: Any) -> Any:
        """`out` with NaN where `bad` (broadcast against it).

        On the CPU, where looking costs no synchronisation, an `out` with nothing to mark is returned as is
        (saves a pass over it: ~1/3 of a feature warp's time); on accelerators the mask is always applied.
        """
        torch = _torch()
        if bad.device.type == "cpu" and not bool(bad.any()):
            return out
        return torch.where(bad, torch.full((), float("nan"), dtype=out.dtype, device=out.device), out)

    def _grid_coefficients(self) -> tuple[float, float, float, float]:
        """`(sx, bx, sy, by)`: `grid_sample`'s normalised coordinates are `x * sx + bx`, `y * sy + by`."""
        H, W = self.size
        p = self.pad
        # align_corners=True: -1 and +1 are the centres of the first and last padded pixels
        sx, sy = 2.0 / (W + 2 * p - 1), 2.0 / (H + 2 * p - 1)
        return sx, p * sx - 1.0, sy, p * sy - 1.0

    def _grid_sample(self, x: Any, y: Any) -> Any:
        """`grid_sample` of the padded planes at positions `(N, ...)` already inside `[-1, W] x [-1, H]`."""
        sx, bx, sy, by = self._grid_coefficients()
        return self._sample_normalised(x * sx + bx, y * sy + by)

    def _sample_normalised(self, gx: Any, gy: Any) -> Any:
        """`grid_sample` at normalised coordinates `(N, ...)` (broadcast against each other)."""
        import torch.nn.functional as F

        torch = _torch()
        gx, gy = torch.broadcast_tensors(gx, gy)
        N = gx.shape[0]
        grid = torch.stack([gx, gy], dim=-1).reshape(N, 1, -1, 2)
        out = F.grid_sample(self.padded, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
        return out.reshape(N, self.channels, *gx.shape[1:])

    # ------------------------------------------------------------------ sampling
    def sample(self, x: Array, y: Array, *, plane: Any = None) -> Any:
        """Bilinear samples at continuous pixel positions (pixel centres at integers).

        Args:
            x: source columns, any real values. Without `plane`: shape `(N, *S)` (or `(1, *S)`,
                shared by every plane), the points of plane `n` in `x[n]`. With `plane`: any shape.
            y: source rows, same shape as `x`; rows beyond a pole continue across it.
            plane: optional integer tensor broadcastable with `x`: the plane (`0 .. N-1`) each point reads.

        Returns:
            `(N, C, *S)` without `plane`; `(C, *broadcast(x, plane))` with it. Differentiable with
            respect to the maps and the positions.
        """
        x, y = self._positions(x, y)
        H, W = self.size
        if plane is None:
            if x.dim() == 0 or x.shape[0] not in (1, self.num_planes):
                raise InputError(f"x must have leading dimension N={self.num_planes} (or 1) without `plane`, "
                                 f"got shape {tuple(x.shape)}")
            if x.shape[0] != self.num_planes:
                x = x.expand(self.num_planes, *x.shape[1:])
                y = y.expand(self.num_planes, *y.shape[1:])
            x, y, bad = self._valid(x, y)
            return self._nan_where(self._grid_sample(*canonical_positions(x, y, H, W)), bad.unsqueeze(1))
        x, y, bad = self._valid(x, y)
        out = self._gather(*canonical_positions(x, y, H, W), plane)      # (C, *broadcast(x, plane))
        return self._nan_where(out, bad)

    def _gather(self, x: Any, y: Any, plane: Any) -> Any:
        torch = _torch()
        if not isinstance(plane, torch.Tensor) or plane.is_floating_point() or plane.dtype.is_complex \
                or plane.dtype == torch.bool:
            raise InputTypeError(f"plane must be an integer torch.Tensor, got "
                            f"{getattr(plane, 'dtype', type(plane).__name__)}")
        plane = plane.to(self.device)
        if plane.numel() and (int(plane.min()) < 0 or int(plane.max()) >= self.num_planes):
            raise InputError(f"plane must lie in [0, {self.num_planes - 1}], got values in "
                             f"[{int(plane.min())}, {int(plane.max())}]")
        try:
            shape = torch.broadcast_shapes(x.shape, plane.shape)
        except RuntimeError:
            raise InputError(f"plane shape {tuple(plane.shape)} does not broadcast with x shape "
                             f"{tuple(x.shape)}") from None
        x, y, plane = x.expand(shape), y.expand(shape), plane.expand(shape)
        H, W = self.size
        p = self.pad
        Hp, Wp = H + 2 * p, W + 2 * p
        if self._flat is None:
            self._flat = self.padded.transpose(0, 1).reshape(self.channels, -1)
        x0 = torch.floor(x)
        y0 = torch.floor(y)
        # NaN positions read pixel 0 with NaN weights (NaN out); x == W reads columns W-1, W with weights 0, 1
        x0 = torch.nan_to_num(x0, nan=0.0).clamp_(-1.0, W - 1.0)
        y0 = torch.nan_to_num(y0, nan=0.0).clamp_(-1.0, H - 1.0)
        fx, fy = x - x0, y - y0
        base = (plane.long() * Hp + (y0.long() + p)) * Wp + (x0.long() + p)
        idx = torch.stack([base, base + 1, base + Wp, base + Wp + 1], dim=-1)
        v = self._flat.index_select(1, idx.reshape(-1)).view(self.channels, *shape, 4)
        top = v[..., 0] + fx * (v[..., 1] - v[..., 0])
        bottom = v[..., 2] + fx * (v[..., 3] - v[..., 2])
        return top + fy * (bottom - top)

    def sample_windows(self, cx: Any, cy: Any, radius: int, *, R: RotationLike = None) -> Any:
        """Bilinear samples of a `(2r+1) x (2r+1)` window of integer offsets around one centre per plane.

        Args:
            cx: `(N,)` centre columns, one per plane (continuous pixel coordinates), or `(N, P)`:
                `P` centres per plane (`cx[n]`), each with its own window.
            cy: centre rows, the shape of `cx`.
            radius: `r`; offsets `-r .. r` in both directions.
            R: optional `(3, 3)` rotation: the centres and the window are positions in another
                ERP grid of the same size, and the point with ray `d` there is read here at the
                ray `R · d` (every window point mapped exactly, not only the centre).

        Returns:
            `(N, C, 2r+1, 2r+1)` (`(N, C, P, 2r+1, 2r+1)` for `P` centres per plane): entry `[n, :, i, j]`
            is the sample at offset `(dx, dy) = (i - r, j - r)` (x offset first, the RAFT layout); NaN at
            window points that are NaN, infinite or beyond `±2**24` px. Differentiable with respect to the maps.
        """
        torch = _torch()
        if isinstance(radius, bool) or not isinstance(radius, (int, np.integer)) or radius < 0:
            raise InputError(f"radius must be an int >= 0, got {radius!r}")
        cx, cy = self._positions(cx, cy)
        if cx.dim() not in (1, 2) or cx.shape[0] != self.num_planes:
            raise InputError(f"cx must have shape ({self.num_planes},), one centre per plane, or "
                             f"({self.num_planes}, P), P centres per plane, got {tuple(cx.shape)}")
        d = torch.arange(-radius, radius + 1, device=self.device, dtype=self.dtype)
        # the window points (cx + dx, cy + dy) that sample NaN: separable, (N, K) per coordinate
        bad_x = ~((cx[..., None] + d).abs() <= MAX_POSITION)
        bad_y = ~((cy[..., None] + d).abs() <= MAX_POSITION)
        zero = torch.zeros((), dtype=cx.dtype, device=cx.device)
        cx = torch.where(torch.isfinite(cx), cx, zero)                  # finite far centres: sampled, then NaN
        cy = torch.where(torch.isfinite(cy), cy, zero)
        window = self._window(cx, cy, d) if R is None else self._rotated_window(cx, cy, d, R)
        out = self._sample_normalised(*window)
        if self.device.type == "cpu" and not bool(bad_x.any() | bad_y.any()):
            return out
        return self._nan_where(out, (bad_x[..., :, None] | bad_y[..., None, :]).unsqueeze(1))  # (N, 1, [P,] K, K)

    def _window(self, cx: Any, cy: Any, d: Any) -> tuple[Any, Any]:
        """Normalised grid coordinates of the windows, `(N, [P,] K, K)` and `(N, [P,] 1, K)`.

        Canonicalised separably: whether a point is folded across a pole depends on its row
        only, so the rows `cy + dy` are folded once per centre, and each column `cx + dx` is
        wrapped twice (as is, and moved by `W/2` for the folded rows): one selection per point.
        The same positions as `canonical_positions` of every point, exactly.
        """
        torch = _torch()
        H, W = self.size
        sx, bx, sy, by = self._grid_coefficients()
        t = torch.remainder(cy[..., None] + d + 0.5, 2.0 * H)  # (N, [P,] K) over dy
        flip = t > H
        gy = (torch.where(flip, 2.0 * H - t, t) - 0.5) * sy + by
        xs = cx[..., None] + d  # (N, [P,] K) over dx
        gx_plain = torch.remainder(xs, float(W)) * sx + bx
        gx_moved = torch.remainder(xs + W / 2.0, float(W)) * sx + bx
        gx = torch.where(flip[..., None, :], gx_moved[..., :, None], gx_plain[..., :, None])
        return gx, gy[..., None, :]

    def _rotated_window(self, cx: Any, cy: Any, d: Any, R: Any) -> tuple[Any, Any]:
        """Normalised grid coordinates here of the rays `R · ray(c + (dx, dy))`, `(N, [P,] K, K)` each.

        Separable: with `θ = θ_c + dx·2π/W` and `φ = φ_c - dy·π/H`, component `k` of `R · ray`
        is `(R_k0 cos θ + R_k1 sin θ) · cos φ + R_k2 · sin φ`: one fused multiply-add per point and
        component, then the two `atan2` back to pixels (`lonlat_to_pixel`, canonical by
        construction, folded with the grid normalisation into one multiply-add).
        """
        from ..coords import pixel_to_lonlat

        torch = _torch()
        H, W = self.size
        k = _window_constants(R, self, d)
        lon, lat = pixel_to_lonlat(cx, cy, H, W)
        ct, st = torch.cos(lon)[..., None], torch.sin(lon)[..., None]
        cp, sp = torch.cos(lat)[..., None], torch.sin(lat)[..., None]
        cos_t, sin_t = ct * k.cdx - st * k.sdx, st * k.cdx + ct * k.sdx   # (N, K) over dx
        cos_p, sin_p = cp * k.cdy + sp * k.sdy, sp * k.cdy - cp * k.sdy   # (N, K) over dy
        r = k.rows
        # component j at (dx, dy): (R_j0 cos θ + R_j1 sin θ)[dx] * cos φ[dy] + R_j2 sin φ[dy], one fused pass each
        e0, e1, e2 = (torch.addcmul((r[j][2] * sin_p)[..., None, :],
                                    (r[j][0] * cos_t + r[j][1] * sin_t)[..., :, None],
                                    cos_p[..., None, :]) for j in range(3))
        lon2 = torch.atan2(e1, e0)
        lat2 = torch.atan2(e2, torch.hypot(e0, e1))
        return lon2 * k.ax + k.bx, lat2 * k.ay + k.by


class _WindowConstants(NamedTuple):
    """What a rotated window needs besides its centres: the rotation's rows, the offsets' cosines and sines
    (`(K,)`), and the affine maps from longitude / latitude to normalised grid coordinates."""

    rows: list[list[float]]
    cdx: Any
    sdx: Any
    cdy: Any
    sdy: Any
    ax: float
    bx: float
    ay: float
    by: float


#: the constants of rotated windows per rotation, stack size, padding, radius, dtype and device
_WINDOWS: LRUCache[_WindowConstants] = LRUCache(64)


def _window_constants(R: Any, stack: ERPStack, d: Any) -> _WindowConstants:
    torch = _torch()
    if isinstance(R, torch.Tensor):
        R = R.detach().cpu().double().numpy()
    Rn = np.ascontiguousarray(np.asarray(R, dtype=np.float64) if not isinstance(R, np.ndarray) else R,
                              dtype=np.float64)
    key = (Rn.tobytes(), Rn.shape, stack.size, stack.pad, int(d.shape[0]), str(stack.dtype), str(stack.device))
    return _WINDOWS.get(key, lambda: _build_window_constants(Rn, stack, d))


def _build_window_constants(R: np.ndarray, stack: ERPStack, d: Any) -> _WindowConstants:
    from ..coords import lonlat_to_pixel
    from ..rotations import check_rotation

    torch = _torch()
    rows = np.asarray(check_rotation(R, batch=False), dtype=np.float64).tolist()
    H, W = stack.size
    step_lon, step_lat = 2.0 * math.pi / W, math.pi / H  # per pixel (rows grow southwards)
    sx, bx, sy, by = stack._grid_coefficients()
    # lonlat_to_pixel is affine: x = a_x lon + b_x, y = a_y lat + b_y
    x0, y0 = lonlat_to_pixel(np.zeros(2), np.array([0.0, 1.0]), H, W)
    x1, _ = lonlat_to_pixel(np.ones(1), np.zeros(1), H, W)
    return _WindowConstants(rows, torch.cos(d * step_lon), torch.sin(d * step_lon), torch.cos(d * step_lat),
                            torch.sin(d * step_lat), float(x1[0] - x0[0]) * sx, float(x0[0]) * sx + bx,
                            float(y0[1] - y0[0]) * sy, float(y0[0]) * sy + by)


def sample_erp_stack(maps: Array, x: Array, y: Array, *, plane: Any = None) -> Any:
    """Sample a stack of ERP maps `(N, C, H, W)` bilinearly, seamlessly, once (see `ERPStack.sample`).

    Returns:
        The samples, as `ERPStack.sample` returns them: `(N, C, *S)` without `plane`, `(C, *broadcast(x, plane))` with it.

    Examples:
        >>> import torch
        >>> maps = torch.arange(3.0).view(3, 1, 1, 1).expand(3, 1, 2, 4)   # plane n holds n
        >>> sample_erp_stack(maps, torch.zeros(1, 3), torch.zeros(1, 3), plane=torch.tensor([[2, 0, 1]]))
        tensor([[[2., 0., 1.]]])
    """
    return ERPStack(maps).sample(x, y, plane=plane)
