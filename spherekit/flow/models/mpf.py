"""MPF-net (Li et al., ECCV 2022): PWC-Net on two projections of the panorama, the flows fused on ERP.

`MPFPWC` renders both frames into two of the projections MPF-net uses — the ERP itself
(`"erp"`), the cube-padding canvas (`"cubepad"`, `spherekit.projections.cubepad.CubePadding` with
faces of `H/2` px, a `2H × 2H` canvas) and the tri-cylinder (`"tricylinder"`,
`spherekit.projections.cylinder.TriCylinder`, bands of `W/4` rows rounded to a multiple of 8, at least
24: a `3W/4 × W` stack) — runs a PWC-Net
(`spherekit.flow.models.pwc.PWCNet`, official geometry) on each, brings each flow to ERP pixels
(`spherekit.projections.resample_flow`) and fuses the two with MPF-net's fusion
network (`spherekit.flow.blocks.fusion.FusionNet`): `t · flow_a + (1 − t) · flow_b`, `t` per pixel
from the first frame and the first frame warped by each flow.
"""

from __future__ import annotations

from typing import Any, cast

import torch
import torch.nn as nn
import torch.nn.functional as F

from ...errors import InputError, InputTypeError
from ...projections import ERP, resample
from ...projections.cubepad import CubePadding
from ...projections.cylinder import TriCylinder
from ...projections.flow import resample_flow
from ..blocks.fusion import FusionNet
from ..geometry import resolve_geometry
from ..geometry.base import Geometry
from .base import FlowModel, FlowOutput
from .pwc import PWCNet
from .registry import register_model

__all__ = ["MPFPWC", "MPF_PROJECTIONS"]

MPF_PROJECTIONS = ("erp", "cubepad", "tricylinder")
"""the projections a branch of `MPFPWC` can run on"""


def _spherical_only() -> Geometry:
    raise InputError("mpf-pwc has only geometry='spherical': its PWC-Nets run their planar (official) geometry on "
                     "the projections, and the sphere is handled by the projections and the fusion on ERP")


def _check_projections(projections: Any) -> tuple[str, str]:
    if isinstance(projections, str) or not isinstance(projections, (tuple, list)) or len(projections) != 2:
        raise InputTypeError(f"projections must be a pair of names from {MPF_PROJECTIONS}, got {projections!r}")
    a, b = projections
    for p in (a, b):
        if p not in MPF_PROJECTIONS:
            raise InputError(f"projections must name two of {MPF_PROJECTIONS}, got {projections!r}")
    if a == b:
        raise InputError(f"projections must be two different projections, got {projections!r}")
    return str(a), str(b)


@register_model("mpf-pwc", description="MPF-net: PWC-Net on two projections (ERP, cube padding, tri-cylinder), "
                                       "flows fused on ERP by its fusion network")
class MPFPWC(FlowModel):
    """MPF-net: two PWC-Net branches on two projections, fused on ERP (see the module docs).

    Args:
        geometry: `"spherical"` only (the branches' PWC-Nets use their planar geometry on the
            projections; the sphere is handled by the projections and the fusion).
        projections: the two branches, from `MPF_PROJECTIONS`; default `("erp", "tricylinder")`.
            `flow_a` of the fusion is the first.
        mixed_precision: CUDA autocast in the PWC-Nets.
        dropout: accepted for the common training interface (must be 0: no dropout).

    `forward_all(image1, image2, iters, upsample=...)`: ERP images `(B, 3, H, W)` in 0..255 (`H`,
    `W` multiples of 8, at least 64; `iters` is not used). `flows_primitive`: with
    `upsample="all"` the two branches' ERP flows and the fused flow, `(B, 2, H, W)` each, in
    that order; with `"last"` the fused flow only. `low_primitive`: the fused flow area-averaged to
    1/8 resolution, in 1/8-resolution pixels.

    Training (`loss`): the sequence loss (`FlowModel.loss`) of the three, so the fused flow weighs 1
    and the branches `gamma` and `gamma²`: one end-to-end stage where the official code trains the
    branches first, each on its own projection's ground truth, then the fusion.

    Checkpoints: `branches.<name>.*` hold the PWC-Nets (the keys of an official `PWC_model_best`
    checkpoint of that projection, prefixed), `fusion.*` the fusion network (the official fusion
    checkpoint's keys, prefixed).
    """

    official_geometry = _spherical_only

    def __init__(self, geometry: str | Geometry = "spherical", projections: Any = ("erp", "tricylinder"),
                 mixed_precision: bool = False, dropout: float = 0.0) -> None:
        g = resolve_geometry(geometry, official=_spherical_only)
        if g.name != "spherical":
            _spherical_only()
        super().__init__(g, mixed_precision)
        if dropout != 0:
            raise InputError(f"mpf-pwc has no dropout: dropout must be 0, got {dropout!r}")
        self.projections = _check_projections(projections)
        self.branches = nn.ModuleDict({p: PWCNet(geometry="official", mixed_precision=mixed_precision)
                                       for p in self.projections})
        self.fusion = FusionNet()

    def set_geometry(self, geometry: str | Geometry) -> None:
        """Only `"spherical"` (the PWC-Nets keep their planar geometry)."""
        g = resolve_geometry(geometry, official=_spherical_only)
        if g.name != "spherical":
            _spherical_only()
        self.geometry = g

    @staticmethod
    def projection(name: str, H: int, W: int) -> Any:
        """The projection a branch renders an `H × W` panorama into (`None` for `"erp"`).

        Sizes are multiples of 8 and at least 64 px (what `PWCNet` takes): cube faces of `H/2` px
        (a `2H × 2H` canvas), tri-cylinder bands of `W/4` rows rounded to a multiple of 8, at least 24.
        """
        if name == "cubepad":
            return CubePadding(max(2, H // 2))
        if name == "tricylinder":
            return TriCylinder(max(24, 8 * round(W / 32)), W)
        return None

    def branch_flow(self, name: str, image1: torch.Tensor, image2: torch.Tensor) -> torch.Tensor:
        """The ERP flow `(B, 2, H, W)` of branch `name` (rendered, PWC-Net, brought back to ERP pixels)."""
        H, W = image1.shape[-2:]
        net = cast(PWCNet, self.branches[name])
        proj = self.projection(name, H, W)
        if proj is None:
            return net.forward_all(image1, image2, upsample="last").flows_primitive[-1]
        a, b = resample(image1, ERP(H, W), proj), resample(image2, ERP(H, W), proj)
        flow = net.forward_all(a, b, upsample="last").flows_primitive[-1]
        return resample_flow(flow, proj, ERP(H, W))[0]

    def forward_all(self, image1: torch.Tensor, image2: torch.Tensor, iters: int = 1,
                    init_flow: torch.Tensor | None = None, *, upsample: str = "all") -> FlowOutput:
        """Both branches and their fusion (see the class docs)."""
        if init_flow is not None:
            raise InputError("mpf-pwc takes no init_flow (PWC-Net is not iterative)")
        self._check_inputs(image1, image2, iters, None)
        self._check_upsample(upsample)
        H, W = image1.shape[-2:]
        a, b = (self.branch_flow(p, image1, image2) for p in self.projections)
        fused = self.fusion(a, b, image1)
        out = FlowOutput()
        out.flows_primitive = [a, b, fused] if upsample == "all" else [fused]
        out.low_primitive = [F.adaptive_avg_pool2d(fused, (H // 8, W // 8)) / 8.0]
        return out
