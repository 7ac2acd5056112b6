"""The dual-branch driver: PriOr's loop over two views, written once, parametrised by the base model's parts.

A PriOr model runs its base model on the primitive view A (the input panorama)
and on a second view B (A rotated by the model's `view`, default the
orthogonal `R_x(-90°)`), and lets the branches exchange evidence every
iteration. To this loop it is the base model's `parts`
(`spherekit.flow.models.parts.PlanarParts`, the same declaration the planar driver
reads), built by the constructor:

* `fnet`, `cnet`: the base model's encoders, shared by the views (`fnet` runs once
  on `[image1_A, image2_A, image1_B, image2_B]`, `cnet` on `[image1_A, image1_B]`);
* `ODDC`: the primitive branch, the base update block with the parts' dual-view motion
  encoder (`encoder(flow_a, corr, conf_a, flow_b_in_a, conf_b)`, then `update`); with
  `oddc=False` (the paper's "Ortho + DCCL" ablation) `primitive_update` instead, the plain
  base update block on the DCCL-summed costs;
* `update_block`: the second view's branch, the base update block;
* `context_attention(inp)`: the base model's extra computed once per branch from its
  context features (`None` for RAFT).

So the PriOr version of a planar model `X` is `prior_variant(X)` (or a class with
`parts = X.parts`).

Each iteration, in the order of the official code: the confidence of the primitive
flow (`confidence="warp"`: group-wise correlation of `fmap1_A` with `fmap2_A` warped by
it); the orthogonal flow brought to view A and its confidence; the DCCL lookups of
both branches (own pyramid + the other view's costs at the same window,
`Geometry.lookup` + `Geometry.cross_lookup`, summed); the primitive update (ODDC, or
`primitive_update` with `oddc=False`) and the orthogonal update. The geometry does everything
spherical (`spherekit.flow.geometry.base`), the DCCL lookups through `spherekit.flow.blocks.dccl.DCCL`.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np
import torch
import torch.nn as nn

from ...errors import InputError, InputTypeError
from ..blocks.corr import groupwise_correlation
from ..blocks.dccl import DCCL
from ..blocks.gma import OnDemandAttention
from ..blocks.ondemand import CorrMode, on_demand_levels
from ..blocks.update import UpdateBlock
from ..geometry.base import Geometry, View
from ..geometry.official import OfficialPriorGeometry
from .base import FlowModel, FlowOutput, autocast_if, coords_grid, no_autocast
from .iterative import IterativeFlowModel
from .parts import PlanarParts
from .registry import register_model

__all__ = ["CONFIDENCES", "Confidence", "DualViewFlowModel", "prior_variant"]

Confidence = Literal["warp", "distortion", "none"]
CONFIDENCES: tuple[Confidence, ...] = ("warp", "distortion", "none")
"""ODDC's confidence inputs (the paper's Table 2): `"warp"` the warp & group-wise correlation
(default, the paper's), `"distortion"` a fixed distortion map (cos latitude of each pixel in the
view its flow was estimated in), `"none"` zeros."""


class DualViewFlowModel(FlowModel):
    """PriOr's dual-branch refinement over the parts `fnet`, `cnet`, `ODDC`, `update_block`, `context_attention`.

    Args:
        geometry: `"spherical"` (default), `"official"` (the published PriOr code) or a `Geometry`.
        view: the second view: `"x90"` (default), `"x45"`, `"y90"` or a `(3, 3)` rotation
            (`spherekit.flow.geometry.base.View`; the official geometry takes the named ones).
        mixed_precision: CUDA autocast for encoders and update blocks.
        dropout: encoder output dropout in training mode.
        oddc: `True` (default): the primitive branch is ODDC. `False`: the paper's "Ortho + DCCL"
            ablation, the primitive branch is the plain base update block (`primitive_update`)
            on the DCCL-summed costs; the branches then exchange evidence only through DCCL.
        confidence: ODDC's confidence inputs, one of `CONFIDENCES` (the paper's Table 2):
            `"warp"` (default), `"distortion"` or `"none"`; only with `oddc=True`.
        corr: the cost lookups (both branches' own and DCCL's), `"auto"` (default), `"all-pairs"`
            or `"on-demand"` (`FlowModel`).

    The constructor builds the parts `parts` declares (`fnet`, `cnet`, `ODDC` or
    `primitive_update`, `update_block`, the context modules), in the state-dict order.

    `forward(image1, image2, iters=12, init_flow=None, test_mode=False)`: images `(B, 3, H, W)`
    in 0..255. Returns `(flows_primitive, flows_orthogonal)`, per-iteration lists of
    `(B, 2, H, W)` flows in pixels (the orthogonal ones in view-B pixels); with
    `test_mode=True` only the last primitive flow tensor, as the official forward (only the
    last iteration is upsampled). `init_flow`: `(B, 2, H/8, W/8)` primitive flow in 1/8-res pixels.
    """

    official_geometry: ClassVar[Any] = OfficialPriorGeometry
    dual_view: ClassVar[bool] = True
    planar_transfer: tuple[str, str, str] | None = ("ODDC.", "update_block.", "ODDC.encoder.")
    confidence_groups: int = 4
    """groups of the group-wise confidences"""
    parts: ClassVar[PlanarParts] = PlanarParts()
    """the base model's parts (RAFT's by default; `X.parts` for the PriOr version of a planar model `X`)"""
    fnet: nn.Module
    """the feature encoder shared by the views (`parts.encoders`)"""
    cnet: nn.Module
    """the context encoder shared by the views (`parts.encoders`)"""
    ODDC: UpdateBlock
    """the primitive branch: the base update block with the dual-view motion encoder (`parts.oddc_encoder`)"""
    primitive_update: UpdateBlock
    """the primitive branch of `oddc=False`: the plain base update block (`parts.update_block`)"""
    update_block: UpdateBlock
    """the second view's branch: the base update block (`parts.update_block`)"""

    def __init__(self, geometry: str | Geometry = "spherical", view: Any = "x90", mixed_precision: bool = False,
                 dropout: float = 0.0, *, oddc: bool = True, confidence: Confidence = "warp",
                 corr: CorrMode = "auto") -> None:
        super().__init__(geometry, mixed_precision, corr)
        if not isinstance(oddc, bool):
            raise InputTypeError(f"oddc must be True or False, got {oddc!r}")
        if confidence not in CONFIDENCES:
            raise InputError(f"confidence must be one of {CONFIDENCES}, got {confidence!r}")
        if not oddc and confidence != "warp":
            raise InputError(f"confidence={confidence!r} is an input of ODDC; with oddc=False there is none "
                             "(leave confidence at its default)")
        self.oddc, self.confidence = oddc, confidence
        self.view: View = self.geometry.check_view(view)
        self.dccl = DCCL(self.corr_levels, self.corr_radius, self.geometry, self.view)
        if not oddc:  # a planar checkpoint fills the plain primitive block completely
            self.planar_transfer = ("primitive_update.", "update_block.", "")
        parts = self.parts
        self.fnet, self.cnet = parts.encoders(self, dropout)
        if oddc:
            self.ODDC = parts.update_block(self, parts.oddc_encoder(self, self.confidence_groups))
        else:
            self.primitive_update = parts.update_block(self)
        self.update_block = parts.update_block(self)
        for name, module in parts.context_modules(self).items():
            self.add_module(name, module)
        self.set_geometry(self.geometry)

    def distortion_confidence(self, B: int, h: int, w: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """The fixed confidences of `confidence="distortion"`: `(conf_a, conf_b)`, each `(B, groups, h, w)`.

        `conf_a` is cos(latitude) of view A's pixel centres, `conf_b` cos(latitude) of the same
        rays in the second view (where the other branch estimated their flow): 1 at each view's
        equator, 0 at its poles.
        """
        from spherekit.coords import erp_rays, ray_to_lonlat

        rays = np.asarray(erp_rays(h, w, dtype=np.float64))  # (h, w, 3), directions in view A
        _, lat_a = ray_to_lonlat(rays)
        _, lat_b = ray_to_lonlat(rays @ self.view.matrix)  # B(d) = A(M d): view-B direction M^T d
        maps = torch.from_numpy(np.stack([np.cos(lat_a), np.cos(lat_b)]).astype(np.float32)).to(device)
        conf = maps[:, None, None].expand(2, B, self.confidence_groups, h, w)
        return conf[0], conf[1]

    def _geometry_changed(self) -> None:
        self.view = self.geometry.check_view(self.view)
        self.dccl = DCCL(self.corr_levels, self.corr_radius, self.geometry, self.view)

    def context_attention(self, inp: torch.Tensor) -> torch.Tensor | OnDemandAttention | None:
        """The base model's extra computed once from a branch's context features (`parts.context_attention`)."""
        return self.parts.context_attention(self, inp)

    def orthogonal_ground_truth(self, flow_gt: torch.Tensor,
                                valid: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The ground truth of view B and its mask, from the primitive ones, with this model's geometry and view."""
        from ..training.loss import orthogonal_ground_truth

        return orthogonal_ground_truth(flow_gt, valid, self.geometry, self.view)

    def forward_all(
        self,
        image1: torch.Tensor,
        image2: torch.Tensor,
        iters: int = 12,
        init_flow: torch.Tensor | None = None,
        *,
        upsample: str = "all",
        trace: dict[str, list[torch.Tensor]] | None = None,
    ) -> FlowOutput:
        """Run the model and return every prediction (`FlowOutput`).

        Args:
            image1: `(B, 3, H, W)` first frame in 0..255 (any floating dtype; computed in float32).
            image2: `(B, 3, H, W)` second frame, same shape.
            iters: refinement iterations (>= 1).
            init_flow: optional `(B, 2, H/8, W/8)` initial primitive flow (1/8-res px).
            upsample: `"all"` iterations or only the `"last"` (both branches).
            trace: optional dict that receives intermediate tensors (`fnet_out0` .. `fnet_out3`,
                `cnet_out0/1`, `groupwise_corr`, `flo_rotate_out`, `dccl_self`, `dccl_other`,
                `ODDC_net`, `ODDC_delta_flow`, `update_block_net`, `update_block_delta_flow`).
        """
        self._check_inputs(image1, image2, iters, init_flow)
        self._check_upsample(upsample)
        g, view = self.geometry, self.view
        dev = image1.device
        amp = self.mixed_precision

        def rec(name: str, t: torch.Tensor) -> None:
            if trace is not None:
                trace.setdefault(name, []).append(t.detach())

        image1, image2 = self._normalize(image1), self._normalize(image2)
        B, _, H, W = image1.shape
        with no_autocast(dev):
            both_b = g.rotate_images(torch.cat([image1, image2], dim=1), view)
        image1_b, image2_b = (t.contiguous() for t in both_b.split([3, 3], dim=1))

        lazy = any(on_demand_levels(self.corr, B, H // 8, W // 8, self.corr_levels, 2 + g.cross_volumes))
        with autocast_if(amp, dev):
            cnet_a, cnet_b = self._encode(self.cnet, [image1, image1_b], lazy)
            rec("cnet_out0", cnet_a)
            rec("cnet_out1", cnet_b)
            net_a, inp_a = self._split_context(cnet_a)
            net_b, inp_b = self._split_context(cnet_b)
            att_a, att_b = self.context_attention(inp_a), self.context_attention(inp_b)
            fmaps = self._encode(self.fnet, [image1, image2, image1_b, image2_b], lazy)
        f1a, f2a, f1b, f2b = (f.float() for f in fmaps)
        for j, f in enumerate((f1a, f2a, f1b, f2b)):
            rec(f"fnet_out{j}", f)
        with no_autocast(dev):
            pyramids = self.dccl.pyramids(f1a, f2a, f1b, f2b, self.corr)
            warp_conf = self.oddc and self.confidence == "warp"
            warp_a = g.warp_source(f2a) if warp_conf else None
            if self.oddc and not warp_conf:
                fixed = (self.distortion_confidence(B, H // 8, W // 8, dev) if self.confidence == "distortion"
                         else (torch.zeros(B, self.confidence_groups, H // 8, W // 8, device=dev),) * 2)
            coords0 = coords_grid(B, H // 8, W // 8, dev)  # the pixel grid of both views
            coords1_a, coords1_b = coords0.clone(), coords0.clone()
            if init_flow is not None:
                coords1_a = coords1_a + init_flow.float()
                coords1_b = coords1_b + g.flow_to_second(init_flow.float(), view)

        out = FlowOutput()
        groups = self.confidence_groups
        for it in range(iters):
            with no_autocast(dev):
                coords1_a = coords1_a.detach()
                flow_a = coords1_a - coords0
                coords1_b = coords1_b.detach()
                flow_b = coords1_b - coords0
                if self.oddc:
                    flow_b_a = g.flow_to_first(flow_b, view)
                    if warp_a is not None:
                        conf_a = groupwise_correlation(f1a, g.warp(warp_a, coords1_a), groups)
                        conf_b_a = groupwise_correlation(f1a, g.warp(warp_a, coords0 + flow_b_a), groups)
                    else:
                        conf_a, conf_b_a = fixed
                    rec("groupwise_corr", conf_a)
                    rec("groupwise_corr", conf_b_a)
                    rec("flo_rotate_out", flow_b_a)
                corr_a, corr_b_a = self.dccl(coords1_a, pyramids, second=False)
                corr_b, corr_a_b = self.dccl(coords1_b, pyramids, second=True)
            rec("dccl_self", corr_a)
            rec("dccl_other", corr_b_a)
            rec("dccl_self", corr_b)
            rec("dccl_other", corr_a_b)
            with autocast_if(amp, dev):
                if self.oddc:
                    motion_a = self.ODDC.encoder(flow_a, corr_a + corr_b_a, conf_a, flow_b_a, conf_b_a)
                    net_a, mask_a, delta_a = self.ODDC.update(net_a, inp_a, motion_a, att_a)
                else:
                    net_a, mask_a, delta_a = self.primitive_update(net_a, inp_a, corr_a + corr_b_a, flow_a, att_a)
                net_b, mask_b, delta_b = self.update_block(net_b, inp_b, corr_b + corr_a_b, flow_b, att_b)
            rec("ODDC_net", net_a)
            rec("ODDC_delta_flow", delta_a)
            rec("update_block_net", net_b)
            rec("update_block_delta_flow", delta_b)
            coords1_a = coords1_a + delta_a.float()
            coords1_b = coords1_b + delta_b.float()
            low_a, low_b = coords1_a - coords0, coords1_b - coords0
            out.low_primitive.append(low_a)
            out.low_orthogonal.append(low_b)
            if upsample == "all" or it == iters - 1:
                out.flows_primitive.append(g.upsample(low_a, mask_a))
                out.flows_orthogonal.append(g.upsample(low_b, mask_b))
        return out


def prior_variant(planar: type[IterativeFlowModel], name: str | None = None, *,
                  description: str = "") -> type[DualViewFlowModel]:
    """The PriOr version of the planar model `planar`: its `parts` on the dual-branch driver.

    Args:
        planar: a planar model class (an `IterativeFlowModel` subclass).
        name: register the new class under this name (see `register_model`); not registered when None.
        description: the registry's one-line description (default: the class docstring's first line).

    Returns:
        A `DualViewFlowModel` subclass named `Prior` and the planar class's name, used like `PriorRAFT`.

    Raises:
        TypeError: `planar` is not an `IterativeFlowModel` subclass.

    Examples:
        >>> from spherekit.flow import GMA, PriorGMA
        >>> Prior = prior_variant(GMA)
        >>> [k for k in Prior().state_dict()] == [k for k in PriorGMA().state_dict()]
        True
    """
    if not (isinstance(planar, type) and issubclass(planar, IterativeFlowModel)):
        raise InputTypeError(f"planar must be an IterativeFlowModel subclass, got {planar!r}")
    qualname = f"Prior{planar.__name__}"
    cls = type(qualname, (DualViewFlowModel,), {
        "parts": planar.parts, "__module__": planar.__module__, "__qualname__": qualname,
        "__doc__": f"The PriOr version of `{planar.__name__}`: its parts on the dual-branch driver.",
    })
    return register_model(name, description=description)(cls) if name is not None else cls
