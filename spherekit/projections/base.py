"""The projection-agnostic core: a `Projection` maps image pixels to rays on the unit sphere and back.

Every projection uses the pixel-centre rule ([Pixels, angles, rays][pixels-angles-rays]):
pixel `(m, n)` is centred at continuous coordinates `(m, n)`, so an
`S`-pixel-wide image covers `[-0.5, S - 0.5]`. Resampling
([`spherekit.resample`][spherekit.projections.antialias.resample]) is written once against this interface:
`dst` says which ray each output pixel looks along, `src` where that ray
falls in the input image and how to sample there.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Literal, NamedTuple

import numpy as np

from ..sampling import GridSampler, SamplingGrid
from ..typing import Array, DType

__all__ = ["Projection", "RayRegion", "pixel_coords"]


class RayRegion(NamedTuple):
    """Rays of a rectangle of pixels in separable form: component `k` of the ray of row `i`, column `j`
    (within the rectangle) is `p[i] * q[k, j] + u[k, i]` (unnormalised).

    Attributes:
        rows: the rectangle's rows in the image.
        cols: its columns.
        p: `(h,)` float64, or None for all ones.
        q: `(3, w)` float64.
        u: `(3, h)` float64.
    """

    rows: slice
    cols: slice
    p: np.ndarray | None
    q: np.ndarray
    u: np.ndarray


def pixel_coords(n: int, sub: int = 1) -> np.ndarray:
    """Continuous coordinates of `n` pixels seen as `n·sub` sub-pixels: `(i + 0.5) / sub - 0.5`, float64.

    Examples:
        >>> pixel_coords(2, 2).tolist()
        [-0.25, 0.25, 0.75, 1.25]
    """
    i = np.arange(n * sub, dtype=np.float64)
    return i if sub == 1 else (i + 0.5) / sub - 0.5


class Projection(ABC):
    """A map between the pixels of an `H × W` image and unit rays.

    Subclasses implement [`pixel_to_ray`][spherekit.projections.base.Projection.pixel_to_ray],
    [`ray_to_pixel`][spherekit.projections.base.Projection.ray_to_pixel] and
    [`size`][spherekit.projections.base.Projection.size]; they may override
    [`sampling_grid`][spherekit.projections.base.Projection.sampling_grid] when sampling needs more
    than the `"sphere"`/`"planar"` boundary rules (e.g. across cube faces).

    Attributes:
        boundary: how positions outside the pixel grid are sampled — `"sphere"`
            (ERP: wrap at the seam, reflect across the poles) or `"planar"`
            (clamp within half a pixel, zero beyond).
    """

    boundary: Literal["sphere", "planar", "tiles"] = "planar"

    @property
    @abstractmethod
    def size(self) -> tuple[int, int]:
        """`(H, W)` of the image this projection describes."""

    @abstractmethod
    def pixel_to_ray(self, x: Array, y: Array) -> Any:
        """Continuous pixel coordinates (any shape) → unit rays `(..., 3)` in the caller's array type.

        Pixels that image no ray (blank layout cells) give the zero vector.
        """

    @abstractmethod
    def ray_to_pixel(self, ray: Array) -> tuple[Any, Any, Any]:
        """Rays `(..., 3)` → `(x, y, valid)`; `valid` is False where the ray is not imaged.

        A zero vector stands for "no ray" (what
        [`pixel_to_ray`][spherekit.projections.base.Projection.pixel_to_ray] returns for blank
        pixels, e.g. the empty cells of a dice cubemap) and is never valid.
        """

    def endpoint_rays(self, x: Array, y: Array, u: Array, v: Array) -> Any:
        """Rays `(..., 3)` of the endpoints of flow vectors `(u, v)` that start at pixel positions `(x, y)`.

        The default is `pixel_to_ray(x + u, y + v)`. A layout of several images in one array (e.g.
        the stacked bands of `spherekit.projections.cylinder.TriCylinder`) overrides it to follow each
        endpoint on its start pixel's own image.
        """
        return self.pixel_to_ray(x + u, y + v)

    def pixel_rays(self, *, like: Array = None, dtype: DType = None) -> Any:
        """Rays of every pixel centre, `(H, W, 3)`."""
        from ..coords import pixel_grid

        x, y = pixel_grid(*self.size, like=like, dtype=dtype)
        return self.pixel_to_ray(x, y)

    def valid_mask(self, *, like: Array = None) -> Any:
        """`(H, W)` bool: pixel centres that image a ray (all True unless the layout has blank areas)."""
        rays = self.pixel_rays(like=like)
        _, _, valid = self.ray_to_pixel(rays)
        return valid

    def sampling_grid(self, x: Array, y: Array) -> GridSampler:
        """A [`SamplingGrid`][spherekit.sampling.grid.SamplingGrid] reading this projection's images at positions
        `(x, y)`."""
        if self.boundary == "tiles":
            raise NotImplementedError(f"{type(self).__name__} has boundary 'tiles' and must override sampling_grid "
                                      "(a planar SamplingGrid cannot read a tiled layout)")
        return SamplingGrid(x, y, self.size, boundary=self.boundary)

    # ------------------------------------------------------------------ fast numpy grid builds (optional)
    def ray_factors(self, M: np.ndarray, sub: int = 1) -> list[RayRegion] | None:
        """The rays `M · d` of this projection's pixels in separable form, or None where there is none.

        Used by `spherekit.projection_grid` to build numpy grids without per-pixel matrices.
        Each `RayRegion` covers a rectangle of the image; pixels of no region image no ray.

        Args:
            M: `(3, 3)` float64 rotation applied to the pixel rays.
            sub: supersampling factor: the image is seen as `(sub·H, sub·W)` sub-pixels at
                offsets `(i + 0.5) / sub - 0.5` pixel.
        """
        return None

    def positions_into(self, dst: Projection, M: np.ndarray, dtype: DType,
                       sub: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """A closed-form build of where `dst`'s (sub-)pixels read this projection, for special pairs.

        Returns `(x, y, valid)` (each `(sub·Ho, sub·Wo)`, as the separable build makes them), or None
        (the default) to use the general separable build.
        """
        return None

    def positions_from(self, src: Projection, M: np.ndarray, dtype: DType,
                       sub: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """`positions_into` seen from the destination: where this projection's pixels read `src`, or None."""
        return None

    def grid_positions(self, e0: np.ndarray, e1: np.ndarray, e2: np.ndarray) -> tuple[Any, Any, Any]:
        """Where rays with components `(e0, e1, e2)` (any length, same shape) are read: `(x, y, valid)`.

        The positions are those `grid_from_positions` takes (pixel positions unless a subclass
        says otherwise); `valid` is None when every ray is imaged.
        """
        x, y, valid = self.ray_to_pixel(np.stack([e0, e1, e2], axis=-1))
        return x, y, valid

    def grid_from_positions(self, x: Array, y: Array) -> GridSampler:
        """The sampling grid of positions made by `grid_positions`."""
        return self.sampling_grid(x, y)

    blank_position: float = 0.0
    """position given to output pixels that image no ray (their samples are masked to 0)"""

    @property
    def inner_position(self) -> tuple[float, float]:
        """A position (in `grid_positions` coordinates) whose every sampling neighbour is inside the image."""
        H, W = self.size
        return ((W - 1) / 2.0, (H - 1) / 2.0)

    def _key(self) -> tuple:
        """Hashable identity of the projection (its class and attributes; arrays by value)."""
        items = []
        for k, v in sorted(vars(self).items()):
            if isinstance(v, np.ndarray):
                v = (v.shape, v.dtype.str, v.tobytes())
            items.append((k, repr(v)))
        return (type(self).__name__, tuple(items))

    def __eq__(self, other: object) -> bool:
        return type(self) is type(other) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

