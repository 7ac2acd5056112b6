"""RAFT's update block and its parts: motion encoder, separable ConvGRU, flow and mask heads.

Shapes at 1/8 resolution `(B, ., h, w)`; parameter layout equals the official
`core/update.py` (`BasicUpdateBlock`), which PriOr-RAFT uses unchanged for its
orthogonal branch (`update_block`) and, with ODDC's dual-view motion encoder,
for its primitive branch (`ODDC`).

`UpdateBlock` is the interface the iterative drivers use: an `encoder` (the
motion encoder, `encoder(flow, corr)` → motion features) and `update(net, inp,
motion, attention)` (everything after it). Block constructors take
`encoder=None`: a dual-branch model builds its primitive branch as a copy of
the base block with ODDC's dual-view motion encoder
(`spherekit.flow.blocks.oddc.ODDCMotionEncoder`). Blocks that use an attention map
computed once from the context features (GMA, SKFlow) read it from `attention`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import torch
import torch.nn as nn
import torch.nn.functional as F

from ...errors import InputError
from .layers import ERPConv2d

__all__ = ["FlowHead", "SepConvGRU", "BasicMotionEncoder", "UpdateBlock", "BasicUpdateBlock", "mask_head"]


class FlowHead(nn.Module):
    """Two 3x3 convolutions: hidden state `(B, input_dim, h, w)` → flow update `(B, 2, h, w)` (1/8-res px)."""

    def __init__(self, input_dim: int = 128, hidden_dim: int = 256) -> None:
        super().__init__()
        self.conv1 = ERPConv2d(input_dim, hidden_dim, 3, padding=1)
        self.conv2 = ERPConv2d(hidden_dim, 2, 3, padding=1)
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv2(self.relu(self.conv1(x)))


class SepConvGRU(nn.Module):
    """ConvGRU with a horizontal (1x5) then a vertical (5x1) pass.

    Args:
        hidden_dim: channels of the hidden state `h`.
        input_dim: channels of the input `x`.
    """

    def __init__(self, hidden_dim: int = 128, input_dim: int = 192 + 128) -> None:
        super().__init__()
        c = hidden_dim + input_dim
        self.convz1 = ERPConv2d(c, hidden_dim, (1, 5), padding=(0, 2))
        self.convr1 = ERPConv2d(c, hidden_dim, (1, 5), padding=(0, 2))
        self.convq1 = ERPConv2d(c, hidden_dim, (1, 5), padding=(0, 2))
        self.convz2 = ERPConv2d(c, hidden_dim, (5, 1), padding=(2, 0))
        self.convr2 = ERPConv2d(c, hidden_dim, (5, 1), padding=(2, 0))
        self.convq2 = ERPConv2d(c, hidden_dim, (5, 1), padding=(2, 0))

    @staticmethod
    def _step(h: torch.Tensor, x: torch.Tensor, cz: ERPConv2d, cr: ERPConv2d, cq: ERPConv2d) -> torch.Tensor:
        hx = torch.cat([h, x], dim=1)
        hxp = cz.padded_input(hx)
        if hxp is not None:  # z and r read the same input (same padding): one padded copy for both
            z = torch.sigmoid(cz.forward_padded(hxp))
            r = torch.sigmoid(cr.forward_padded(hxp))
        else:
            z = torch.sigmoid(cz(hx))
            r = torch.sigmoid(cr(hx))
        q = torch.tanh(cq(torch.cat([r * h, x], dim=1)))
        return (1 - z) * h + z * q

    def forward(self, h: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """Update hidden state `h (B, hidden, h, w)` with input `x (B, input, h, w)`."""
        h = self._step(h, x, self.convz1, self.convr1, self.convq1)
        return self._step(h, x, self.convz2, self.convr2, self.convq2)


class BasicMotionEncoder(nn.Module):
    """Encode cost-volume lookups `(B, levels*(2r+1)^2, h, w)` and flow `(B, 2, h, w)` into 128 channels.

    The last two output channels are the flow itself.
    """

    def __init__(self, corr_levels: int = 4, corr_radius: int = 4) -> None:
        super().__init__()
        cor_planes = corr_levels * (2 * corr_radius + 1) ** 2
        self.convc1 = ERPConv2d(cor_planes, 256, 1, padding=0)
        self.convc2 = ERPConv2d(256, 192, 3, padding=1)
        self.convf1 = ERPConv2d(2, 128, 7, padding=3)
        self.convf2 = ERPConv2d(128, 64, 3, padding=1)
        self.conv = ERPConv2d(64 + 192, 128 - 2, 3, padding=1)

    def forward(self, flow: torch.Tensor, corr: torch.Tensor) -> torch.Tensor:
        cor = F.relu(self.convc2(F.relu(self.convc1(corr))))
        flo = F.relu(self.convf2(F.relu(self.convf1(flow))))
        out = F.relu(self.conv(torch.cat([cor, flo], dim=1)))
        return torch.cat([out, flow], dim=1)


def mask_head(hidden_dim: int = 128) -> nn.Sequential:
    """Convex-upsampling mask head: `(B, hidden, h, w)` → `(B, 9*64, h, w)` logits (scaled by 0.25 by callers)."""
    return nn.Sequential(
        ERPConv2d(hidden_dim, 256, 3, padding=1),
        nn.ReLU(inplace=True),
        ERPConv2d(256, 64 * 9, 1, padding=0),
    )


class UpdateBlock(nn.Module, ABC):
    """The update-block interface of the iterative drivers.

    Subclasses register `encoder` (the motion encoder) and implement `update`. Calling the
    block runs `update(net, inp, encoder(flow, corr), attention)`.
    """

    encoder: nn.Module

    def forward(
        self, net: torch.Tensor, inp: torch.Tensor, corr: torch.Tensor, flow: torch.Tensor,
        attention: Any = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """`(net, mask, delta_flow)` from the hidden state, the context, the cost lookup and the current flow."""
        return self.update(net, inp, self.encoder(flow, corr), attention)

    @abstractmethod
    def update(
        self, net: torch.Tensor, inp: torch.Tensor, motion: torch.Tensor, attention: Any = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Everything after the motion encoder: new hidden state, mask logits (x0.25) and flow update."""


class BasicUpdateBlock(UpdateBlock):
    """RAFT's update block.

    `forward(net, inp, corr, flow)` → `(net, mask, delta_flow)`: new hidden state
    `(B, 128, h, w)`, upsampling mask logits `(B, 576, h, w)` (x0.25) and flow update
    `(B, 2, h, w)` in 1/8-resolution pixels. It takes no attention map.

    Args:
        hidden_dim: channels of the hidden state.
        corr_levels: pyramid levels of the cost lookup.
        corr_radius: window radius of the cost lookup.
        context_dim: channels of the context features (default `hidden_dim`).
        encoder: the motion encoder (default RAFT's `BasicMotionEncoder`; any module whose
            output has 128 channels, e.g. ODDC's dual-view encoder).
    """

    def __init__(self, hidden_dim: int = 128, corr_levels: int = 4, corr_radius: int = 4,
                 context_dim: int | None = None, encoder: nn.Module | None = None) -> None:
        super().__init__()
        self.encoder = encoder if encoder is not None else BasicMotionEncoder(corr_levels, corr_radius)
        cdim = hidden_dim if context_dim is None else context_dim
        self.gru = SepConvGRU(hidden_dim=hidden_dim, input_dim=128 + cdim)
        self.flow_head = FlowHead(hidden_dim, hidden_dim=256)
        self.mask = mask_head(hidden_dim)

    def update(
        self, net: torch.Tensor, inp: torch.Tensor, motion: torch.Tensor, attention: Any = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        if attention is not None:
            raise InputError("BasicUpdateBlock takes no attention map (a GMA-style block does)")
        net = self.gru(net, torch.cat([inp, motion], dim=1))
        delta_flow = self.flow_head(net)
        mask = 0.25 * self.mask(net)
        return net, mask, delta_flow
