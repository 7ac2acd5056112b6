"""The compiled sampling kernels (numba, optional): one pass, row-parallel, multi-threaded.

Same rules as `spherekit.sampling._numpy` (see `_rules`). The grid hands a kernel a
precomputed fast-path plan (`plan`): for each output pixel the flat unsigned index of its
top-left neighbour and the interpolation weights, and the list of pixels whose neighbourhood
touches the seam, a pole or the image border; those few take the general path from the float
positions after the fast pass. The fast pass runs one output row per task and one plane at a
time, with no per-pixel branches and no signed indices.

One kernel per interpolation (`nearest`, `bilinear`, `bilinear_fixed`, `bicubic`), each
compiled once per combination of element types, whatever the layout (channels first or last,
strided, read-only): the arrays are typed as numba's any-layout arrays (see
`spherekit._parallel.twin_kernels_any_layout`). 8- and 16-bit images are sampled bilinearly in
fixed point (`FIXED_BITS`-bit weights, `fixed_weights`, int64 sums), other images with float
weights of the positions' dtype; integer outputs are rounded half up and clipped.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .._parallel import twin_kernels_any_layout
from .._rules import CUBIC_A

#: bits of the fixed-point bilinear weights for integer images: a weight `w ∈ [0, 1]` is stored as
#: `round(w · 2**FIXED_BITS)` (uint16). Against exact float weights a sample differs by at most
#: `range · 2**-FIXED_BITS` before rounding (range: the largest difference between the four
#: neighbours): under 0.008 of a grey level for uint8, 2 levels of 65535 for uint16, so the rounded
#: results differ by at most 1 and 3 levels (docs/performance.md); OpenCV's 5 bits give up to 8
#: grey levels for uint8.
FIXED_BITS = 15
_SCALE = 1 << FIXED_BITS
_HALF = 1 << (2 * FIXED_BITS - 1)


@njit(inline="always", cache=True)
def _fetch(src, c, r, q, H, W, boundary):
    if boundary == 0:
        if r < 0:
            r = -1 - r
            q += W // 2
        elif r >= H:
            r = 2 * H - 1 - r
            q += W // 2
        r = min(max(r, 0), H - 1)  # only matters for H == 1 with bicubic
        q = q % W
    else:
        r = min(max(r, 0), H - 1)
        q = min(max(q, 0), W - 1)
    return src[c, r * W + q]


@njit(inline="always", cache=True)
def _cubic(t, a):
    t = abs(t)
    if t <= 1.0:
        return ((a + 2.0) * t - (a + 3.0)) * t * t + 1.0
    if t < 2.0:
        return ((a * t - 5.0 * a) * t + 8.0 * a) * t - 4.0 * a
    return 0.0


@njit(inline="always", cache=True)
def _outside(x, y, boundary, H, W):
    """NaN for NaN positions (the grid's mark for non-finite ones), 0 beyond a planar image's border, else -1."""
    if not (x == x and y == y):
        return math.nan
    if boundary == 1 and not (-0.5 <= x <= W - 0.5 and -0.5 <= y <= H - 0.5):
        return 0.0
    return -1.0


@njit(inline="always", cache=True)
def _general_nearest(src, c, x, y, boundary, H, W):
    """Value of plane `c` at `(x, y)` with full boundary handling (the slow path), nearest neighbour."""
    e = _outside(x, y, boundary, H, W)
    if e != -1.0:
        return e
    return 1.0 * _fetch(src, c, int(math.floor(y + 0.5)), int(math.floor(x + 0.5)), H, W, boundary)


@njit(inline="always", cache=True)
def _general_bilinear(src, c, x, y, boundary, H, W):
    """`_general_nearest` for bilinear interpolation."""
    e = _outside(x, y, boundary, H, W)
    if e != -1.0:
        return e
    fx0 = math.floor(x)
    fy0 = math.floor(y)
    tx = x - fx0
    ty = y - fy0
    x0 = int(fx0)
    y0 = int(fy0)
    # 1.0 * keeps unsigned integer images from wrapping around in the differences
    v00 = 1.0 * _fetch(src, c, y0, x0, H, W, boundary)
    v01 = 1.0 * _fetch(src, c, y0, x0 + 1, H, W, boundary)
    v10 = 1.0 * _fetch(src, c, y0 + 1, x0, H, W, boundary)
    v11 = 1.0 * _fetch(src, c, y0 + 1, x0 + 1, H, W, boundary)
    top = v00 + tx * (v01 - v00)
    bot = v10 + tx * (v11 - v10)
    return top + ty * (bot - top)


@njit(inline="always", cache=True)
def _general_bicubic(src, c, x, y, boundary, H, W, a):
    """`_general_nearest` for bicubic interpolation (Keys, `a = CUBIC_A`)."""
    e = _outside(x, y, boundary, H, W)
    if e != -1.0:
        return e
    fx0 = math.floor(x)
    fy0 = math.floor(y)
    tx = x - fx0
    ty = y - fy0
    x0 = int(fx0)
    y0 = int(fy0)
    acc = 0.0
    for k in range(4):
        wy = _cubic(ty + 1.0 - k, a)
        row = 0.0
        for m in range(4):
            row += _cubic(tx + 1.0 - m, a) * _fetch(src, c, y0 - 1 + k, x0 - 1 + m, H, W, boundary)
        acc += wy * row
    return acc


@njit(inline="always", cache=True)
def _store(out, c, p, v, is_int, lo, hi):
    if is_int:
        v = math.floor(v + 0.5)
        v = min(max(v, lo), hi)
    out[c, p] = v


@njit(inline="always", cache=True)
def _round_int(v, lo, hi):
    return min(max(math.floor(v + 0.5), lo), hi)


# The fast passes: one output row per task and one plane at a time, no branches that depend on the
# pixel; seam/pole pixels read a safe in-image neighbourhood there and are overwritten by the slow
# pass. Every index is unsigned (`base` is uint32/uint64, the offsets uint64): numba then emits no
# negative-index wraparound per read, which measured 1.5-1.6x faster per thread. The gathers stay
# scalar (LLVM does not vectorise them; see docs/performance.md); the arithmetic is a multiply-add chain.

def _nearest_body(src, base, xs, ys, slow, out, boundary, H, W, is_int, lo, hi, fast):
    N = src.shape[0]
    Ho, Wo = base.shape
    if fast:
        for i in prange(Ho):
            bi = base[i]
            p0 = i * Wo
            for c in range(N):
                s = src[c]
                o = out[c, p0:p0 + Wo]
                for jj in range(Wo):
                    j = np.uint64(jj)
                    o[j] = s[np.uint64(bi[j])]
    for k in prange(slow.shape[0]):
        p = slow[k]
        i = p // Wo
        j = p - i * Wo
        for c in range(N):
            _store(out, c, p, _general_nearest(src, c, xs[i, j], ys[i, j], boundary, H, W), is_int, lo, hi)


def _bilinear_body(src, base, fx, fy, xs, ys, slow, out, boundary, H, W, is_int, lo, hi, one, fast):
    """Float weights `fx, fy` (the positions' dtype, `one` is 1 in it): float and 32/64-bit integer images."""
    N = src.shape[0]
    Ho, Wo = base.shape
    if fast:
        u1 = np.uint64(1)
        uW = np.uint64(W)
        uW1 = np.uint64(W + 1)
        for i in prange(Ho):
            bi = base[i]
            xi = fx[i]
            yi = fy[i]
            p0 = i * Wo
            for c in range(N):
                s = src[c]
                o = out[c, p0:p0 + Wo]
                for jj in range(Wo):
                    j = np.uint64(jj)
                    b = np.uint64(bi[j])
                    wx = xi[j]
                    wy = yi[j]
                    # `one` (the weights' float type) keeps integer images out of int64 arithmetic
                    v00 = one * s[b]
                    v01 = one * s[b + u1]
                    v10 = one * s[b + uW]
                    v11 = one * s[b + uW1]
                    top = v00 + wx * (v01 - v00)
                    bot = v10 + wx * (v11 - v10)
                    v = top + wy * (bot - top)
                    if is_int:
                        o[j] = _round_int(v, lo, hi)
                    else:
                        o[j] = v
    for k in prange(slow.shape[0]):
        p = slow[k]
        i = p // Wo
        j = p - i * Wo
        for c in range(N):
            _store(out, c, p, _general_bilinear(src, c, xs[i, j], ys[i, j], boundary, H, W), is_int, lo, hi)


def _bilinear_fixed_body(src, base, fx, fy, xs, ys, slow, out, boundary, H, W, lo, hi, fast):
    """8- and 16-bit integer images: fixed-point weights `fx, fy` (uint16, `FIXED_BITS`), int64 sums.

    A bilinear sample stays within its neighbours' range, so the fast pass needs no clipping;
    the arithmetic shift rounds half up (`floor(v + 1/2)`), as the float kernels do.
    """
    N = src.shape[0]
    Ho, Wo = base.shape
    if fast:
        u1 = np.uint64(1)
        uW = np.uint64(W)
        uW1 = np.uint64(W + 1)
        scale = np.int64(_SCALE)
        half = np.int64(_HALF)
        shift = np.int64(2 * FIXED_BITS)
        for i in prange(Ho):
            bi = base[i]
            xi = fx[i]
            yi = fy[i]
            p0 = i * Wo
            for c in range(N):
                s = src[c]
                o = out[c, p0:p0 + Wo]
                for jj in range(Wo):
                    j = np.uint64(jj)
                    b = np.uint64(bi[j])
                    wx = np.int64(xi[j])
                    wy = np.int64(yi[j])
                    v00 = np.int64(s[b])
                    v01 = np.int64(s[b + u1])
                    v10 = np.int64(s[b + uW])
                    v11 = np.int64(s[b + uW1])
                    top = v00 * scale + wx * (v01 - v00)
                    bot = v10 * scale + wx * (v11 - v10)
                    o[j] = (top * scale + wy * (bot - top) + half) >> shift
    for k in prange(slow.shape[0]):
        p = slow[k]
        i = p // Wo
        j = p - i * Wo
        for c in range(N):
            _store(out, c, p, _general_bilinear(src, c, xs[i, j], ys[i, j], boundary, H, W), True, lo, hi)


def _bicubic_body(src, base, fx, fy, xs, ys, slow, out, boundary, H, W, is_int, lo, hi, a, fast):
    N = src.shape[0]
    Ho, Wo = base.shape
    if fast:
        u1 = np.uint64(1)
        u2 = np.uint64(2)
        u3 = np.uint64(3)
        uW = np.uint64(W)
        uW1 = np.uint64(W + 1)
        for i in prange(Ho):
            bi = base[i]
            xi = fx[i]
            yi = fy[i]
            p0 = i * Wo
            for c in range(N):
                s = src[c]
                o = out[c, p0:p0 + Wo]
                for jj in range(Wo):
                    j = np.uint64(jj)
                    wx = xi[j]
                    wy = yi[j]
                    cx0 = _cubic(wx + 1.0, a)
                    cx1 = _cubic(wx, a)
                    cx2 = _cubic(1.0 - wx, a)
                    cx3 = _cubic(2.0 - wx, a)
                    r0 = np.uint64(bi[j]) - uW1  # the fast path's bases are at least one row and column in
                    v0 = cx0 * s[r0] + cx1 * s[r0 + u1] + cx2 * s[r0 + u2] + cx3 * s[r0 + u3]
                    r0 += uW
                    v1 = cx0 * s[r0] + cx1 * s[r0 + u1] + cx2 * s[r0 + u2] + cx3 * s[r0 + u3]
                    r0 += uW
                    v2 = cx0 * s[r0] + cx1 * s[r0 + u1] + cx2 * s[r0 + u2] + cx3 * s[r0 + u3]
                    r0 += uW
                    v3 = cx0 * s[r0] + cx1 * s[r0 + u1] + cx2 * s[r0 + u2] + cx3 * s[r0 + u3]
                    v = (_cubic(wy + 1.0, a) * v0 + _cubic(wy, a) * v1 + _cubic(1.0 - wy, a) * v2
                         + _cubic(2.0 - wy, a) * v3)
                    if is_int:
                        o[j] = _round_int(v, lo, hi)
                    else:
                        o[j] = v
    for k in prange(slow.shape[0]):
        p = slow[k]
        i = p // Wo
        j = p - i * Wo
        for c in range(N):
            _store(out, c, p, _general_bicubic(src, c, xs[i, j], ys[i, j], boundary, H, W, a), is_int, lo, hi)


# parallel, and a serial twin for processes forked after the thread pool started (see spherekit._parallel);
# every array argument before `out` is read only
_READ = (0, 1, 2, 3, 4, 5, 6)
_NEAREST = twin_kernels_any_layout(_nearest_body, globals(), _READ[:5], boundscheck=False)
_BILINEAR = twin_kernels_any_layout(_bilinear_body, globals(), _READ, boundscheck=False)
_BILINEAR_FIXED = twin_kernels_any_layout(_bilinear_fixed_body, globals(), _READ, boundscheck=False)
_BICUBIC = twin_kernels_any_layout(_bicubic_body, globals(), _READ, boundscheck=False)


def plan(xs: np.ndarray, ys: np.ndarray, mode: int, H: int, W: int) -> tuple[np.ndarray, ...]:
    """Fast-path plan for positions `(Ho, Wo)`: `(base, fx, fy, slow int64, fast bool)`.

    `base` is the flat index (`row * W + col`) of the top-left neighbour
    (nearest: of the pixel itself), uint32 while a plane has fewer than 2**32
    pixels and uint64 beyond; `fx, fy` are the fractional offsets. NaN positions
    are slow.
    `slow` lists the flat output indices whose neighbourhood leaves the image
    (seam, poles, borders): their `base` is a safe in-image index, and the
    kernel recomputes them with full boundary handling. `fast` is False when
    the image is too small for any in-image neighbourhood (every pixel is slow).
    """
    if mode == 0:
        q = np.floor(xs + 0.5)
        r = np.floor(ys + 0.5)
        lo_r, hi_r, lo_q, hi_q = 0, H - 1, 0, W - 1
        fx = fy = np.zeros((1, 1), xs.dtype)
    else:
        q = np.floor(xs)
        r = np.floor(ys)
        fx = xs - q
        fy = ys - r
        if mode == 1:
            lo_r, hi_r, lo_q, hi_q = 0, H - 2, 0, W - 2
        else:
            lo_r, hi_r, lo_q, hi_q = 1, H - 3, 1, W - 3
    ok = (r >= lo_r) & (r <= hi_r) & (q >= lo_q) & (q <= hi_q)
    fast = lo_r <= hi_r and lo_q <= hi_q
    safe = lo_r * W + lo_q if fast else 0
    base: np.ndarray = np.where(ok, r * W + q, safe).astype(index_dtype(H, W))
    slow = np.flatnonzero(~ok)
    return base, fx, fy, slow, np.array(fast)


def fixed_weights(frac: np.ndarray) -> np.ndarray:
    """Fractional offsets in `[0, 1)` (NaN where slow) as `FIXED_BITS`-bit fixed-point weights (uint16).

    Rounded to the nearest step; NaN (slow pixels, recomputed in float) becomes 0.
    """
    w = np.rint(np.nan_to_num(frac, nan=0.0) * _SCALE)
    return w.astype(np.uint16)


def uses_fixed_point(dtype: np.dtype, mode: int) -> bool:
    """Whether images of `dtype` are sampled in fixed point in `mode`: bilinear, 8- and 16-bit integers.

    Wider integers keep float weights: their values span more than the weights' `FIXED_BITS`.
    """
    return mode == 1 and dtype.kind in "iu" and dtype.itemsize <= 2


def index_dtype(H: int, W: int) -> type:
    """uint32 for the flat pixel indices of an `H × W` plane while they fit, else uint64.

    Unsigned, so that the kernel's reads need no negative-index wraparound.
    """
    return np.uint32 if H * W <= np.iinfo(np.uint32).max else np.uint64


def sample(src: np.ndarray, xs: np.ndarray, ys: np.ndarray, mode: int, boundary: int, out: np.ndarray,
           plan_: tuple[np.ndarray, ...]) -> np.ndarray:
    """Sample planes `src (N, H, W)` at `(xs, ys) (Ho, Wo)` into `out (N, Ho, Wo)` using `plan_`.

    For `uses_fixed_point` images, `plan_`'s weights are `fixed_weights`.
    """
    N, H, W = src.shape
    if out.dtype.kind in "iu":
        info = np.iinfo(out.dtype)
        is_int, lo, hi = True, float(info.min), float(info.max)
    else:
        is_int, lo, hi = False, 0.0, 0.0
    base, fx, fy, slow, fast = plan_
    src2, out2 = src.reshape(N, H * W), out.reshape(N, -1)
    fast_ = bool(fast)
    if src.dtype.kind in "iu":  # the integer range of a bool image's uint8 planes (its output is bool)
        info = np.iinfo(src.dtype)
        lo, hi = float(info.min), float(info.max)
    if mode == 0:
        _NEAREST(src2, base, xs, ys, slow, out2, boundary, H, W, is_int, lo, hi, fast_)
    elif mode == 1 and fx.dtype == np.uint16:
        _BILINEAR_FIXED(src2, base, fx, fy, xs, ys, slow, out2, boundary, H, W, lo, hi, fast_)
    elif mode == 1:
        _BILINEAR(src2, base, fx, fy, xs, ys, slow, out2, boundary, H, W, is_int, lo, hi, xs.dtype.type(1), fast_)
    else:
        _BICUBIC(src2, base, fx, fy, xs, ys, slow, out2, boundary, H, W, is_int, lo, hi, CUBIC_A, fast_)
    return out
