"""Cylindrical bands about any axis, and MPF-net's tri-cylinder: three bands about orthogonal axes, stacked.

A [`Cylinder`][spherekit.projections.cylinder.Cylinder] is a `h × W` band around the great circle
perpendicular to its axis: column `x` is the longitude about the axis, with ERP's rule
(`lon = (x + 0.5)·2π/W − π`), and row `y` a Mercator ordinate of the latitude `φ` from that
circle, scaled so that the band spans `±max_lat`:

`y = (h − 1)/2 − (h/2)·asinh(tan φ) / asinh(tan max_lat)`.

MPF-net (Li et al., ECCV 2022) uses such bands with `max_lat = 45°` (its rows are
`(W/2)·asinh(tan φ)` pixels, `h = W·asinh(1) ≈ 0.88 W`, then resized to `h = W/4`). The three
bands of [`TriCylinder`][spherekit.projections.cylinder.TriCylinder] have the axes `z` (the ERP
equator), `x` and `y`, stacked top to bottom; a ray is imaged by the band it is nearest the
centre circle of (the smallest `|ray · axis|`, as MPF-net assigns them), which keeps every
ray within `asin(1/√3) ≈ 35.3°` of its band's centre: far from the band's edges.
[`resample_flow`][spherekit.projections.flow.resample_flow]`(flow, TriCylinder(h, W), ERP(H, W))`
brings a flow on the stack to an ERP flow, each endpoint followed on the cylinder of its start pixel
([`endpoint_rays`][spherekit.projections.cylinder.TriCylinder.endpoint_rays]).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._array import array_namespace, check_number, const_like
from ..coords import lonlat_to_pixel, lonlat_to_ray, pixel_grid, pixel_to_lonlat, ray_to_lonlat
from ..errors import InputError
from ..sampling import GridSampler, SamplingGrid
from ..typing import Array
from .base import Projection

__all__ = ["Cylinder", "TRI_CYLINDER_AXES", "TriCylinder"]

TRI_CYLINDER_AXES: np.ndarray = np.array([
    [[1, 0, 0], [0, 1, 0], [0, 0, 1]],    # axis z: the band about the ERP equator
    [[0, 1, 0], [0, 0, 1], [1, 0, 0]],    # axis x: its centre circle through +y and +z
    [[0, 0, 1], [1, 0, 0], [0, 1, 0]],    # axis y: its centre circle through +z and +x
], dtype=np.float64)
"""`(3, 3, 3)`: the frames of the tri-cylinder's bands; band `k` sees world ray `w` at the local ray
`TRI_CYLINDER_AXES[k] @ w` (local `z` is the axis; longitude and latitude are ERP's of the local ray)."""
TRI_CYLINDER_AXES.setflags(write=False)


def _check_max_lat(max_lat_deg: Any) -> float:
    v = check_number(max_lat_deg, "max_lat_deg")
    if not 0 < v < 90:
        raise InputError(f"max_lat_deg must be in (0, 90) degrees, got {max_lat_deg!r}")
    return float(v)


class Cylinder(Projection):
    """A `height × width` cylindrical band about the local `z` axis of frame `M` (see the module docs).

    Args:
        height: rows of the band (at least 2).
        width: columns (360° of longitude, at least 2).
        M: `(3, 3)` rotation: the band sees world ray `w` at local ray `M @ w` (default: identity, the
            band about the world `z` axis, the ERP equator).
        max_lat_deg: the latitude of the band's top and bottom edges (45° as in MPF-net).

    Positions beyond the band continue the Mercator rows (any finite row is a ray); a ray is
    imaged where it lies within the band's outer pixel edges (every pixel images one). Sampling
    wraps the columns and reads the first (last) row for positions up to half a pixel above
    (below) it.

    Examples:
        >>> import numpy as np
        >>> c = Cylinder(8, 16)
        >>> x, y, ok = c.ray_to_pixel(np.array([1.0, 0.0, 0.0]))
        >>> float(x), float(y), bool(ok)
        (7.5, 3.5, True)
    """

    boundary = "sphere"

    def __init__(self, height: int, width: int, M: Array = None, max_lat_deg: float = 45.0) -> None:
        self.h = check_number(height, "height", integer=True, minimum=2)
        self.W = check_number(width, "width", integer=True, minimum=2)
        R = np.eye(3) if M is None else np.asarray(M, dtype=np.float64)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise InputError(f"M must be a (3, 3) rotation matrix, got {np.asarray(M).tolist()!r}")
        self.M = R
        self.max_lat_deg = _check_max_lat(max_lat_deg)
        #: rows per unit of asinh(tan(lat))
        self.scale = (self.h / 2.0) / math.asinh(math.tan(math.radians(self.max_lat_deg)))

    @property
    def size(self) -> tuple[int, int]:
        return (self.h, self.W)

    def pixel_to_ray(self, x: Array, y: Array) -> Any:
        xp = array_namespace(x)
        lon, _ = pixel_to_lonlat(x, xp.zeros_like(x), 1, self.W)
        lat = xp.atan(xp.sinh(((self.h - 1) / 2.0 - y) / self.scale))
        local = lonlat_to_ray(lon, lat)
        return local @ const_like(self.M, local)  # M^T local, row vectors

    def ray_to_pixel(self, ray: Array) -> tuple[Any, Any, Any]:
        xp = array_namespace(ray)
        local = ray @ const_like(self.M.T, ray)
        lon, lat = ray_to_lonlat(local)
        x, _ = lonlat_to_pixel(lon, lat, 1, self.W)
        x = xp.where(x >= self.W - 0.5, x - self.W, x)
        y = (self.h - 1) / 2.0 - self.scale * xp.asinh(xp.tan(lat))
        n = xp.sum(ray * ray, axis=-1)
        valid = (n > 0) & (y >= -0.5) & (y <= self.h - 0.5)
        return x, y, valid

    def valid_mask(self, *, like: Array = None) -> Any:
        """All True: every pixel images a ray."""
        x, _ = pixel_grid(self.h, self.W, like=like)
        xp = array_namespace(x)
        return xp.ones_like(x, dtype=xp.bool)

    def sampling_grid(self, x: Array, y: Array) -> GridSampler:
        """Columns wrap (360° of longitude); rows are clamped to the band (no pole to reflect across)."""
        xp = array_namespace(y)
        return SamplingGrid(x, xp.clip(y, 0, self.h - 1), self.size, boundary="sphere")

    def __repr__(self) -> str:
        return f"Cylinder(height={self.h}, width={self.W}, max_lat_deg={self.max_lat_deg})"


class TriCylinder(Projection):
    """MPF-net's tri-cylinder: three `band_height × width` `Cylinder` bands about `z`, `x`, `y`, stacked.

    The image is `(3·band_height, width)`: rows `[k·h, (k+1)·h)` are band `k`
    (`TRI_CYLINDER_AXES[k]`). A ray is imaged by the band whose axis it is most perpendicular to.

    Args:
        band_height: rows per band (at least 8, so that no imaged ray is read near a band's edge).
        width: columns.
        max_lat_deg: the bands' edge latitude (45°, MPF-net's).

    Examples:
        >>> import numpy as np
        >>> t = TriCylinder(8, 32)
        >>> t.size
        (24, 32)
        >>> [int(t.band_of(np.array(d))) for d in ([1.0, 0, 0], [0, 0, 1.0], [0.6, 0.8, 0])]
        [0, 1, 0]
    """

    boundary = "sphere"

    def __init__(self, band_height: int, width: int, max_lat_deg: float = 45.0) -> None:
        self.h = check_number(band_height, "band_height", integer=True, minimum=8)
        self.W = check_number(width, "width", integer=True, minimum=2)
        self.max_lat_deg = _check_max_lat(max_lat_deg)
        if math.degrees(math.asin(1 / math.sqrt(3))) >= self.max_lat_deg:
            raise InputError(f"max_lat_deg must exceed 35.27 degrees (the farthest a ray is from its band's centre "
                             f"circle), got {max_lat_deg!r}")

    @property
    def size(self) -> tuple[int, int]:
        return (3 * self.h, self.W)

    @property
    def bands(self) -> tuple[Cylinder, Cylinder, Cylinder]:
        """The three bands as `Cylinder`s (top to bottom)."""
        a, b, c = (Cylinder(self.h, self.W, M, self.max_lat_deg) for M in TRI_CYLINDER_AXES)
        return a, b, c

    def band_of(self, ray: Array) -> Any:
        """`(...)` int: the band imaging each ray (the smallest `|ray · axis|`; ties to the lower index)."""
        xp = array_namespace(ray)
        a = xp.abs(ray)
        # axes of bands 0, 1, 2: z, x, y
        comp = xp.stack([a[..., 2], a[..., 0], a[..., 1]], axis=-1)
        return xp.argmin(comp, axis=-1)

    def band_ray(self, band: Array, x: Array, y: Array) -> Any:
        """Rays `(..., 3)` of positions `(x, y)` in band-local rows (`y` relative to the band's top), on `band`."""
        xp = array_namespace(x)
        rays = [b.pixel_to_ray(x, y) for b in self.bands]
        out = rays[0]
        for k in (1, 2):
            out = xp.where((band == k)[..., None], rays[k], out)
        return out

    def pixel_to_ray(self, x: Array, y: Array) -> Any:
        xp = array_namespace(x)
        band = xp.clip(xp.floor((y + 0.5) / self.h), 0, 2)
        return self.band_ray(band, x, y - band * self.h)

    def endpoint_rays(self, x: Array, y: Array, u: Array, v: Array) -> Any:
        """The endpoint rays of flow vectors `(u, v)` from `(x, y)`, on the start pixel's own cylinder.

        A motion that leaves its band continues on the same cylinder (Mercator rows extend beyond
        the band), not in the next band of the stack.
        """
        xp = array_namespace(x)
        band = xp.clip(xp.floor((y + 0.5) / self.h), 0, 2)
        return self.band_ray(band, x + u, y - band * self.h + v)

    def ray_to_pixel(self, ray: Array) -> tuple[Any, Any, Any]:
        xp = array_namespace(ray)
        band = self.band_of(ray)
        x, y, valid = self.bands[0].ray_to_pixel(ray)
        for k, b in enumerate(self.bands[1:], start=1):
            xk, yk, vk = b.ray_to_pixel(ray)
            sel = band == k
            x, y, valid = xp.where(sel, xk, x), xp.where(sel, yk + k * self.h, y), xp.where(sel, vk, valid)
        return x, y, valid

    def valid_mask(self, *, like: Array = None) -> Any:
        """All True: every pixel images a ray."""
        x, _ = pixel_grid(3 * self.h, self.W, like=like)
        xp = array_namespace(x)
        return xp.ones_like(x, dtype=xp.bool)

    def __repr__(self) -> str:
        return f"TriCylinder(band_height={self.h}, width={self.W}, max_lat_deg={self.max_lat_deg})"
