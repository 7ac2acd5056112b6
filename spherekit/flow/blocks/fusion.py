"""MPF-net's fusion network: a residual U-Net that weighs two ERP flows per pixel.

The layers of HenryLee0314/ECCV2022-MPF-net's `models/fusion.py` (`FusionNet`), under the same
attribute names (`state_dict` keys `encoder_1.0.weight`, `encoder_2.0.conv1.weight`, ...): its input
is the first frame warped by each flow and the first frame itself (9 channels, images in 0..255),
a 32-channel 3×3 convolution, three residual encoder stages (stride 2; 64, 128, 256 channels),
three 1×1 connections, three residual decoder stages (transposed convolutions, skip connections by
concatenation) and a transposed 3×3 convolution to one channel `t`. The fused flow is
`t · flow_a + (1 − t) · flow_b` (`t` is not bounded to `[0, 1]`, as in the official code).
Activations are Mish; normalisation is BatchNorm.
"""

from __future__ import annotations

import torch
import torch.nn as nn

from ...errors import InputError
from .pwc import warp_features

__all__ = ["FusionNet", "ResDecoder", "ResEncoder"]


class ResEncoder(nn.Module):
    """A residual stage: 3×3 conv (stride) + BN + Mish, 3×3 conv + BN, a strided 1×1 conv + BN shortcut, Mish."""

    def __init__(self, in_features: int, out_features: int, stride: int = 2) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_features, out_features, 3, stride=stride, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(out_features)
        self.conv2 = nn.Conv2d(out_features, out_features, 3, stride=1, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(out_features)
        self.downsample = nn.Sequential(nn.Conv2d(in_features, out_features, 1, stride=2, bias=False),
                                        nn.BatchNorm2d(out_features))
        self.act = nn.Mish()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.bn2(self.conv2(self.act(self.bn1(self.conv1(x)))))
        return self.act(out + self.downsample(x))


class ResDecoder(nn.Module):
    """The decoder's residual stage: a ×2 transposed 3×3 conv + BN + Mish, 3×3 conv + BN, a ×2 transposed
    1×1 conv + BN shortcut, Mish."""

    def __init__(self, in_features: int, out_features: int, stride: int = 2) -> None:
        super().__init__()
        self.conv1 = nn.ConvTranspose2d(in_features, out_features, 3, stride=stride, padding=1, output_padding=1,
                                        bias=False)
        self.bn1 = nn.BatchNorm2d(out_features)
        self.conv2 = nn.Conv2d(out_features, out_features, 3, stride=1, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(out_features)
        self.upsample = nn.Sequential(nn.ConvTranspose2d(in_features, out_features, 1, stride=2, padding=0,
                                                         output_padding=1, bias=False),
                                      nn.BatchNorm2d(out_features))
        self.act = nn.Mish()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.bn2(self.conv2(self.act(self.bn1(self.conv1(x)))))
        return self.act(out + self.upsample(x))


class FusionNet(nn.Module):
    """MPF-net's fusion of two ERP flows (see the module docs).

    `forward(flow_a, flow_b, image)`: flows `(B, 2, H, W)` in ERP pixels, the first frame
    `(B, 3, H, W)` in 0..255 (`H`, `W` multiples of 8) → the fused flow `(B, 2, H, W)`.
    `weight(flow_a, flow_b, image)` returns the per-pixel weight `t (B, 1, H, W)` of `flow_a`.

    The image is warped by each flow seamlessly across the ERP seam, with PWC-Net's mask at the
    poles (`spherekit.flow.blocks.pwc.warp_features`).
    """

    def __init__(self, features: int = 32) -> None:
        super().__init__()
        f = features
        self.encoder_1 = nn.Sequential(nn.Conv2d(9, f, 3, stride=1, padding=1), nn.Mish())
        self.encoder_2 = nn.Sequential(ResEncoder(f, 2 * f), nn.Mish())
        self.encoder_3 = nn.Sequential(ResEncoder(2 * f, 4 * f), nn.Mish())
        self.encoder_4 = nn.Sequential(ResEncoder(4 * f, 8 * f), nn.Mish())
        self.conn_1 = nn.Sequential(nn.Conv2d(8 * f, 8 * f, 1), nn.Mish())
        self.conn_2 = nn.Sequential(nn.Conv2d(8 * f, 8 * f, 1), nn.Mish())
        self.conn_3 = nn.Sequential(nn.Conv2d(8 * f, 8 * f, 1), nn.Mish())
        self.decoder_4 = nn.Sequential(ResDecoder(16 * f, 4 * f), nn.Mish())
        self.decoder_3 = nn.Sequential(ResDecoder(8 * f, 2 * f), nn.Mish())
        self.decoder_2 = nn.Sequential(ResDecoder(4 * f, f), nn.Mish())
        self.decoder_1 = nn.Sequential(nn.ConvTranspose2d(2 * f, 1, 3, stride=1, padding=1, output_padding=0))

    def weight(self, flow_a: torch.Tensor, flow_b: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        """The weight `t (B, 1, H, W)` of `flow_a` in the fused flow."""
        B, _, H, W = image.shape
        for name, fl in (("flow_a", flow_a), ("flow_b", flow_b)):
            if tuple(fl.shape) != (B, 2, H, W):
                raise InputError(f"{name} must have shape {(B, 2, H, W)} (the image's size), got {tuple(fl.shape)}")
        if H % 8 or W % 8:
            raise InputError(f"FusionNet needs H and W multiples of 8, got {H}x{W}")
        image = image.float()
        x = torch.cat((warp_features(image, flow_a, circular=True), warp_features(image, flow_b, circular=True),
                       image), 1)
        e1 = self.encoder_1(x)
        e2 = self.encoder_2(e1)
        e3 = self.encoder_3(e2)
        e4 = self.encoder_4(e3)
        out = self.conn_3(self.conn_2(self.conn_1(e4)))
        out = self.decoder_4(torch.cat((out, e4), 1))
        out = self.decoder_3(torch.cat((out, e3), 1))
        out = self.decoder_2(torch.cat((out, e2), 1))
        return self.decoder_1(torch.cat((out, e1), 1))

    def forward(self, flow_a: torch.Tensor, flow_b: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        t = self.weight(flow_a, flow_b, image)
        return flow_a * t + (1 - t) * flow_b
