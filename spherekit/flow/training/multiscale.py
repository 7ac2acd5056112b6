"""PWC-Net's multi-scale training loss: a weighted sum of the endpoint errors of its pyramid levels.

The official weights are 0.32, 0.08, 0.02, 0.01, 0.005 for levels 6 … 2 (coarse to fine; Sun et
al. 2018, NVlabs/PWC-Net). Each level's flow, upsampled to the ground truth's resolution (what
`PWCNet.forward_all` returns), is compared with the ground truth by its L2 endpoint error, the pixels
weighted as in `spherekit.flow.training.loss.sequence_loss` (`weighting`).
"""

from __future__ import annotations

import torch

from ...errors import InputError
from .loss import WEIGHTINGS, _check_batched_flow, _pixel_weights

__all__ = ["PWC_WEIGHTS", "multiscale_loss"]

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
