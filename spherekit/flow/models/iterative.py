"""The planar iterative driver: RAFT's loop, written once, parametrised by the model's parts.

A RAFT-like model (RAFT, GMA, SKFlow) is, to this loop, the parts its `parts` declare
(`spherekit.flow.models.parts.PlanarParts`), built by the constructor:

* `fnet`: the feature encoder, called once on `[image1, image2]` (a list: one batch);
* `cnet`: the context encoder on `image1`, split into the hidden state (`tanh`) and
  the context (`relu`), `hidden_dim` and `context_dim` channels;
* `update_block`: a `spherekit.flow.blocks.update.UpdateBlock`, called every iteration as
  `update_block(net, inp, corr, flow, attention)` → `(net, mask, delta_flow)`;
* `context_attention(inp)`: an extra computed once from the context features and
  passed to every update (`None` for RAFT; GMA's and SKFlow's attention map
  `att(inp)`, from the context module `att`).

Everything geometric is the model's `geometry`: the cost pyramid and its lookups,
the convex upsampling and the padding of every convolution.
"""

from __future__ import annotations

from typing import ClassVar

import torch
import torch.nn as nn

from ..blocks.gma import OnDemandAttention
from ..blocks.ondemand import CorrMode, on_demand_levels
from ..blocks.update import UpdateBlock
from ..geometry.base import Geometry
from .base import FlowModel, FlowOutput, autocast_if, coords_grid, no_autocast
from .parts import PlanarParts

__all__ = ["IterativeFlowModel"]


class IterativeFlowModel(FlowModel):
    """RAFT's iterative refinement over the parts `fnet`, `cnet`, `update_block` and `context_attention`.

    Args:
        geometry: `"spherical"` (default), `"official"` (the published code) or a `Geometry`.
        mixed_precision: run encoders and the update block under CUDA autocast.
        dropout: encoder output dropout in training mode.
        corr: the cost lookups, `"auto"` (default), `"all-pairs"` or `"on-demand"` (`FlowModel`).

    `forward(image1, image2, iters=12, init_flow=None, test_mode=False)`: images `(B, 3, H, W)`
    in 0..255; returns the list of `iters` upsampled flows `(B, 2, H, W)` (pixels), or, with
    `test_mode=True`, `(flow_low, flow_up)` like the official RAFT (`flow_low` at 1/8
    resolution, 1/8-res pixels; only the last iteration is upsampled). `init_flow`:
    `(B, 2, H/8, W/8)` in 1/8-res pixels.
    """

    parts: ClassVar[PlanarParts] = PlanarParts()
    """the model's parts (RAFT's by default), declared once for this driver and the dual-branch one"""
    fnet: nn.Module
    """the feature encoder (`parts.encoders`)"""
    cnet: nn.Module
    """the context encoder (`parts.encoders`)"""
    update_block: UpdateBlock
    """the update block (`parts.update_block`)"""

    def __init__(self, geometry: str | Geometry = "spherical", mixed_precision: bool = False,
                 dropout: float = 0.0, corr: CorrMode = "auto") -> None:
        super().__init__(geometry, mixed_precision, corr)
        self.fnet, self.cnet = self.parts.encoders(self, dropout)
        self.update_block = self.parts.update_block(self)
        for name, module in self.parts.context_modules(self).items():
            self.add_module(name, module)
        self.set_geometry(self.geometry)

    def context_attention(self, inp: torch.Tensor) -> torch.Tensor | OnDemandAttention | None:
        """The extra computed once from the context features `inp (B, context_dim, h, w)` (`parts.context_attention`)."""
        return self.parts.context_attention(self, inp)

    def forward_all(self, image1: torch.Tensor, image2: torch.Tensor, iters: int = 12,
                    init_flow: torch.Tensor | None = None, *, upsample: str = "all") -> FlowOutput:
        """Run the loop; `FlowOutput.flows_primitive` holds every (or, `upsample="last"`, the last) upsampled flow."""
        self._check_inputs(image1, image2, iters, init_flow)
        self._check_upsample(upsample)
        g = self.geometry
        dev = image1.device
        amp = self.mixed_precision
        image1, image2 = self._normalize(image1), self._normalize(image2)
        B, _, H, W = image1.shape
        lazy = on_demand_levels(self.corr, B, H // 8, W // 8, self.corr_levels)
        with autocast_if(amp, dev):
            fmap1, fmap2 = self._encode(self.fnet, [image1, image2], any(lazy))
        with no_autocast(dev):
            pyramid = g.cost_pyramid(fmap1.float(), fmap2.float(), self.corr_levels, lazy)
        with autocast_if(amp, dev):
            net, inp = self._split_context(self.cnet(image1))
            attention = self.context_attention(inp)
        coords0 = coords_grid(B, H // 8, W // 8, dev)
        coords1 = coords0.clone()
        if init_flow is not None:
            coords1 = coords1 + init_flow.float()
        out = FlowOutput()
        for it in range(iters):
            coords1 = coords1.detach()
            with no_autocast(dev):
                corr = g.lookup(pyramid, coords1, self.corr_radius)
            flow = coords1 - coords0
            with autocast_if(amp, dev):
                net, up_mask, delta = self.update_block(net, inp, corr, flow, attention)
            coords1 = coords1 + delta.float()
            low = coords1 - coords0
            out.low_primitive.append(low)
            if upsample == "all" or it == iters - 1:
                out.flows_primitive.append(g.upsample(low, up_mask))
        return out
