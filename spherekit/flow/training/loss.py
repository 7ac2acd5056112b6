"""Training losses: PriOr-RAFT's area-weighted sequence L1 on both branches (paper Eq. 17–18), PWC-Net's multi-scale loss.

Per iteration `i` of `N` the L1 flow error `|du| + |dv|` (pixels) is
weighted per pixel and the iterations by `gamma ** (N - i - 1)`. Pixel
weights (`weighting`):

* `"area"` (spherekit): each pixel's solid angle (`spherekit.pixel_weights`),
  normalised to sum 1 over the *valid* pixels of each image; the loss is the
  batch mean (so it is an area-weighted mean error per image, independent of
  batch size and of the number of valid pixels);
* `"official"`: the same weights normalised to sum 1 over the whole image (they
  equal the official `cos(latitude)` mask to float32 rounding), invalid pixels
  dropped without renormalising, summed over the batch (the official
  `uniform_loss`);
* `"uniform"`: RAFT's plain mean over all valid pixels and both components.

Pixels are valid where `valid >= 0.5` and `|flow_gt| < max_flow`.
"""

from __future__ import annotations

from typing import Any

import torch

from ..._array import check_flow
from ..._cache import LRUCache
from ...area import pixel_weights
from ...errors import InputError, InputTypeError
from ..geometry import resolve_geometry
from ..geometry.base import Geometry
from ..geometry.official import OfficialPriorGeometry

__all__ = ["sequence_loss", "prior_sequence_loss", "orthogonal_ground_truth", "WEIGHTINGS", "PWC_WEIGHTS",
           "multiscale_loss"]

WEIGHTINGS = ("area", "official", "uniform")

#: pixel weights per size, device and dtype
_WEIGHTS: LRUCache[torch.Tensor] = LRUCache(8)


def _pixel_weights(H: int, W: int, like: torch.Tensor) -> torch.Tensor:
    key = (H, W, str(like.device), like.dtype)
    return _WEIGHTS.get(key, lambda: pixel_weights(H, W, like=like, dtype=like.dtype))


def _check_batched_flow(t: object, name: str) -> torch.Tensor:
    """`t` by the flow rule of `spherekit._array.check_flow`, narrowed to what a loss needs.

    A loss argument must also be a floating torch tensor with exactly one batch dimension,
    `(B, 2, H, W)`: predictions carry the autograd graph (an integer or numpy prediction is a
    bug, not data to convert), and the loss weighs and averages over `B`.
    """
    if not isinstance(t, torch.Tensor) or not t.is_floating_point():
        raise InputTypeError(f"{name} must be a floating torch.Tensor (B, 2, H, W), got {type(t).__name__}"
                        + (f" of dtype {t.dtype}" if isinstance(t, torch.Tensor) else ""))
    if t.dim() != 4:
        raise InputError(f"{name} must have shape (B, 2, H, W), got {tuple(t.shape)}")
    return check_flow(t, name)


def _check_loss_inputs(flow_preds: list[torch.Tensor], flow_gt: object, valid: torch.Tensor | None,
                       weighting: str) -> tuple[torch.Tensor, torch.Tensor]:
    """The checked ground truth and the `valid` mask (all ones if `None`) of a loss's arguments."""
    flow_gt = _check_batched_flow(flow_gt, "flow_gt")
    for i, p in enumerate(flow_preds):
        if _check_batched_flow(p, f"flow_preds[{i}]").shape != flow_gt.shape:
            raise InputError(f"flow_preds[{i}] has shape {tuple(p.shape)}, flow_gt {tuple(flow_gt.shape)}")
    if weighting not in WEIGHTINGS:
        raise InputError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
    B, _, H, W = flow_gt.shape
    if valid is None:
        valid = torch.ones(B, H, W, device=flow_gt.device)
    if tuple(valid.shape) != (B, H, W):
        raise InputError(f"valid must have shape {(B, H, W)}, got {tuple(valid.shape)}")
    return flow_gt, valid


def sequence_loss(
    flow_preds: list[torch.Tensor],
    flow_gt: torch.Tensor,
    valid: torch.Tensor | None = None,
    gamma: float = 0.8,
    max_flow: float = 400.0,
    weighting: str = "area",
) -> tuple[torch.Tensor, dict[str, float]]:
    """Exponentially weighted L1 over the iterations of one branch.

    Args:
        flow_preds: per-iteration predictions, each `(B, 2, H, W)` (pixels).
        flow_gt: `(B, 2, H, W)` ground truth in the same view.
        valid: `(B, H, W)` mask (`>= 0.5` valid); all valid if `None`.
        gamma: iteration decay (later iterations weigh more).
        max_flow: ground-truth magnitudes at or above this are ignored (pixels).
        weighting: `"area"`, `"official"` or `"uniform"` (module docstring).

    Returns:
        `(loss, metrics)`: scalar tensor, and `epe` / `1px` / `3px` / `5px` of
        the last prediction over valid pixels (unweighted, like the official code).

    Examples:
        >>> import torch
        >>> gt = torch.zeros(2, 2, 8, 16)
        >>> loss, m = sequence_loss([gt + 1.0, gt + 0.5], gt, weighting="area")
        >>> round(loss.item(), 4), round(m["epe"], 4)   # loss = 0.8 * 2 + 1.0 * 1
        (2.6, 0.7071)
    """
    if not flow_preds:
        raise InputError("flow_preds must hold at least one prediction")
    flow_gt, valid = _check_loss_inputs(flow_preds, flow_gt, valid, weighting)
    B, _, H, W = flow_gt.shape
    mag = torch.sum(flow_gt**2, dim=1).sqrt()
    mask = ((valid >= 0.5) & (mag < max_flow)).to(flow_gt.dtype)
    if weighting == "uniform":
        wm = mask
    else:
        wm = mask * _pixel_weights(H, W, flow_gt)
        if weighting == "area":
            wm = wm / wm.sum(dim=(1, 2), keepdim=True).clamp_min(torch.finfo(wm.dtype).tiny)
    n = len(flow_preds)
    loss = flow_gt.new_zeros(())
    for i, pred in enumerate(flow_preds):
        l1 = (pred - flow_gt).abs()
        if weighting == "uniform":
            term = (wm[:, None] * l1).mean()
        elif weighting == "area":
            term = (wm * l1.sum(1)).sum() / B
        else:
            term = (wm * l1.sum(1)).sum()
        loss = loss + gamma ** (n - i - 1) * term
    with torch.no_grad():
        epe = torch.sum((flow_preds[-1] - flow_gt) ** 2, dim=1).sqrt()[mask > 0]
        metrics = {
            "epe": epe.mean().item() if epe.numel() else float("nan"),
            "1px": (epe < 1).float().mean().item() if epe.numel() else float("nan"),
            "3px": (epe < 3).float().mean().item() if epe.numel() else float("nan"),
            "5px": (epe < 5).float().mean().item() if epe.numel() else float("nan"),
        }
    return loss, metrics


def orthogonal_ground_truth(
    flow_gt: torch.Tensor, valid: torch.Tensor | None = None, geometry: str | Geometry = "spherical",
    view: Any = "x90",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Ground truth of a dual-view model's second branch: the primitive flow expressed in view B.

    Args:
        flow_gt: `(B, 2, H, W)` primitive-view flow (pixels).
        valid: `(B, H, W)` primitive-view mask, or `None`.
        geometry: `"spherical"`: exact conversion (`spherekit.convert_flow`); valid where the
            rotated mask is (bilinearly) fully valid. `"official"`: the official `flo_A2B` and
            `valid_B = |du|, |dv| < 1000` (the primitive mask is ignored, as there). Or a `Geometry`.
        view: the second view (`"x90"`, `"x45"`, `"y90"` or a `(3, 3)` rotation).

    Returns:
        `(flow_gt_B, valid_B)`, `(B, 2, H, W)` and `(B, H, W)` float.
    """
    flow_gt = _check_batched_flow(flow_gt, "flow_gt")
    g = resolve_geometry(geometry, official=OfficialPriorGeometry)
    return g.second_view_ground_truth(flow_gt, valid, g.check_view(view))


def prior_sequence_loss(
    preds_primitive: list[torch.Tensor],
    preds_orthogonal: list[torch.Tensor],
    flow_gt: torch.Tensor,
    valid: torch.Tensor | None = None,
    flow_gt_orthogonal: torch.Tensor | None = None,
    valid_orthogonal: torch.Tensor | None = None,
    gamma: float = 0.8,
    max_flow: float = 400.0,
    weighting: str = "area",
    geometry: str | Geometry = "spherical",
    view: Any = "x90",
) -> tuple[torch.Tensor, dict[str, float]]:
    """PriOr-RAFT's loss: [`sequence_loss`][spherekit.flow.training.loss.sequence_loss] of both branches, summed (metrics
    prefixed `A-` / `B-`).

    The orthogonal ground truth and mask are derived with
    [`orthogonal_ground_truth`][spherekit.flow.training.loss.orthogonal_ground_truth] (`geometry`, `view`) unless given.

    Returns:
        `(loss, metrics)`: the summed scalar loss and the metrics of both branches by name.
    """
    if flow_gt_orthogonal is None:
        with torch.no_grad():
            flow_gt_orthogonal, vb = orthogonal_ground_truth(flow_gt, valid, geometry, view)
        if valid_orthogonal is None:
            valid_orthogonal = vb
    loss_a, m_a = sequence_loss(preds_primitive, flow_gt, valid, gamma, max_flow, weighting)
    loss_b, m_b = sequence_loss(preds_orthogonal, flow_gt_orthogonal, valid_orthogonal, gamma, max_flow, weighting)
    metrics = {**{f"A-{k}": v for k, v in m_a.items()}, **{f"B-{k}": v for k, v in m_b.items()}}
    return loss_a + loss_b, metrics


# ---------------------------------------------------------------------------------------- PWC-Net
PWC_WEIGHTS = (0.32, 0.08, 0.02, 0.01, 0.005)
"""PWC-Net's level weights, coarse (level 6) to fine (level 2)"""


def multiscale_loss(flow_preds: list[torch.Tensor], flow_gt: torch.Tensor, valid: torch.Tensor | None = None, *,
                    weights: tuple[float, ...] = PWC_WEIGHTS, max_flow: float = 400.0,
                    weighting: str = "area") -> tuple[torch.Tensor, dict[str, float]]:
    """`Σ_l weights[l] · EPE(flow_preds[l])`, each EPE an (area-)weighted mean over the valid pixels.

    Args:
        flow_preds: the levels' flows coarse to fine, each `(B, 2, H, W)` in pixels (as many as
            `weights`).
        flow_gt: `(B, 2, H, W)`.
        valid: `(B, H, W)` (`>= 0.5` valid); all valid if `None`.
        weights: one weight per prediction.
        max_flow: ground-truth magnitudes at or above this are ignored (pixels).
        weighting: `"area"`, `"official"` or `"uniform"` (as `sequence_loss`).

    Returns:
        `(loss, metrics)`: the scalar loss and `epe` / `1px` / `3px` / `5px` of the finest flow.

    Raises:
        ValueError: another number of predictions than weights, mismatched shapes, a bad `weighting`.

    Examples:
        >>> import torch
        >>> gt = torch.zeros(1, 2, 8, 16)
        >>> loss, m = multiscale_loss([gt + 1.0] * 5, gt, weighting="uniform")
        >>> round(loss.item(), 4), round(m["epe"], 4)   # 0.435 * sqrt(2)
        (0.6152, 1.4142)
    """
    if len(flow_preds) != len(weights):
        raise InputError(f"multiscale_loss needs one prediction per weight ({len(weights)}), got {len(flow_preds)}")
    flow_gt, valid = _check_loss_inputs(flow_preds, flow_gt, valid, weighting)
    B, _, H, W = flow_gt.shape
    mask = ((valid >= 0.5) & (flow_gt.square().sum(1).sqrt() < max_flow)).to(flow_gt.dtype)
    wm = mask if weighting == "uniform" else mask * _pixel_weights(H, W, flow_gt)
    if weighting != "official":
        wm = wm / wm.sum(dim=(1, 2), keepdim=True).clamp_min(torch.finfo(wm.dtype).tiny)
    loss = flow_gt.new_zeros(())
    for w, pred in zip(weights, flow_preds, strict=True):
        epe = (pred - flow_gt).square().sum(1).add(torch.finfo(pred.dtype).tiny).sqrt()
        term = (wm * epe).sum() / (B if weighting != "official" else 1)
        loss = loss + w * term
    with torch.no_grad():
        epe = torch.sum((flow_preds[-1] - flow_gt) ** 2, dim=1).sqrt()[mask > 0]
        metrics = {k: float("nan") for k in ("epe", "1px", "3px", "5px")}
        if epe.numel():
            metrics = {"epe": epe.mean().item(), "1px": (epe < 1).float().mean().item(),
                       "3px": (epe < 3).float().mean().item(), "5px": (epe < 5).float().mean().item()}
    return loss, metrics
