"""All-pairs cost volumes, their pyramids, RAFT's window offsets and group-wise correlation.

Shapes: features `(B, C, h, w)` at 1/8 resolution; cost volume `(B, h, w, h, w)`
(first-frame pixel, second-frame pixel), scaled by `1/sqrt(C)`; a pyramid level
`i` is `(B*h*w, 1, h_i, w_i)` (2x2 average pooling, sizes floored). How a
pyramid is looked up is the geometry's (`spherekit.flow.geometry.base.Geometry.lookup`).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ...errors import InputError

__all__ = ["all_pairs_correlation", "build_pyramid", "window_offsets", "groupwise_correlation"]


def all_pairs_correlation(fmap1: torch.Tensor, fmap2: torch.Tensor) -> torch.Tensor:
    """Dot products of all feature pairs: `(B, C, h, w)`, `(B, C, h2, w2)` → `(B, h, w, h2, w2)` divided by `sqrt(C)`.

    The division is in place (the official operation order and values, without a second copy of the volume).
    `fmap2` may be smaller (a pooled level of the second frame's features).
    """
    B, C, h, w = fmap1.shape
    h2, w2 = fmap2.shape[-2:]
    corr = torch.matmul(fmap1.reshape(B, C, h * w).transpose(1, 2), fmap2.reshape(B, C, h2 * w2))
    return corr.view(B, h, w, h2, w2).div_(torch.sqrt(torch.tensor(C).float()))


def build_pyramid(cost_volume: torch.Tensor, num_levels: int = 4) -> list[torch.Tensor]:
    """Pool the second-frame dimensions of `(B, h, w, h, w)` into `num_levels` maps `(B*h*w, 1, h_i, w_i)`."""
    B, h1, w1, h2, w2 = cost_volume.shape
    corr = cost_volume.reshape(B * h1 * w1, 1, h2, w2)
    pyramid = [corr]
    for _ in range(num_levels - 1):
        corr = F.avg_pool2d(corr, 2, stride=2)
        pyramid.append(corr)
    return pyramid


def window_offsets(radius: int, device: torch.device | str, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """`(2r+1, 2r+1, 2)` window offsets: entry `[a, b] = (d[a], d[b])` is `(dx, dy)`, x offset major (RAFT's order)."""
    d = torch.linspace(-radius, radius, 2 * radius + 1, device=device, dtype=dtype)
    return torch.stack(torch.meshgrid(d, d, indexing="ij"), dim=-1)


def groupwise_correlation(fea1: torch.Tensor, fea2: torch.Tensor, num_groups: int) -> torch.Tensor:
    """Mean of channel products per group: `(B, C, h, w) x 2` → `(B, num_groups, h, w)`."""
    B, C, H, W = fea1.shape
    if C % num_groups:
        raise InputError(f"channels ({C}) must be divisible by num_groups ({num_groups})")
    return (fea1 * fea2).view(B, num_groups, C // num_groups, H, W).mean(dim=2)
