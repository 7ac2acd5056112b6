"""GMA (Jiang et al., 2021): RAFT with global motion aggregation, official layer layout, two geometries.

`GMA(geometry="official")` is zacjiang/GMA's `RAFTGMA` with the released
models' content-only attention (zero padding, no wrap, RAFT's plain cost
lookups); `geometry="spherical"` uses the same parameters with circular
horizontal padding, seamless cost lookups and seam/pole-aware convex
upsampling, like `spherekit.flow.RAFT`.

`GlobalMotionModel` is the iteration shared by GMA and SKFlow (they
differ only in their update block); the model-specific parts live in
`spherekit.flow.gma_blocks` and `spherekit.flow.sk_blocks`.
"""

from __future__ import annotations

import torch
import torch.nn as nn

from .corr import all_pairs_correlation, build_pyramid, lookup_pyramid
from .extractor import BasicEncoder
from .gma_blocks import GMAAttention, GMAUpdateBlock
from .layers import GeometrySwitch
from .raft import autocast_if, check_image_pair, check_init_flow, convex_upsample, coords_grid, no_autocast

__all__ = ["GlobalMotionModel", "GMA"]


class GlobalMotionModel(GeometrySwitch, nn.Module):
    """RAFT's iteration with GMA's context attention handed to the update block (the base of GMA and SKFlow).

    Builds `fnet`, `cnet`, `update_block` (from `make_update_block`, which
    subclasses define) and `att` in the official order, so that a seeded
    construction draws the official initial weights. The update block is
    called as `update_block(net, inp, corr, flow, attention)` and returns
    `(net, mask, delta_flow)`; `attention` is `att(inp)`, computed once per
    forward.

    `forward(image1, image2, iters=12, init_flow=None, test_mode=False)`: images
    `(B, 3, H, W)` in 0..255 (`H`, `W` multiples of 8, at least 128 official / 64
    spherical); returns the list of `iters` upsampled flows `(B, 2, H, W)` in
    pixels, or with `test_mode=True` `(flow_low, flow_up)` (`flow_low` at 1/8
    resolution, in 1/8-res pixels), like `spherekit.flow.RAFT`.
    `init_flow`: `(B, 2, H/8, W/8)` in 1/8-res pixels.
    """

    hidden_dim = 128
    context_dim = 128
    corr_levels = 4
    corr_radius = 4
    num_heads = 1

    def __init__(self, geometry: str = "spherical", mixed_precision: bool = False, dropout: float = 0.0) -> None:
        super().__init__()
        self.fnet = BasicEncoder(output_dim=256, norm_fn="instance", dropout=dropout)
        self.cnet = BasicEncoder(output_dim=self.hidden_dim + self.context_dim, norm_fn="batch", dropout=dropout)
        self.update_block = self.make_update_block()
        self.att = GMAAttention(dim=self.context_dim, heads=self.num_heads, dim_head=self.context_dim)
        self.mixed_precision = mixed_precision
        self.geometry = geometry
        self.set_geometry(geometry)

    def make_update_block(self) -> nn.Module:
        """The model's update block, `(net, inp, corr, flow, attention) -> (net, mask, delta_flow)`."""
        raise NotImplementedError(f"{type(self).__name__} must define make_update_block()")

    def forward(
        self,
        image1: torch.Tensor,
        image2: torch.Tensor,
        iters: int = 12,
        init_flow: torch.Tensor | None = None,
        test_mode: bool = False,
    ) -> list[torch.Tensor] | tuple[torch.Tensor, torch.Tensor]:  # noqa: D102
        check_image_pair(image1, image2, self.geometry)
        if not isinstance(iters, int) or isinstance(iters, bool) or iters < 1:
            raise ValueError(f"iters must be a positive int, got {iters!r}")
        if init_flow is not None:
            check_init_flow(init_flow, image1)
        spherical = self.geometry == "spherical"
        dev = image1.device
        image1 = (2 * (image1.float() / 255.0) - 1.0).contiguous()
        image2 = (2 * (image2.float() / 255.0) - 1.0).contiguous()
        with autocast_if(self.mixed_precision, dev):
            fmap1, fmap2 = self.fnet([image1, image2])
        with no_autocast(dev):
            pyramid = build_pyramid(all_pairs_correlation(fmap1.float(), fmap2.float()), self.corr_levels)
        with autocast_if(self.mixed_precision, dev):
            net, inp = torch.split(self.cnet(image1), [self.hidden_dim, self.context_dim], dim=1)
            net, inp = torch.tanh(net), torch.relu(inp)
            attention = self.att(inp)
        B, _, H, W = image1.shape
        coords0 = coords_grid(B, H // 8, W // 8, dev)
        coords1 = coords0 if init_flow is None else coords0 + init_flow.float()
        preds = []
        for _ in range(iters):
            coords1 = coords1.detach()
            with no_autocast(dev):
                corr = lookup_pyramid(pyramid, coords1, self.corr_radius, "spherical" if spherical else "raft")
            with autocast_if(self.mixed_precision, dev):
                net, up_mask, delta = self.update_block(net, inp, corr, coords1 - coords0, attention)
            coords1 = coords1 + delta.float()
            preds.append(convex_upsample(coords1 - coords0, up_mask, spherical))
        if test_mode:
            return coords1 - coords0, preds[-1]
        return preds


class GMA(GlobalMotionModel):
    """GMA optical flow (content-only attention, 4 levels, radius 4; 185 state-dict entries, 5,879,873 parameters).

    Args:
        geometry: `"spherical"` (default; seamless ERP geometry) or `"official"`
            (zacjiang/GMA exactly).
        mixed_precision: run encoders, attention and the update block under CUDA autocast.
        dropout: encoder output dropout in training mode.

    Called like `spherekit.flow.RAFT` (see `GlobalMotionModel`): per-iteration flows, or
    `(flow_low, flow_up)` with `test_mode=True`.

    Examples:
        >>> import torch
        >>> model = GMA(geometry="official").eval()
        >>> im = torch.rand(1, 3, 128, 128) * 255
        >>> with torch.no_grad():
        ...     low, up = model(im, im, iters=1, test_mode=True)
        >>> tuple(low.shape), tuple(up.shape)
        ((1, 2, 16, 16), (1, 2, 128, 128))
    """

    def make_update_block(self) -> GMAUpdateBlock:  # noqa: D102
        return GMAUpdateBlock(self.hidden_dim, self.corr_levels, self.corr_radius, heads=self.num_heads)
