"""SphereNet-RAFT: RAFT whose encoders convolve on the sphere (SphereNet's kernel sampling), planar weights unchanged.

The paper's comparison method "SphereNet-RAFT (weight transformation)": RAFT's feature and context
encoders with every `k×k` (`k > 1`) convolution replaced by
[`SphereConv2d`][spherekit.flow.blocks.sphere_conv.SphereConv2d], which holds the same parameters
and reads its input at the gnomonic kernel positions, so that a planar RAFT checkpoint loads
(same state-dict keys) and runs with its kernels laid on the sphere. Everything else (the cost
pyramid, the update block, the upsampling) is RAFT's, with the model's geometry.
"""

from __future__ import annotations

from torch import nn

from ..blocks.sphere_conv import to_sphere_conv
from .base import FlowModel
from .iterative import IterativeFlowModel
from .parts import PlanarParts
from .registry import register_model

__all__ = ["SphereNetParts", "SphereNetRAFT"]


class SphereNetParts(PlanarParts):
    """RAFT's parts with the encoders' `k×k` convolutions on the sphere (`to_sphere_conv`)."""

    def encoders(self, model: FlowModel, dropout: float) -> tuple[nn.Module, nn.Module]:
        fnet, cnet = super().encoders(model, dropout)
        return to_sphere_conv(fnet), to_sphere_conv(cnet)


@register_model("spherenet-raft", description="RAFT with SphereNet kernel sampling in its encoders (planar RAFT "
                                               "weights load unchanged)")
class SphereNetRAFT(IterativeFlowModel):
    """RAFT with SphereNet's encoders (same parameters and state-dict keys as `RAFT`).

    Args:
        geometry: `"spherical"` (default), `"official"` or a `Geometry` (as `RAFT`).
        mixed_precision: run encoders and the update block under CUDA autocast.
        dropout: encoder output dropout in training mode.

    Examples:
        >>> import torch
        >>> from spherekit.flow import RAFT
        >>> model = SphereNetRAFT().eval()
        >>> _ = model.load_state_dict(RAFT().state_dict())      # planar weights, unchanged
        >>> im = torch.rand(1, 3, 64, 128) * 255
        >>> with torch.no_grad():
        ...     low, up = model(im, im, iters=1, test_mode=True)
        >>> tuple(up.shape)
        (1, 2, 64, 128)
    """

    parts = SphereNetParts()
