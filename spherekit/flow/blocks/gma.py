"""GMA's global motion aggregation (Jiang et al., 2021): context attention, aggregator, update block.

Shapes at 1/8 resolution `(B, C, h, w)`. Parameter names, shapes and
registration order equal the official `core/gma.py` and `core/update.py`
(`Attention`, `Aggregate`, `GMAUpdateBlock`), so official GMA and SKFlow
checkpoints load unchanged.

The attention is content-only (the official default: `position_only=False`,
`position_and_content=False`): every pixel attends to every pixel of the
frame by the similarity of its context features, which does not depend on
pixel positions. Rolling the context map along the seam therefore permutes
the attention exactly; the aggregator's convolutions are 1x1 (no padding), so
neither part needs anything ERP-specific.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, NamedTuple

import torch
import torch.nn as nn

from ...errors import InputError
from . import ondemand
from .layers import ERPConv2d
from .update import BasicMotionEncoder, FlowHead, SepConvGRU, UpdateBlock, mask_head

__all__ = ["RelativePositionEmbedding", "GMAAttention", "OnDemandAttention", "MotionAggregator", "GMAUpdateBlock"]


class RelativePositionEmbedding(nn.Module):
    """The official `RelPosEmb` parameters: row and column offset embeddings `(2 * max_pos_size - 1, dim_head)`.

    Held so that official checkpoints load with `strict=True`; the content-only
    attention of the released models does not use them, so they are frozen
    (`requires_grad=False`: no optimiser or `DistributedDataParallel` waits for a
    gradient that never comes). `rel_ind[i, j] = j - i + max_pos_size - 1` (an
    int64 buffer, part of the state dict).
    """

    def __init__(self, max_pos_size: int = 160, dim_head: int = 128) -> None:
        super().__init__()
        self.rel_height = nn.Embedding(2 * max_pos_size - 1, dim_head)
        self.rel_width = nn.Embedding(2 * max_pos_size - 1, dim_head)
        pos = torch.arange(max_pos_size)
        self.register_buffer("rel_ind", pos.view(1, -1) - pos.view(-1, 1) + max_pos_size - 1)
        self.requires_grad_(False)


def _check_heads(heads: int, dim_head: int) -> None:
    for name, v in (("heads", heads), ("dim_head", dim_head)):
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise InputError(f"{name} must be a positive int, got {v!r}")


class GMAAttention(nn.Module):
    """Content-only self-attention over the context features (the model's `att`).

    `forward(fmap)`: context `(B, dim, h, w)` → attention `(B, heads, h*w, h*w)`,
    row `i` = softmax over all pixels `j` of `q_i · k_j / sqrt(dim_head)` (pixels
    in row-major order). Memory grows as `(h*w)^2`, like the all-pairs cost volume.

    Args:
        dim: context channels.
        heads: attention heads (1 in the released models).
        dim_head: channels per head.
        max_pos_size: size of the (unused) relative position embedding table.
    """

    def __init__(self, dim: int = 128, heads: int = 1, dim_head: int = 128, max_pos_size: int = 160) -> None:
        super().__init__()
        _check_heads(heads, dim_head)
        self.heads = heads
        self.dim_head = dim_head
        self.scale = dim_head**-0.5
        self.to_qk = ERPConv2d(dim, 2 * heads * dim_head, 1, bias=False)
        self.pos_emb = RelativePositionEmbedding(max_pos_size, dim_head)

    def forward(self, fmap: torch.Tensor, on_demand: bool = False) -> torch.Tensor | OnDemandAttention:  # noqa: D102
        B, _, h, w = fmap.shape
        q, k = self.to_qk(fmap).view(B, 2, self.heads, self.dim_head, h * w).unbind(1)
        if on_demand:
            return OnDemandAttention((self.scale * q).transpose(-1, -2), k)
        sim = torch.matmul((self.scale * q).transpose(-1, -2), k)  # (B, heads, hw, hw)
        return sim.softmax(dim=-1)


class OnDemandAttention(NamedTuple):
    """The attention of `GMAAttention(fmap, on_demand=True)`, kept as its factors (no `(h w)^2` matrix).

    `MotionAggregator` computes `softmax(q k) @ v` from them a block of query rows at a time
    (`spherekit.flow.blocks.ondemand.CHUNK_BYTES` of attention rows): the same rows, since the
    softmax is per row. Attributes: `q` `(B, heads, h*w, dim_head)` (scaled), `k` `(B, heads, dim_head, h*w)`.
    """

    q: torch.Tensor
    k: torch.Tensor

    def apply(self, v: torch.Tensor) -> torch.Tensor:
        """`softmax(q k, dim=-1) @ v` for `v (B, heads, h*w, dim_head)`, in blocks of rows."""
        B, heads, n, _ = self.q.shape
        step = max(1, ondemand.CHUNK_BYTES // max(1, B * heads * n * self.q.element_size()))
        out = torch.empty(B, heads, n, v.shape[-1], dtype=v.dtype, device=v.device)
        for start in range(0, n, step):
            rows = torch.matmul(self.q[:, :, start:start + step], self.k).softmax(dim=-1)
            out[:, :, start:start + step] = torch.matmul(rows, v)
        return out


class MotionAggregator(nn.Module):
    """GMA's `Aggregate`: `fmap + gamma * project(attention @ to_v(fmap))` (the update block's `aggregator`).

    `forward(attention, fmap)`: attention `(B, heads, h*w, h*w)` from
    `GMAAttention`, motion features `(B, dim, h, w)` → aggregated
    features `(B, dim, h, w)`. `gamma` starts at 0 (the block starts as the
    identity); `project` exists only when `heads * dim_head != dim`.
    """

    def __init__(self, dim: int = 128, heads: int = 1, dim_head: int = 128) -> None:
        super().__init__()
        _check_heads(heads, dim_head)
        self.heads = heads
        self.dim_head = dim_head
        inner = heads * dim_head
        self.to_v = ERPConv2d(dim, inner, 1, bias=False)
        self.gamma = nn.Parameter(torch.zeros(1))
        self.project: nn.Module | None = ERPConv2d(inner, dim, 1, bias=False) if inner != dim else None

    def forward(self, attention: torch.Tensor | OnDemandAttention, fmap: torch.Tensor) -> torch.Tensor:  # noqa: D102
        B, _, h, w = fmap.shape
        if isinstance(attention, OnDemandAttention):
            v = self.to_v(fmap).view(B, self.heads, self.dim_head, h * w)
            return self._finish(attention.apply(v.transpose(-1, -2)), fmap)
        if attention.shape != (B, self.heads, h * w, h * w):
            raise InputError(f"attention must have shape {(B, self.heads, h * w, h * w)} for features "
                             f"{tuple(fmap.shape)}, got {tuple(attention.shape)}")
        v = self.to_v(fmap).view(B, self.heads, self.dim_head, h * w)
        return self._finish(torch.matmul(attention, v.transpose(-1, -2)), fmap)  # (B, heads, hw, dim_head)

    def _finish(self, out: torch.Tensor, fmap: torch.Tensor) -> torch.Tensor:
        B, _, h, w = fmap.shape
        out = out.transpose(-1, -2).reshape(B, self.heads * self.dim_head, h, w)
        if self.project is not None:
            out = self.project(out)
        return fmap + self.gamma * out


class GlobalMotionUpdateBlock(UpdateBlock):
    """An update block with GMA's global motion aggregation (GMA's and SKFlow's).

    `update(net, inp, motion, attention)` aggregates `motion` with the context attention,
    steps the hidden state on `[inp, motion, aggregated motion]` (`step`, the one part the
    models differ in) and returns `(net, 0.25 * mask(net), flow_head(net))`. Subclasses set
    `encoder`, `gru`, `flow_head`, `mask` and `aggregator`, and implement `step`.
    """

    aggregator: MotionAggregator
    flow_head: nn.Module
    mask: nn.Module

    @abstractmethod
    def step(self, net: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """The new hidden state from `net (B, hidden_dim, h, w)` and the GRU input `features`."""

    def update(
        self, net: torch.Tensor, inp: torch.Tensor, motion: torch.Tensor, attention: Any = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        if attention is None:
            raise InputError(f"{type(self).__name__} needs the attention map of the context features")
        motion_global = self.aggregator(attention, motion)
        net = self.step(net, torch.cat([inp, motion, motion_global], dim=1))
        return net, 0.25 * self.mask(net), self.flow_head(net)


class GMAUpdateBlock(GlobalMotionUpdateBlock):
    """GMA's update block: RAFT's motion encoder, the aggregator, a SepConvGRU, flow and mask heads.

    `forward(net, inp, corr, flow, attention)` → `(net, mask, delta_flow)`: the
    GRU input is `[inp, motion, aggregated motion]`; returns the new hidden state
    `(B, hidden_dim, h, w)`, upsampling-mask logits `(B, 576, h, w)` (x0.25) and
    the flow update `(B, 2, h, w)` in 1/8-resolution pixels.

    Args:
        hidden_dim: hidden-state (and context) channels.
        corr_levels: cost-lookup pyramid levels.
        corr_radius: cost-lookup window radius.
        heads: attention heads of the aggregator.
        encoder: the motion encoder (default RAFT's `BasicMotionEncoder`; any module with a
            128-channel output, e.g. ODDC's dual-view encoder).
    """

    def __init__(self, hidden_dim: int = 128, corr_levels: int = 4, corr_radius: int = 4, heads: int = 1,
                 encoder: nn.Module | None = None) -> None:
        super().__init__()
        self.encoder = encoder if encoder is not None else BasicMotionEncoder(corr_levels, corr_radius)
        self.gru = SepConvGRU(hidden_dim=hidden_dim, input_dim=128 + 2 * hidden_dim)
        self.flow_head = FlowHead(hidden_dim, hidden_dim=256)
        self.mask = mask_head(hidden_dim)
        self.aggregator = MotionAggregator(dim=128, heads=heads, dim_head=128)

    def step(self, net: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        return self.gru(net, features)
