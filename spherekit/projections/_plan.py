"""Cached resampling plans: the sampling grid and validity of one (source, target, rotation, dtype, mode, supersampling).

Every conversion between projections (`spherekit.resample`, `resample_antialiased` and the
convenience functions built on them) looks its plan up in `PLAN_CACHE` first, so repeated
calls with the same geometry only sample. The cache is bounded in bytes (`PLAN_CACHE.max_bytes`,
512 MiB by default; a plan larger than that is built and used but not kept) and emptied by
`spherekit.clear_caches()`. Plans hold numpy positions; torch images read them through the
grid's per-device copies.
"""

from __future__ import annotations

from typing import Any, Hashable

import numpy as np

from .._cache import LRUCache
from ._build import separable_positions
from .base import Projection

__all__ = ["PLAN_CACHE", "ResamplePlan", "resample_plan", "rotation_key", "grid_and_valid"]

#: The cache of resampling plans and projection grids (bounded in bytes; `spherekit.clear_caches()` empties it).
PLAN_CACHE: "LRUCache[Any]" = LRUCache(max_bytes=512 << 20)


class ResamplePlan:
    """What one conversion needs besides the image.

    Attributes:
        grid: the sampling grid (of the `k × k` sub-pixels when `k > 1`), prepared for `mode`.
        k: supersampling factor.
        sub_valid: `k > 1`: `(*B, k·Ho, k·Wo)` float weights of the valid sub-pixels; else None.
        valid: `(*B, Ho, Wo)` bool, True where the output pixel's centre ray is imaged by the source.
        all_valid: whether `valid` is all True.
    """

    def __init__(self, grid: Any, k: int, sub_valid: np.ndarray | None, valid: np.ndarray) -> None:
        self.grid, self.k, self.sub_valid, self.valid = grid, k, sub_valid, valid
        self.all_valid = bool(valid.all())
        self.invalid = None if self.all_valid else ~valid
        self._device: dict[Any, Any] = {}

    def valid_like(self, like: Any) -> Any:
        """`valid` (or, with `name="invalid"`, its complement) in `like`'s array type and device."""
        return self._as(like, "valid")

    def invalid_like(self, like: Any) -> Any:
        return self._as(like, "invalid")

    def sub_valid_like(self, like: Any) -> Any:
        return self._as(like, "sub_valid")

    def _as(self, like: Any, name: str) -> Any:
        a = getattr(self, name)
        if a is None or not hasattr(like, "device") or isinstance(like, np.ndarray):
            return a
        key = (name, str(like.device), str(like.dtype) if name == "sub_valid" else "")
        if key not in self._device:
            import torch

            t = torch.from_numpy(np.ascontiguousarray(a)).to(like.device)
            self._device[key] = t.to(like.dtype) if name == "sub_valid" else t
        return self._device[key]


def rotation_key(R: np.ndarray | None) -> Hashable:
    """A hashable key of a float64 numpy rotation (or None)."""
    return None if R is None else (R.shape, R.tobytes())


def grid_and_valid(src: Projection, dst: Projection, R: np.ndarray | None, dtype: Any,
                   sub: int = 1) -> tuple[Any, np.ndarray]:
    """The (uncached) grid from `src` to `dst`'s pixels (or `sub × sub` sub-pixels) and its validity.

    `R` is `None`, `(3, 3)` or `(B, 3, 3)` float64 numpy; positions are built by
    `separable_positions` (one rotation at a time).
    """
    Rs = np.eye(3)[None] if R is None else R.reshape(-1, 3, 3)
    parts = [separable_positions(src, dst, M, dtype, sub) for M in Rs]
    if R is None or R.ndim == 2:
        x, y, valid = parts[0]
    else:
        shape = R.shape[:-2]
        x, y, valid = (np.stack([p[i] for p in parts]).reshape(shape + parts[0][i].shape) for i in range(3))
    valid.setflags(write=False)
    return src.grid_from_positions(x, y), valid


def resample_plan(src: Projection, dst: Projection, R: np.ndarray | None, dtype: Any, mode: str | None,
                  k: int) -> ResamplePlan:
    """The cached plan of `resample_antialiased(·, src, dst, R, mode=mode, antialias=k)` for numpy positions.

    `mode=None` gives a plan whose grid is not prepared for any mode (what `projection_grid` returns).
    """
    key = ("plan", src, dst, rotation_key(R), np.dtype(dtype).str, mode, k)

    def build() -> ResamplePlan:
        if k == 1:
            grid, valid = grid_and_valid(src, dst, R, dtype)
            sub = None
        else:
            grid, sub_ok = grid_and_valid(src, dst, R, dtype, sub=k)
            sub = sub_ok.astype(dtype)
            valid = grid_and_valid(src, dst, R, dtype)[1]
        if mode is not None:
            grid.prepare(mode)
        return ResamplePlan(grid, k, sub, valid)

    return PLAN_CACHE.get(key, build)
