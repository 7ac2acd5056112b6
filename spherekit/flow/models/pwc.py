"""PWC-Net (Sun et al., CVPR 2018): the PWC-DC network MPF-net builds on, with the official layer names.

The layers are those of NVlabs/PWC-Net's PyTorch `PWCDCNet(md=4)` as HenryLee0314/ECCV2022-MPF-net
ships it (`models/PWCNet.py`), under the same attribute names, so that its checkpoints' `state_dict`
loads unchanged (`tests/fixtures/pwc_state_dict_manifest.tsv`, from the official module):

* the feature pyramid `conv1a … conv6b` (six stride-2 stages, 16 to 196 channels; the sixth stage
  is named `conv6aa`, `conv6a`, `conv6b` in that order, as in the official code);
* per level 6 … 2: the local correlation (`md = 4`, 81 channels, LeakyReLU) of the first image's
  features with the second's warped by the upsampled flow (×0.625, 1.25, 2.5, 5 = 20 / 2^l), the
  densely connected decoder `conv{l}_0 … conv{l}_4` (128, 128, 96, 64, 32 channels), the flow head
  `predict_flow{l}` and the ×2 upsamplers `deconv{l}` (flow) and `upfeat{l}` (features);
* the context network `dc_conv1 … dc_conv7` (dilations 1, 2, 4, 8, 16, 1) refining level 2.

The network's flows are in units of 20 full-resolution pixels (the official training scale);
`forward_all` returns them in pixels.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from ...errors import InputError
from ..blocks.pwc import local_correlation, predict_flow, pwc_conv, pwc_deconv, warp_features
from ..geometry.base import Geometry
from ..geometry.pwc import OfficialPWCGeometry
from .base import FlowModel, FlowOutput
from .registry import register_model

__all__ = ["PWCNet", "FLOW_SCALE", "LEVELS"]

FLOW_SCALE = 20.0
"""the official networks' flows are in units of 20 pixels"""
LEVELS = (6, 5, 4, 3, 2)
"""the pyramid levels that predict a flow, coarse to fine (level `l` is at 1/2^l resolution)"""
_FEATURES = {6: 196, 5: 128, 4: 96, 3: 64, 2: 32}


@register_model("pwc", description="PWC-Net (PWC-DC, md 4), the planar network of MPF-net; official state-dict keys")
class PWCNet(FlowModel):
    """PWC-Net (the PWC-DC network), planar, with an optional seamless ERP geometry.

    Args:
        geometry: `"official"` (the published network: zero padding, flows masked at the map
            borders) or `"spherical"` (default; the same parameters with circular horizontal
            padding of the convolutions, correlation and warps across the ERP seam; the transposed
            convolutions stay zero padded).
        mixed_precision: CUDA autocast in the convolutions (the correlation stays float32).
        dropout: accepted for the common training interface; PWC-Net has no dropout (must be 0).
        max_displacement: the correlation's `md` (4 in the official network).

    `forward_all(image1, image2, iters, upsample=...)`: images `(B, 3, H, W)` in 0..255 (`H`, `W`
    multiples of 8, resized internally to multiples of 64 as the official inference does, the flows
    resized back and rescaled). `iters` is accepted for the common interface and not used (PWC-Net
    is not iterative). `flows_primitive`: the flows of levels 6 … 2 (the last refined by the
    context network), upsampled bilinearly to `(B, 2, H, W)`, in pixels; with `upsample="last"` only
    the final one. `low_primitive`: the same five at their own resolutions, in the pixels of their
    level (the final one at 1/4 resolution).

    Training (`loss`): the official multi-scale loss, weights 0.32, 0.08, 0.02, 0.01, 0.005 on
    levels 6 … 2 (`spherekit.flow.training.loss.multiscale_loss`).

    Examples:
        >>> import torch
        >>> model = PWCNet(geometry="official").eval()
        >>> im = torch.rand(1, 3, 64, 128) * 255
        >>> with torch.no_grad():
        ...     low, up = model(im, im, test_mode=True)
        >>> tuple(low.shape), tuple(up.shape)
        ((1, 2, 16, 32), (1, 2, 64, 128))
    """

    official_geometry = OfficialPWCGeometry

    def __init__(self, geometry: str | Geometry = "spherical", mixed_precision: bool = False, dropout: float = 0.0,
                 max_displacement: int = 4) -> None:
        super().__init__(geometry, mixed_precision)
        if dropout != 0:
            raise InputError(f"PWC-Net has no dropout: dropout must be 0, got {dropout!r}")
        if isinstance(max_displacement, bool) or not isinstance(max_displacement, int) or max_displacement < 1:
            raise InputError(f"max_displacement must be a positive int, got {max_displacement!r}")
        self.md = max_displacement
        chans = [(3, 16), (16, 32), (32, 64), (64, 96), (96, 128), (128, 196)]
        for level, (cin, cout) in enumerate(chans, start=1):
            names = ("aa", "a", "b") if level == 6 else ("a", "aa", "b")
            self.add_module(f"conv{level}{names[0]}", pwc_conv(cin, cout, stride=2))
            self.add_module(f"conv{level}{names[1]}", pwc_conv(cout, cout))
            self.add_module(f"conv{level}{names[2]}", pwc_conv(cout, cout))
        nd = (2 * self.md + 1) ** 2
        dd = np.cumsum([128, 128, 96, 64, 32]).tolist()
        for level in LEVELS:
            od = nd if level == 6 else nd + _FEATURES[level] + 4
            for i, c in enumerate((128, 128, 96, 64, 32)):
                self.add_module(f"conv{level}_{i}", pwc_conv(od + (dd[i - 1] if i else 0), c))
            self.add_module(f"predict_flow{level}", predict_flow(od + dd[4]))
            self.add_module(f"deconv{level}", pwc_deconv(2, 2))
            if level != 2:
                self.add_module(f"upfeat{level}", pwc_deconv(od + dd[4], 2))
        od = nd + _FEATURES[2] + 4 + dd[4]
        for i, (cin, cout, dil) in enumerate([(od, 128, 1), (128, 128, 2), (128, 128, 4), (128, 96, 8),
                                              (96, 64, 16), (64, 32, 1)], start=1):
            self.add_module(f"dc_conv{i}", pwc_conv(cin, cout, padding=dil, dilation=dil))
        self.dc_conv7 = predict_flow(32)
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
                nn.init.kaiming_normal_(m.weight.data, mode="fan_in")
                if m.bias is not None:
                    m.bias.data.zero_()
        self.set_geometry(self.geometry)

    # ------------------------------------------------------------------ the network
    def _stage(self, level: int, x: torch.Tensor) -> torch.Tensor:
        names = ("aa", "a", "b") if level == 6 else ("a", "aa", "b")
        for n in names:
            x = self.get_submodule(f"conv{level}{n}")(x)
        return x

    def _decode(self, level: int, x: torch.Tensor) -> torch.Tensor:
        for i in range(5):
            x = torch.cat((self.get_submodule(f"conv{level}_{i}")(x), x), 1)
        return x

    def pyramid(self, image1: torch.Tensor, image2: torch.Tensor) -> list[torch.Tensor]:
        """The flows of levels 6 … 2 (the last with the context network's residual), official units.

        Args:
            image1: `(B, 3, H, W)` in `[0, 1]`, `H` and `W` multiples of 64.
            image2: the second image.

        Returns:
            Five `(B, 2, H / 2^l, W / 2^l)` flows in units of 20 full-resolution pixels.
        """
        circ = self.geometry.circular
        n = image1.shape[0]
        c1, c2 = {}, {}
        x = torch.cat([image1, image2], 0)
        for level in range(1, 7):
            x = self._stage(level, x)
            c1[level], c2[level] = x[:n], x[n:]
        flows = []
        up_flow = up_feat = None
        for level in LEVELS:
            if level == 6:
                corr = local_correlation(c1[6].float(), c2[6].float(), self.md, circular=circ)
                x = F.leaky_relu(corr, 0.1)
            else:
                assert up_flow is not None and up_feat is not None
                warped = warp_features(c2[level], up_flow * (FLOW_SCALE / 2 ** level), circular=circ)
                corr = local_correlation(c1[level].float(), warped.float(), self.md, circular=circ)
                x = torch.cat((F.leaky_relu(corr, 0.1).to(c1[level].dtype), c1[level], up_flow, up_feat), 1)
            x = self._decode(level, x)
            flow = self.get_submodule(f"predict_flow{level}")(x)
            if level != 2:
                up_flow = self.get_submodule(f"deconv{level}")(flow)
                up_feat = self.get_submodule(f"upfeat{level}")(x)
            else:
                for i in range(1, 7):
                    x = self.get_submodule(f"dc_conv{i}")(x)
                flow = flow + self.dc_conv7(x)
            flows.append(flow)
        return flows

    def forward_all(self, image1: torch.Tensor, image2: torch.Tensor, iters: int = 1,
                    init_flow: torch.Tensor | None = None, *, upsample: str = "all") -> FlowOutput:
        """Run PWC-Net on images in 0..255 (see the class docs)."""
        if init_flow is not None:
            raise InputError("PWCNet takes no init_flow (it is not iterative)")
        self._check_inputs(image1, image2, iters, None)
        self._check_upsample(upsample)
        H, W = image1.shape[-2:]
        H64, W64 = 64 * math.ceil(H / 64), 64 * math.ceil(W / 64)
        a, b = image1.float() / 255.0, image2.float() / 255.0
        if (H64, W64) != (H, W):
            a = F.interpolate(a, (H64, W64), mode="bilinear", align_corners=False)
            b = F.interpolate(b, (H64, W64), mode="bilinear", align_corners=False)
        with torch.autocast(device_type=a.device.type, enabled=self.mixed_precision and a.device.type == "cuda"):
            raw = self.pyramid(a, b)
        scale = torch.tensor([W / W64, H / H64], device=a.device).view(1, 2, 1, 1)
        out = FlowOutput()
        for i, (level, f) in enumerate(zip(LEVELS, raw, strict=True)):
            f = f.float() * FLOW_SCALE * scale  # in pixels of the (H, W) images
            h, w = round(H / 2 ** level) or 1, round(W / 2 ** level) or 1
            out.low_primitive.append(F.interpolate(f, (h, w), mode="bilinear", align_corners=False) / 2 ** level
                                     if (h, w) != tuple(f.shape[-2:]) else f / 2 ** level)
            if upsample == "all" or i == len(LEVELS) - 1:
                out.flows_primitive.append(F.interpolate(f, (H, W), mode="bilinear", align_corners=False))
        return out

    def loss(self, outputs: Any, flow_gt: torch.Tensor, valid: torch.Tensor | None = None, *, gamma: float = 0.8,
             max_flow: float = 400.0, weighting: str = "area", **_: Any) -> tuple[torch.Tensor, dict[str, float]]:
        """The official multi-scale loss of the five flows of `outputs = model(image1, image2)` (`gamma` unused)."""
        from ..training.loss import multiscale_loss

        return multiscale_loss(outputs, flow_gt, valid, max_flow=max_flow, weighting=weighting)
