"""spherekit's exact, seamless geometry for the flow networks (`geometry="spherical"`).

Built only from spherekit's public geometry: `spherekit.sampling` (`ERPStack`,
`pad_erp`), `spherekit.rotation_grid` (the views), `spherekit.convert_flow`
(flows between the views). Every rule is the library's ([conventions][sampling-the-seam-and-the-poles]):
columns wrap, the row beyond a pole is the row on its other side shifted by
`W // 2`, positions beyond a pole continue across it.

* **Cost lookups**: the pyramid levels are `ERPStack`s padded once; level `i` is
  read at the ERP-consistent position `(x + 0.5) w_i / w - 0.5` (the same
  longitude and latitude at every level; equal to RAFT's `x / 2^i` registration
  when `h` and `w` are divisible by `2^i`).
* **Cross-view lookups (DCCL)**: for a pixel `p` of one view, the other view's cost
  rows are interpolated bilinearly at the other-view position of `p` and read at
  the same window, every window point mapped exactly into the other view's level
  grid (`ERPStack.sample_windows(..., R=...)`). The row interpolation is done once
  per forward, on the features: by linearity it is the cost volume of the other
  view's first-frame features rotated into this view's grid
  (`cross_pyramids`), so a lookup costs what an own-view lookup costs.
* **Flows between the views**: `spherekit.convert_flow` (exact for rotations up to
  interpolation, zero flow stays zero).
* **On-demand levels** (`spherekit.flow.blocks.ondemand`): the pooled second-frame features
  as an `ERPStack` `(B, C, h_i, w_i)`, read at the same window points (own or rotated),
  dotted with the query pixel's features.
* **Convex upsampling**: the 3x3 neighbourhoods padded across the seam and the
  poles with the vector rule (`pad_erp(..., vector=True)`).
* **Convolutions**: circular horizontal padding (`circular = True`).

Grids are cached per size, dtype and view (bounded `LRUCache`s; `convert_flow`
and `pad_erp` keep their own).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from ..._cache import LRUCache
from ...flowfields import convert_flow
from ...sampling import ERPStack, SamplingGrid, pad_erp
from ...views import rotation_grid
from ..blocks.corr import all_pairs_correlation
from ..blocks.layers import convex_upsample
from ..blocks.ondemand import OnDemandLevel, pooled_features, window_dot
from .base import Geometry, View

__all__ = ["SphericalGeometry"]

#: rotation grids of the views (images at full resolution, features at 1/8), per rotation, size and dtype
_GRIDS: LRUCache[SamplingGrid] = LRUCache(16)


def _rotate(R: np.ndarray, maps: torch.Tensor) -> torch.Tensor:
    """`maps (..., H, W)` rotated by `R` with the cached `rotation_grid(R, H, W)`.

    The torch kernel: it follows torch's device, threads and autograd like the rest of the network.
    """
    H, W = maps.shape[-2:]
    dtype = np.float64 if maps.dtype == torch.float64 else np.float32
    key = (np.ascontiguousarray(R, dtype=np.float64).tobytes(), H, W, np.dtype(dtype).str)
    return _GRIDS.get(key, lambda: rotation_grid(R, H, W, dtype=dtype))(maps, kernel="torch")


def _on_demand_windows(level: OnDemandLevel, x: torch.Tensor, y: torch.Tensor, radius: int, R: Any) -> torch.Tensor:
    """`ERPStack.sample_windows` of an on-demand level at the centres `x`, `y` `(B, h*w)` → `(B, h*w, (2r+1)^2)`."""
    stack: ERPStack = level.target
    k2 = (2 * radius + 1) ** 2
    B, C = stack.num_planes, stack.channels

    def sample(a: int, b: int) -> torch.Tensor:
        return stack.sample_windows(x[:, a:b], y[:, a:b], radius, R=R).reshape(B, C, b - a, k2)

    return window_dot(level.query, sample, k2)


class SphericalGeometry(Geometry):
    """spherekit's exact, seamless geometry (see the module docstring). Needs `H`, `W >= 64`."""

    name = "spherical"
    circular = True
    min_size = 64
    cross_volumes = 2

    # ------------------------------------------------------------------ planar models
    def cost_pyramid(self, fmap1: torch.Tensor, fmap2: torch.Tensor, num_levels: int,
                     on_demand: Sequence[bool] | None = None) -> list[ERPStack | OnDemandLevel]:
        """The cost volume's levels as `ERPStack`s `(B*h*w, 1, h_i, w_i)` (2x2 average pooling, sizes floored).

        A level `on_demand` is an `OnDemandLevel` of `fmap1` and the pooled `fmap2` as an `ERPStack`
        `(B, C, h_i, w_i)` (padded by the same rule, so that its lookups read the same positions).
        """
        B, _, h, w = fmap1.shape
        if on_demand is not None and any(on_demand):
            levels: list[ERPStack | OnDemandLevel] = []
            for f, lazy in zip(pooled_features(fmap2, num_levels), on_demand, strict=True):
                size = (int(f.shape[-2]), int(f.shape[-1]))
                levels.append(OnDemandLevel(fmap1, ERPStack(f), size) if lazy else
                              ERPStack(all_pairs_correlation(fmap1, f).reshape(B * h * w, 1, *size)))
            return levels
        level = all_pairs_correlation(fmap1, fmap2).reshape(B * h * w, 1, h, w)
        stacks: list[ERPStack | OnDemandLevel] = []
        for i in range(num_levels):
            stacks.append(ERPStack(level))
            if i + 1 < num_levels:
                level = F.avg_pool2d(level, 2, stride=2)
        return stacks

    def lookup(self, pyramid: list[ERPStack | OnDemandLevel], coords: torch.Tensor, radius: int) -> torch.Tensor:
        return self._windows(pyramid, coords, radius, None)

    def _windows(self, pyramid: list[ERPStack | OnDemandLevel], coords: torch.Tensor, radius: int,
                 R: Any) -> torch.Tensor:
        B, _, h, w = coords.shape
        n = B * h * w
        k2 = (2 * radius + 1) ** 2
        cx, cy = coords[:, 0].reshape(n), coords[:, 1].reshape(n)
        out = []
        for level in pyramid:
            hi, wi = level.size
            x = (cx + 0.5) * (wi / w) - 0.5
            y = (cy + 0.5) * (hi / h) - 0.5
            if isinstance(level, OnDemandLevel):
                out.append(_on_demand_windows(level, x.view(B, h * w), y.view(B, h * w), radius, R).view(B, h, w, k2))
            else:
                out.append(level.sample_windows(x, y, radius, R=R).view(B, h, w, k2))
        return torch.cat(out, dim=-1).permute(0, 3, 1, 2).contiguous().float()

    def upsample(self, flow: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return convex_upsample(flow, mask, pad_erp(8 * flow, 1, vector=True))

    # ------------------------------------------------------------------ dual-branch models
    def rotate_images(self, images: torch.Tensor, view: View) -> torch.Tensor:
        return _rotate(view.matrix, images)

    def flow_to_second(self, flow: torch.Tensor, view: View) -> torch.Tensor:
        return convert_flow(flow, view.matrix)

    def flow_to_first(self, flow: torch.Tensor, view: View) -> torch.Tensor:
        return convert_flow(flow, view.matrix.T)

    def warp_source(self, fmap: torch.Tensor) -> ERPStack:
        return ERPStack(fmap)

    def warp(self, source: ERPStack, coords: torch.Tensor) -> torch.Tensor:
        B, _, h, w = coords.shape
        out = source.sample(coords[:, 0].reshape(B, h * w), coords[:, 1].reshape(B, h * w))
        return out.view(B, source.channels, h, w)

    def cross_pyramids(self, fmaps: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor],
                       pyramids: tuple[Any, Any], num_levels: int, view: View,
                       on_demand: Sequence[bool] | None = None) -> tuple[Any, Any]:
        """Each branch's view of the other's cost volume: first-frame features rotated into its own grid.

        Branch A reads `corr(f1_B seen in view A, f2_B)`, branch B `corr(f1_A seen in view B, f2_A)`:
        the other view's cost rows interpolated bilinearly at this view's pixels (a rotation of the
        features is linear, and so is the correlation).
        """
        f1a, f2a, f1b, f2b = fmaps
        R = view.matrix
        cross_a = self.cost_pyramid(_rotate(R.T, f1b), f2b, num_levels, on_demand)  # A pixel d shows B's ray R^T d
        cross_b = self.cost_pyramid(_rotate(R, f1a), f2a, num_levels, on_demand)    # B pixel d shows A's ray R d
        return cross_a, cross_b

    def cross_lookup(self, coords: torch.Tensor, cross: Any, radius: int, view: View,
                     second: bool) -> torch.Tensor:
        # a window point with ray d here is the other view's ray R d (branch B) or R^T d (branch A)
        return self._windows(cross, coords, radius, view.matrix if second else view.matrix.T)

    def second_view_ground_truth(self, flow: torch.Tensor, valid: torch.Tensor | None,
                                 view: View) -> tuple[torch.Tensor, torch.Tensor]:
        """`convert_flow` of the ground truth; valid where finite and the rotated mask is (bilinearly) fully valid."""
        fb = convert_flow(flow, view.matrix)
        ok = torch.isfinite(fb).all(1)
        if valid is not None:
            v = valid[:, None].to(flow.dtype)
            ok = ok & (_rotate(view.matrix, v)[:, 0] > 0.999)
        return torch.nan_to_num(fb), ok.float()
