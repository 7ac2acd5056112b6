"""The parts of a planar flow model, declared once: both drivers build a model from them.

A RAFT-like planar model is, to the drivers, a `PlanarParts`: its two encoders, its update
block (whose motion encoder can be replaced), the modules it builds from the context features
(GMA's attention) with the extra they hand to every update, and the dual-view motion encoder
its PriOr version puts on the primitive branch. The planar driver
([`IterativeFlowModel`][spherekit.flow.models.iterative.IterativeFlowModel]) builds `fnet`,
`cnet`, `update_block` and the context modules; the dual-branch driver
([`DualViewFlowModel`][spherekit.flow.models.dual_view.DualViewFlowModel]) builds the same
encoders and context modules, the second view's `update_block` and the primitive branch's
`ODDC` (the update block with the dual-view encoder). A planar model is therefore
`class X(IterativeFlowModel): parts = XParts()` and its PriOr version
[`prior_variant(X)`][spherekit.flow.models.dual_view.prior_variant].

The parts are built in the official order (`fnet`, `cnet`, [`ODDC`,] `update_block`, context
modules), so that the state-dict layout and a seeded construction match the published models.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn

from ..blocks.encoders import BasicEncoder
from ..blocks.gma import GMAAttention, GMAUpdateBlock, OnDemandAttention
from ..blocks.oddc import ODDCMotionEncoder
from ..blocks.ondemand import on_demand_square
from ..blocks.skflow import SKODDCMotionEncoder, SKUpdateBlock
from ..blocks.update import BasicUpdateBlock, UpdateBlock

if TYPE_CHECKING:
    from .base import FlowModel

__all__ = ["PlanarParts", "GlobalMotionParts", "SKFlowParts"]


class PlanarParts:
    """RAFT's parts; subclass it and override the factories of the parts that differ.

    Every factory takes the model being built (for its `hidden_dim`, `context_dim`,
    `corr_levels`, `corr_radius`).
    """

    def encoders(self, model: FlowModel, dropout: float) -> tuple[nn.Module, nn.Module]:
        """The feature encoder `fnet` (256 channels) and the context encoder `cnet` (`hidden_dim + context_dim`)."""
        fnet = BasicEncoder(output_dim=256, norm_fn="instance", dropout=dropout)
        cnet = BasicEncoder(output_dim=model.hidden_dim + model.context_dim, norm_fn="batch", dropout=dropout)
        return fnet, cnet

    def update_block(self, model: FlowModel, encoder: nn.Module | None = None) -> UpdateBlock:
        """The update block; `encoder` replaces its motion encoder (the primitive branch of a PriOr model)."""
        return BasicUpdateBlock(model.hidden_dim, model.corr_levels, model.corr_radius, context_dim=model.context_dim,
                                encoder=encoder)

    def context_modules(self, model: FlowModel) -> dict[str, nn.Module]:
        """Modules computed once from the context features, by attribute name (none for RAFT)."""
        return {}

    def context_attention(self, model: FlowModel, inp: torch.Tensor) -> torch.Tensor | OnDemandAttention | None:
        """The extra handed to every update, from the context features `inp (B, context_dim, h, w)` (none for RAFT)."""
        return None

    def oddc_encoder(self, model: FlowModel, groups: int) -> nn.Module:
        """The dual-view motion encoder of the PriOr primitive branch (`ODDCMotionEncoder`, the official one)."""
        return ODDCMotionEncoder(model.corr_levels, model.corr_radius, groups)


class GlobalMotionParts(PlanarParts):
    """GMA's parts: RAFT's encoders, GMA's update block and the context attention `att`.

    Args:
        heads: attention heads (1 in the released models).
    """

    def __init__(self, heads: int = 1) -> None:
        self.heads = heads

    def update_block(self, model: FlowModel, encoder: nn.Module | None = None) -> UpdateBlock:
        return GMAUpdateBlock(model.hidden_dim, model.corr_levels, model.corr_radius, heads=self.heads,
                              encoder=encoder)

    def context_modules(self, model: FlowModel) -> dict[str, nn.Module]:
        return {"att": GMAAttention(dim=model.context_dim, heads=self.heads, dim_head=model.context_dim)}

    def context_attention(self, model: FlowModel, inp: torch.Tensor) -> torch.Tensor | OnDemandAttention:
        """GMA's attention map `(B, heads, h*w, h*w)` of the context features, by the model's `att`.

        An `OnDemandAttention` (its factors) when the model's `corr` puts it on demand
        (`spherekit.flow.blocks.ondemand.on_demand_square`: under `"auto"`, when the maps of one
        forward, both branches' for a dual-view model, exceed the budget).
        """
        B, _, h, w = inp.shape
        maps = B * self.heads * (2 if model.dual_view else 1)  # a dual-view model holds one per branch
        return model.get_submodule("att")(inp, on_demand_square(model.corr, maps, h * w))


class SKFlowParts(GlobalMotionParts):
    """SKFlow's parts: GMA's with super-kernel update blocks and a super-kernel ODDC encoder.

    Args:
        kernels: depthwise kernel sizes of the motion encoders' PC blocks (SKFlow's `k_conv`).
        updater_kernels: those of the GRU's PC blocks (`PCUpdater_conv`).
        heads: attention heads.
    """

    def __init__(self, kernels: tuple[int, ...] = (1, 15), updater_kernels: tuple[int, ...] = (1, 7),
                 heads: int = 1) -> None:
        super().__init__(heads)
        self.kernels = kernels
        self.updater_kernels = updater_kernels

    def update_block(self, model: FlowModel, encoder: nn.Module | None = None) -> UpdateBlock:
        return SKUpdateBlock(model.hidden_dim, model.corr_levels, model.corr_radius, kernels=self.kernels,
                             updater_kernels=self.updater_kernels, heads=self.heads, encoder=encoder)

    def oddc_encoder(self, model: FlowModel, groups: int) -> nn.Module:
        """`SKODDCMotionEncoder` with these kernels (the primitive branch keeps SKFlow's receptive field)."""
        return SKODDCMotionEncoder(model.corr_levels, model.corr_radius, groups, self.kernels)
