"""PanoFlow-RAFT (Shi et al., T-ITS 2023): RAFT with cyclic flow estimation at inference.

PanoFlow trains a planar network (RAFT or CSFlow) on panoramas and, at inference, runs it through
cyclic flow estimation ([`spherekit.flow.cyclic`][spherekit.flow.cyclic]): the pair as given and
the pair turned by half a panorama, the two estimates fused. `PanoFlowRAFT` is RAFT's layers
(its state dict is `raft`'s) with CFE in eval mode; training (train mode) is RAFT's plain loop, as
PanoFlow's checkpoints are trained without CFE. Flow distortion augmentation, PanoFlow's training
recipe for planar data, is [`spherekit.data.distortion`][spherekit.data.distortion].
"""

from __future__ import annotations

import torch

from ...errors import InputError, InputTypeError
from ..blocks.ondemand import CorrMode
from ..cyclic import FUSIONS, fuse_cyclic, half_turn
from ..geometry.base import Geometry
from .base import FlowOutput
from .iterative import IterativeFlowModel
from .parts import PlanarParts
from .registry import register_model

__all__ = ["PanoFlowRAFT"]


@register_model("panoflow-raft", description="PanoFlow: RAFT with cyclic flow estimation at inference (MasterHow/PanoFlow)")
class PanoFlowRAFT(IterativeFlowModel):
    """RAFT with PanoFlow's cyclic flow estimation (CFE) in eval mode.

    Args:
        geometry: `"spherical"` (default), `"official"` (RAFT's planar padding: PanoFlow's) or a `Geometry`.
        mixed_precision: run encoders and the update block under CUDA autocast.
        dropout: encoder output dropout in training mode.
        cfe: run cyclic flow estimation in eval mode (`False`: plain RAFT).
        fusion: the CFE fusion, one of `spherekit.flow.cyclic.FUSIONS` (`"center"`; `"min"`: PanoFlow's code).
        corr: the cost lookups, `"auto"`, `"all-pairs"` or `"on-demand"` (see `spherekit.flow.blocks.ondemand`).

    In eval mode with `cfe`, `forward_all` runs the pair and its half turn as one batch of `2 B` and
    fuses every prediction (the upsampled flows at `W`, the 1/8-resolution ones at `W / 8`); the
    frame width must then be a multiple of 16 (so that half a turn is a whole number of 1/8 cells).

    Examples:
        >>> import torch
        >>> model = PanoFlowRAFT().eval()
        >>> im = torch.rand(1, 3, 64, 128) * 255
        >>> with torch.no_grad():
        ...     low, up = model(im, im, iters=1, test_mode=True)
        >>> tuple(low.shape), tuple(up.shape)
        ((1, 2, 8, 16), (1, 2, 64, 128))
    """

    parts = PlanarParts()

    def __init__(self, geometry: str | Geometry = "spherical", mixed_precision: bool = False,
                 dropout: float = 0.0, cfe: bool = True, fusion: str = "center", corr: CorrMode = "auto") -> None:
        if not isinstance(cfe, bool):
            raise InputTypeError(f"cfe must be True or False, got {cfe!r}")
        if fusion not in FUSIONS:
            raise InputError(f"fusion must be one of {FUSIONS}, got {fusion!r}")
        super().__init__(geometry, mixed_precision, dropout, corr)
        self.cfe = cfe
        self.fusion = fusion

    def forward_all(self, image1: torch.Tensor, image2: torch.Tensor, iters: int = 12,
                    init_flow: torch.Tensor | None = None, *, upsample: str = "all") -> FlowOutput:
        """RAFT's loop; in eval mode with `cfe`, on the pair and its half turn, every prediction fused."""
        if self.training or not self.cfe:
            return super().forward_all(image1, image2, iters, init_flow, upsample=upsample)
        self._check_inputs(image1, image2, iters, init_flow)
        B, _, _, W = image1.shape
        if W % 16:
            raise InputError(f"cyclic flow estimation needs a frame width that is a multiple of 16, got {W}")
        init = None if init_flow is None else torch.cat([init_flow, half_turn(init_flow)])
        out = super().forward_all(torch.cat([image1, half_turn(image1)]), torch.cat([image2, half_turn(image2)]),
                                  iters, init, upsample=upsample)
        return FlowOutput(flows_primitive=[fuse_cyclic(f[:B], f[B:], self.fusion) for f in out.flows_primitive],
                          low_primitive=[fuse_cyclic(f[:B], f[B:], self.fusion) for f in out.low_primitive])
