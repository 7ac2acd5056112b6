"""PWC-Net's blocks (Sun et al., CVPR 2018; the PWC-DC network of NVlabs/PWC-Net's PyTorch code).

* `pwc_conv`, `predict_flow`, `pwc_deconv`: its layers (3×3 convolution + LeakyReLU(0.1), the
  flow head, the 4×4 stride-2 transposed convolution), with the official module layout so that the
  `state_dict` keys are the official ones (`conv1a.0.weight`, `predict_flow6.weight`, ...);
* `local_correlation`: the cost volume of the NVIDIA correlation layer PWC-Net uses
  (`kernel_size=1`, `stride 1`, max displacement `md`): `(2md+1)²` channels, the channel mean of
  `f1 · f2` shifted by `(dx, dy)`, channel `(dy + md)·(2md+1) + (dx + md)`, zeros beyond the map
  (or, `circular=True`, the columns beyond the ERP seam);
* `warp_features`: backward warping of the second image's features by the upsampled flow, with
  the official mask (samples that reach outside the map are zeroed), or seamless across the ERP seam.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from ...errors import InputError
from .layers import ERPConv2d

__all__ = ["local_correlation", "pwc_conv", "pwc_deconv", "predict_flow", "warp_features"]


def pwc_conv(in_planes: int, out_planes: int, kernel_size: int = 3, stride: int = 1, padding: int = 1,
             dilation: int = 1) -> nn.Sequential:
    """`ERPConv2d` (bias) + `LeakyReLU(0.1)`: PWC-Net's `conv` (keys `0.weight`, `0.bias`)."""
    return nn.Sequential(ERPConv2d(in_planes, out_planes, kernel_size=kernel_size, stride=stride, padding=padding,
                                   dilation=dilation, bias=True), nn.LeakyReLU(0.1))


def predict_flow(in_planes: int) -> ERPConv2d:
    """The 3×3 convolution to the two flow channels."""
    return ERPConv2d(in_planes, 2, kernel_size=3, stride=1, padding=1, bias=True)


def pwc_deconv(in_planes: int, out_planes: int) -> nn.ConvTranspose2d:
    """The 4×4 stride-2 transposed convolution (×2 upsampling of flows and features; zero padded)."""
    return nn.ConvTranspose2d(in_planes, out_planes, 4, 2, 1, bias=True)


def local_correlation(f1: torch.Tensor, f2: torch.Tensor, max_displacement: int = 4, *,
                      circular: bool = False) -> torch.Tensor:
    """The local cost volume of PWC-Net: `(B, (2md+1)², H, W)`, the channel mean of `f1 · shift(f2)`.

    Args:
        f1: `(B, C, H, W)` features of the first image.
        f2: `(B, C, H, W)` (warped) features of the second image.
        max_displacement: `md`, the largest shift in each direction (pixels of the maps).
        circular: shift across the ERP seam (columns wrap) instead of reading zeros.

    Returns:
        `(B, (2md+1)², H, W)`; channel `(dy + md)·(2md+1) + (dx + md)` holds
        `mean_c f1[c, y, x] · f2[c, y + dy, x + dx]`.

    Raises:
        ValueError: maps of different shapes or a negative `max_displacement`.
    """
    if f1.shape != f2.shape or f1.dim() != 4:
        raise InputError(f"f1 and f2 must be feature maps (B, C, H, W) of one shape, got {tuple(f1.shape)} and "
                         f"{tuple(f2.shape)}")
    md = int(max_displacement)
    if md < 0:
        raise InputError(f"max_displacement must be >= 0, got {max_displacement!r}")
    H, W = f1.shape[-2:]
    if circular:
        idx = torch.arange(-md, W + md, device=f2.device) % W
        p = F.pad(f2.index_select(-1, idx), (0, 0, md, md))
    else:
        p = F.pad(f2, (md, md, md, md))
    out = [(f1 * p[:, :, dy:dy + H, dx:dx + W]).mean(1) for dy in range(2 * md + 1) for dx in range(2 * md + 1)]
    return torch.stack(out, dim=1)


def warp_features(x: torch.Tensor, flow: torch.Tensor, *, circular: bool = False) -> torch.Tensor:
    """`x` sampled at `p + flow(p)` (bilinear), with PWC-Net's mask.

    Args:
        x: `(B, C, H, W)` features of the second image.
        flow: `(B, 2, H, W)` in pixels of the maps (x right, y down).
        circular: the columns wrap across the ERP seam (rows are still masked beyond the map).

    Returns:
        `(B, C, H, W)`: the warped features, zero wherever the bilinear footprint of the sample
        point reaches outside the map (the official `mask < 0.9999 → 0`; with `circular`, only
        rows count as outside).
    """
    B, C, H, W = x.shape
    if tuple(flow.shape) != (B, 2, H, W):
        raise InputError(f"flow must have shape {(B, 2, H, W)}, got {tuple(flow.shape)}")
    yy, xx = torch.meshgrid(torch.arange(H, device=x.device, dtype=flow.dtype),
                            torch.arange(W, device=x.device, dtype=flow.dtype), indexing="ij")
    px, py = xx + flow[:, 0], yy + flow[:, 1]
    if circular:
        idx = torch.cat([torch.tensor([W - 1], device=x.device), torch.arange(W, device=x.device),
                         torch.tensor([0], device=x.device)])
        x = x.index_select(-1, idx)
        px = torch.remainder(px, W) + 1.0
        W = W + 2
    gx = 2.0 * px / max(W - 1, 1) - 1.0
    gy = 2.0 * py / max(H - 1, 1) - 1.0
    grid = torch.stack([gx, gy], dim=-1)
    out = F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    ones = torch.ones_like(x[:, :1])
    mask = F.grid_sample(ones, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    return out * (mask >= 0.9999).to(out.dtype)
