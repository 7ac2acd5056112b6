"""SphereNet's kernel sampling: where a k×k convolution kernel reads an ERP image at every output pixel.

SphereNet (Coors, Condurache & Geiger, ECCV 2018) replaces the regular pixel grid of a
convolution kernel by its gnomonic (tangent-plane) image: the kernel is a regular grid of
angular step `Δ` on the plane tangent to the sphere at the output pixel's ray, and each tap
reads the ERP at the sphere point it projects to. At the equator the taps are the regular
pixel grid; towards the poles the same kernel, rotated on the sphere, spreads over more
columns, so every tap sees the same solid angle at every latitude.

Conventions (those of the public SphereNet code, ChiWeiHsiao/SphereNet-pytorch, in
spherekit's pixel and ray conventions: pixel centres at integers, rays as in `spherekit.coords`):

* the angular steps are one pixel of the ERP grid, `Δθ = 2π/W` horizontally and
  `Δφ = π/H` vertically (the same for a 2:1 image), times `dilation`;
* tap `(a, b)` of a kernel of size `k` (row `a`, column `b`, `c = (k − 1)/2`) sits at the
  tangent-plane point `x = tan(α)`, `y = tan(β)/cos(α)` with `α = (b − c) dilation Δθ`
  (east) and `β = (c − a) dilation Δφ` (north): the point of local longitude `α` and local
  latitude `β` around the centre ray, which is why the equator kernel is exactly the
  regular pixel grid;
* output pixel `(i, j)` is centred on input pixel `(stride·j, stride·i)`: the output grid of
  `nn.Conv2d` with `padding = dilation (k − 1)/2`, `ceil(H/stride) × ceil(W/stride)`;
* columns are wrapped into the canonical range `[−0.5, W − 0.5)`; a tap over a pole is the
  sphere point it reaches (the other side of the pole, rows stay in `[−0.5, H − 0.5]`).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .._array import check_size
from ..coords import lonlat_to_pixel, pixel_to_lonlat, ray_to_lonlat, wrap_x
from ..errors import InputError, InputTypeError

__all__ = ["sphere_kernel_positions"]


def _positive_int(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputTypeError(f"{name} must be an int, got {value!r} ({type(value).__name__})")
    if int(value) < 1:
        raise InputError(f"{name} must be >= 1, got {value}")
    return int(value)


def sphere_kernel_positions(H: int, W: int, kernel_size: int, *, stride: int = 1,
                            dilation: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """ERP positions of SphereNet's `k×k` kernel taps at every output pixel (module docstring).

    Args:
        H: ERP height of the input (pixels).
        W: ERP width of the input (pixels).
        kernel_size: `k`, odd (the kernel is centred on its output pixel).
        stride: output pixel `(i, j)` is centred on input pixel `(stride·j, stride·i)`.
        dilation: the taps' angular step in pixels of the ERP grid.

    Returns:
        `(x, y)`: float64 arrays `(Ho, Wo, k, k)` with `Ho = ceil(H/stride)`, `Wo = ceil(W/stride)`:
        the continuous pixel position (centres at integers) of tap `(a, b)` of output pixel
        `(i, j)`; `x` in `[−0.5, W − 0.5)`, `y` in `[−0.5, H − 0.5]`.

    Raises:
        TypeError: a size that is not an int.
        ValueError: a size below 1, an even `kernel_size`, or a kernel wider than a hemisphere
            (`dilation (k − 1)/2` steps reaching 90° from the centre).

    Examples:
        >>> import numpy as np
        >>> x, y = sphere_kernel_positions(9, 18, 3)
        >>> x.shape
        (9, 18, 3, 3)
        >>> np.round(x[4, 5], 9).tolist(), np.round(y[4, 5], 9).tolist()   # the equator row: the pixel grid
        ([[4.0, 5.0, 6.0], [4.0, 5.0, 6.0], [4.0, 5.0, 6.0]], [[3.0, 3.0, 3.0], [4.0, 4.0, 4.0], [5.0, 5.0, 5.0]])
        >>> bool(np.ptp(x[0, 5, 0]) > 2)   # next to the pole the top row of taps spreads over more columns
        True
    """
    if isinstance(H, bool) or isinstance(W, bool):
        raise InputTypeError(f"H and W must be ints, got {H!r} and {W!r}")
    H, W = check_size(H, W)
    k = _positive_int(kernel_size, "kernel_size")
    s = _positive_int(stride, "stride")
    d = _positive_int(dilation, "dilation")
    if k % 2 == 0:
        raise InputError(f"kernel_size must be odd (a kernel centred on its pixel), got {k}")
    c = (k - 1) // 2
    dtheta, dphi = 2.0 * math.pi / W * d, math.pi / H * d
    if c * max(dtheta, dphi) >= math.pi / 2:
        reach = math.degrees(c * max(dtheta, dphi))
        raise InputError(f"a {k}x{k} kernel of dilation {d} on a {H}x{W} ERP reaches {reach:.1f} degrees from its "
                         "centre; the tangent plane holds less than 90 degrees")
    steps = np.arange(-c, c + 1, dtype=np.float64)
    alpha = (steps * dtheta)[None, :]          # local longitude of column b (east positive)
    beta = (-steps * dphi)[:, None]            # local latitude of row a (north positive)
    tx = np.broadcast_to(np.tan(alpha), (k, k))
    ty = np.tan(beta) / np.cos(alpha)          # (k, k): the tangent-plane point of tap (a, b)
    rows = np.arange(0, H, s, dtype=np.float64)
    cols = np.arange(0, W, s, dtype=np.float64)
    lon0, _ = pixel_to_lonlat(cols, np.zeros_like(cols), H, W)
    _, lat0 = pixel_to_lonlat(np.zeros_like(rows), rows, H, W)
    # the tap's ray for a centre at longitude 0 and latitude φ0: e0 + x e_east + y e_north, normalised
    sp, cp = np.sin(lat0)[:, None, None], np.cos(lat0)[:, None, None]
    ray = np.stack(np.broadcast_arrays(cp - ty * sp, tx, sp + ty * cp), axis=-1)
    dlon, lat = ray_to_lonlat(ray)             # (Ho, k, k): longitude relative to the centre's
    lon = lon0[None, :, None, None] + dlon[:, None]
    x, y = lonlat_to_pixel(lon, np.broadcast_to(lat[:, None], lon.shape), H, W)
    return np.ascontiguousarray(wrap_x(x, W)), np.ascontiguousarray(np.clip(y, -0.5, H - 0.5))
