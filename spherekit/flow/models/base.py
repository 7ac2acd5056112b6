"""What every spherekit flow network declares: the interface train, evaluate, infer and checkpoint rely on.

A `FlowModel` is an `nn.Module` with

* `geometry` (a `spherekit.flow.geometry.base.Geometry`; `set_geometry` switches it without
  touching a parameter) and `official_geometry` (what `geometry="official"` means for it);
* `dual_view` (does it also predict the flow of a second view?) and, for dual-view
  models, `view` and `orthogonal_ground_truth`;
* `forward_all(image1, image2, iters, init_flow, upsample=...)` → `FlowOutput`, the
  per-iteration predictions of every branch;
* `loss(outputs, flow_gt, valid, ...)`: how the outputs of `forward` map to the
  training loss (`spherekit.flow.training.loss`);
* `planar_transfer`: which submodules of a dual-view model a planar checkpoint fills
  (`spherekit.flow.load_checkpoint`).

The drivers `spherekit.flow.models.iterative.IterativeFlowModel` (planar, RAFT-like) and
`spherekit.flow.models.dual_view.DualViewFlowModel` (PriOr) implement it once for every
model built from their parts.
"""

from __future__ import annotations

import contextlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, ClassVar

import torch
import torch.nn as nn

from ...errors import InputError, InputTypeError
from ..blocks.layers import set_circular
from ..blocks.ondemand import CorrMode, check_corr_mode
from ..geometry import resolve_geometry
from ..geometry.base import Geometry
from ..geometry.official import OfficialRAFTGeometry

__all__ = ["FlowModel", "FlowOutput", "coords_grid", "autocast_if", "no_autocast", "UPSAMPLE"]

UPSAMPLE = ("all", "last")
"""which iterations `forward_all` upsamples to full resolution"""


@dataclass
class FlowOutput:
    """All predictions of `FlowModel.forward_all`.

    `flows_primitive` / `flows_orthogonal`: `(B, 2, H, W)` upsampled flows in full-resolution
    pixels of view A / view B, one per iteration (only the last with `upsample="last"`).
    `low_primitive` / `low_orthogonal`: the `(B, 2, H/8, W/8)` flows (1/8-resolution pixels) of
    every iteration. The orthogonal lists are empty for planar models.
    """

    flows_primitive: list[torch.Tensor] = field(default_factory=list)
    flows_orthogonal: list[torch.Tensor] = field(default_factory=list)
    low_primitive: list[torch.Tensor] = field(default_factory=list)
    low_orthogonal: list[torch.Tensor] = field(default_factory=list)


def coords_grid(batch: int, h: int, w: int, device: torch.device | str) -> torch.Tensor:
    """`(batch, 2, h, w)` float32 pixel-centre coordinates: channel 0 = x (column), 1 = y (row)."""
    yy, xx = torch.meshgrid(torch.arange(h, device=device), torch.arange(w, device=device), indexing="ij")
    return torch.stack([xx, yy], dim=0).float()[None].repeat(batch, 1, 1, 1)


@contextlib.contextmanager
def autocast_if(enabled: bool, device: torch.device) -> Iterator[None]:
    """CUDA autocast when `enabled` and on CUDA (like the official `torch.cuda.amp.autocast`); else a no-op."""
    if enabled and device.type == "cuda":
        with torch.autocast(device_type="cuda", enabled=True):
            yield
    else:
        yield


def no_autocast(device: torch.device) -> contextlib.AbstractContextManager:
    """Disable any enclosing autocast for geometry and cost volumes (kept in float32)."""
    if device.type in ("cuda", "cpu"):
        return torch.autocast(device_type=device.type, enabled=False)
    return contextlib.nullcontext()


class FlowModel(nn.Module, ABC):
    """Base class of spherekit's flow networks (see the module docstring).

    Args:
        geometry: `"spherical"` (default), `"official"` (`official_geometry`, the model's
            published code) or a `Geometry` instance.
        mixed_precision: run encoders and update blocks under CUDA autocast (geometry and
            cost volumes stay float32); ignored on CPU.
        corr: the cost lookups: `"auto"` (default: all-pairs volumes while they fit
            `spherekit.flow.blocks.ondemand.CORR_BUDGET`, the finest levels on demand beyond),
            `"all-pairs"` (the published code) or `"on-demand"` (no volume; RAFT's alternate
            correlation). The flows agree to float32 rounding.

    Subclasses register their modules, then call `set_geometry(self.geometry)` so that every
    `ERPConv2d` gets the geometry's padding.
    """

    official_geometry: ClassVar[Callable[[], Geometry]] = OfficialRAFTGeometry
    """what `geometry="official"` builds for this model"""
    dual_view: ClassVar[bool] = False
    """whether the model also predicts the flow of a second view (`flows_orthogonal`)"""
    learned: ClassVar[bool] = True
    """whether the model has weights to train or load (False: a weight-free method, e.g. `"tanimg-dis"`)"""
    planar_transfer: tuple[str, str, str] | None = None
    """`(model_prefix, checkpoint_prefix, kept)`: a planar checkpoint's `checkpoint_prefix` keys fill
    this model's `model_prefix` keys, except those starting with `kept` (left at initialisation; `""`: none)
    """
    view: Any = None
    """the second view of a dual-view model (`None` for planar ones)"""
    hidden_dim: int = 128
    context_dim: int = 128
    corr_levels: int = 4
    corr_radius: int = 4

    def __init__(self, geometry: str | Geometry = "spherical", mixed_precision: bool = False,
                 corr: CorrMode = "auto") -> None:
        super().__init__()
        if not isinstance(mixed_precision, bool):
            raise InputTypeError(f"mixed_precision must be True or False, got {mixed_precision!r}")
        self.mixed_precision = bool(mixed_precision)
        self.corr: CorrMode = check_corr_mode(corr)
        self.geometry = resolve_geometry(geometry, official=type(self).official_geometry)

    # ------------------------------------------------------------------ geometry
    def set_geometry(self, geometry: str | Geometry) -> None:
        """Switch to another geometry (`"spherical"`, `"official"` or an instance); parameters unchanged."""
        self.geometry = resolve_geometry(geometry, official=type(self).official_geometry)
        self._geometry_changed()
        set_circular(self, self.geometry.circular)

    def _geometry_changed(self) -> None:
        """Hook for what depends on the geometry (called before the padding switch)."""

    def freeze_bn(self) -> None:
        """Put every BatchNorm in eval mode (as the official fine-tuning does)."""
        for m in self.modules():
            if isinstance(m, (nn.BatchNorm2d, nn.SyncBatchNorm)):
                m.eval()

    # ------------------------------------------------------------------ checks
    def _check_inputs(self, image1: object, image2: object, iters: object, init_flow: object) -> None:
        self.geometry.check_pair(image1, image2)
        if isinstance(iters, bool) or not isinstance(iters, int) or iters < 1:
            raise InputError(f"iters must be a positive int, got {iters!r}")
        if init_flow is not None:
            B, _, H, W = image1.shape  # type: ignore[attr-defined]
            if not isinstance(init_flow, torch.Tensor) or not init_flow.is_floating_point():
                raise InputTypeError(f"init_flow must be a floating torch.Tensor, got {type(init_flow).__name__}")
            if tuple(init_flow.shape) != (B, 2, H // 8, W // 8):
                raise InputError(f"init_flow must have shape {(B, 2, H // 8, W // 8)}, got {tuple(init_flow.shape)}")

    @staticmethod
    def _check_upsample(upsample: str) -> None:
        if upsample not in UPSAMPLE:
            raise InputError(f"upsample must be one of {UPSAMPLE}, got {upsample!r}")

    # ------------------------------------------------------------------ shared steps of the forwards
    @staticmethod
    def _normalize(image: torch.Tensor) -> torch.Tensor:
        """Images in 0..255 → float32 in `[-1, 1]` (what the encoders read)."""
        return (2 * (image.float() / 255.0) - 1.0).contiguous()

    def _split_context(self, cnet_out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The context encoder's output → `(tanh(hidden state), relu(context features))`."""
        net, inp = torch.split(cnet_out, [self.hidden_dim, self.context_dim], dim=1)
        return torch.tanh(net), torch.relu(inp)

    def _encode(self, encoder: nn.Module, images: list[torch.Tensor], one_by_one: bool) -> tuple[torch.Tensor, ...]:
        """`encoder(images)` as one batch, or (`one_by_one`, in eval mode) one image at a time.

        One at a time bounds the encoders' activations, the largest tensors of a forward once the
        cost volumes are on demand (64 channels at half resolution): the same results, since
        instance norm and eval-mode batch norm act on each image alone. In training mode the batch
        norm's statistics span the batch, so the images always go together.
        """
        if one_by_one and not self.training:
            return tuple(encoder(im) for im in images)
        return tuple(encoder(images))

    # ------------------------------------------------------------------ the interface
    @abstractmethod
    def forward_all(self, image1: torch.Tensor, image2: torch.Tensor, iters: int = 12,
                    init_flow: torch.Tensor | None = None, *, upsample: str = "all") -> FlowOutput:
        """Run the model and return every prediction (`FlowOutput`)."""

    def forward(
        self,
        image1: torch.Tensor,
        image2: torch.Tensor,
        iters: int = 12,
        init_flow: torch.Tensor | None = None,
        test_mode: bool = False,
    ) -> Any:
        """The official call: images `(B, 3, H, W)` in 0..255, `iters` refinements, optional `init_flow`.

        Planar models return the list of `iters` upsampled flows `(B, 2, H, W)`, or with
        `test_mode=True` `(flow_low, flow_up)` of the last iteration (RAFT's convention).
        Dual-view models return `(flows_primitive, flows_orthogonal)`, or with `test_mode=True`
        the last primitive flow (PriOr's). In test mode only the last iteration is upsampled.
        """
        out = self.forward_all(image1, image2, iters, init_flow, upsample="last" if test_mode else "all")
        if self.dual_view:
            return out.flows_primitive[-1] if test_mode else (out.flows_primitive, out.flows_orthogonal)
        return (out.low_primitive[-1], out.flows_primitive[-1]) if test_mode else out.flows_primitive

    def loss(
        self,
        outputs: Any,
        flow_gt: torch.Tensor,
        valid: torch.Tensor | None = None,
        *,
        gamma: float = 0.8,
        max_flow: float = 400.0,
        weighting: str = "area",
        flow_gt_orthogonal: torch.Tensor | None = None,
        valid_orthogonal: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """The training loss of `outputs = model(image1, image2, iters)` (`spherekit.flow.training.loss`).

        Planar models: `sequence_loss` of the flow list (the orthogonal arguments are unused).
        Dual-view models: `prior_sequence_loss` of both branches, the second view's ground truth
        taken from `flow_gt_orthogonal` / `valid_orthogonal` or converted with the model's geometry
        and view.
        """
        from ..training.loss import prior_sequence_loss, sequence_loss

        if not self.dual_view:
            return sequence_loss(outputs, flow_gt, valid, gamma, max_flow, weighting)
        preds_a, preds_b = outputs
        return prior_sequence_loss(preds_a, preds_b, flow_gt, valid, flow_gt_orthogonal, valid_orthogonal,
                                   gamma=gamma, max_flow=max_flow, weighting=weighting, geometry=self.geometry,
                                   view=self.view)

    def orthogonal_ground_truth(self, flow_gt: torch.Tensor,
                                valid: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The ground truth of the second view (dual-view models only)."""
        raise InputError(f"{type(self).__name__} is not a dual-view model: it has no second view")
