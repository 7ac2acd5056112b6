"""Cyclic flow estimation (CFE, PanoFlow): a planar flow model run twice around the ERP seam, fused.

A planar network sees an ERP panorama as a flat image with two borders, the seam at longitude
±180°. A point that moves across the seam leaves the image on one side and comes back on the
other: the planar network cannot match it. PanoFlow's cyclic flow estimation (Shi et al., T-ITS
2023; `MasterHow/PanoFlow`) estimates the flow twice, on the pair as given and on the pair turned
by half a panorama (both frames rolled by `W // 2` columns, so the seam lies in the middle of the
image and motion across it is ordinary, small motion), and fuses the two estimates. Rolling the
columns is an exact yaw of an ERP image, so the flow of the rolled pair, rolled back, is the flow
of the original pair.

Two fusions (`FUSIONS`):

* `"center"` (default): each pixel takes the estimate of the arrangement in which it lies farther
  from the image's left and right borders, i.e. the central half of each (ties: the original).
  A motion shorter than a quarter of the width never crosses a border of the estimate it is read
  from.
* `"min"`: PanoFlow's code (`validate_*_cfe` of `opticalflow/api/evaluate.py`): the element-wise
  (signed, per component) minimum of the two estimates, then the two columns at the borders of the
  turned arrangement (`W // 2 - 1` and `W // 2`) copied from their inner neighbours.

Non-finite values: a pixel of the result is NaN where the estimate it is read from is NaN
(`"center"`), or where either is NaN (`"min"`, `torch.minimum` propagates NaN; the copied border
columns take their neighbour's value). The wrapper adds no NaN of its own.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from ..errors import InputError, InputTypeError

__all__ = ["FUSIONS", "cyclic_flow", "fuse_cyclic", "half_turn"]

FUSIONS = ("center", "min")
"""the fusions of `fuse_cyclic`: `"center"` (spherekit's default) and `"min"` (PanoFlow's code)"""


def _check_tensor(x: object, name: str, channels: int | None = None) -> torch.Tensor:
    if not isinstance(x, torch.Tensor):
        raise InputTypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.dim() != 4:
        raise InputError(f"{name} must have shape (B, C, H, W), got {tuple(x.shape)}")
    if channels is not None and x.shape[1] != channels:
        raise InputError(f"{name} must have {channels} channels (B, {channels}, H, W), got {tuple(x.shape)}")
    if x.shape[-1] < 4:
        raise InputError(f"{name} must be at least 4 columns wide for a half turn, got width {x.shape[-1]}")
    return x


def half_turn(x: torch.Tensor) -> torch.Tensor:
    """Roll `(..., W)` by `W // 2` columns: column `m` moves to `(m + W // 2) mod W` (a yaw of 180° for even `W`).

    Args:
        x: a tensor whose last axis is the ERP width.

    Returns:
        The rolled tensor, same shape.
    """
    return torch.roll(x, x.shape[-1] // 2, dims=-1)


def _turn_back(x: torch.Tensor) -> torch.Tensor:
    return torch.roll(x, -(x.shape[-1] // 2), dims=-1)


def _border_distance(W: int, shift: int, device: torch.device) -> torch.Tensor:
    """Distance (columns) of each original column's centre from the borders after rolling by `shift`."""
    m = (torch.arange(W, device=device) + shift) % W
    c = m.to(torch.float64) + 0.5
    return torch.minimum(c, W - c)


def fuse_cyclic(flow: torch.Tensor, flow_turned: torch.Tensor, fusion: str = "center") -> torch.Tensor:
    """Fuse the flow of a pair and the flow of the same pair turned by `half_turn` (see the module docstring).

    Args:
        flow: `(B, 2, H, W)` the estimate on the pair as given (pixels).
        flow_turned: `(B, 2, H, W)` the estimate on the pair with both frames `half_turn`-ed, in the
            turned frame's columns (it is turned back here).
        fusion: one of `FUSIONS`.

    Returns:
        `(B, 2, H, W)` the fused flow, in the original columns; differentiable in both inputs.

    Raises:
        TypeError: not tensors.
        ValueError: wrong shapes, different shapes, unknown `fusion`.

    Examples:
        >>> import torch
        >>> a = torch.zeros(1, 2, 2, 8)
        >>> fuse_cyclic(a, a + 1.0)[0, 0, 0].tolist()  # columns 2..5 from `a`, the rest turned back
        [1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0]
    """
    _check_tensor(flow, "flow", 2)
    _check_tensor(flow_turned, "flow_turned", 2)
    if flow.shape != flow_turned.shape:
        raise InputError(f"flow and flow_turned must have the same shape, got {tuple(flow.shape)} and "
                         f"{tuple(flow_turned.shape)}")
    if fusion not in FUSIONS:
        raise InputError(f"fusion must be one of {FUSIONS}, got {fusion!r}")
    back = _turn_back(flow_turned)
    W = flow.shape[-1]
    if fusion == "center":
        keep = _border_distance(W, 0, flow.device) >= _border_distance(W, W // 2, flow.device)
        return torch.where(keep, flow, back)
    fused = torch.minimum(flow, back)
    s = W // 2
    cols = list(range(W))
    cols[s], cols[s - 1] = s + 1, s - 2
    return fused[..., cols]


def cyclic_flow(
    estimate: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    image1: torch.Tensor,
    image2: torch.Tensor,
    *,
    fusion: str = "center",
) -> torch.Tensor:
    """Cyclic flow estimation: `estimate` on the pair and on the pair turned by half a panorama, fused.

    Both arrangements go through `estimate` as one batch of `2 B` pairs.

    Args:
        estimate: any flow estimator `(image1, image2) -> (B, 2, H, W)` flow in pixels from frames
            `(B, C, H, W)` (e.g. `lambda a, b: model(a, b, iters=12, test_mode=True)[1]`).
        image1: `(B, C, H, W)` first ERP frames (any value range `estimate` expects).
        image2: `(B, C, H, W)` second ERP frames.
        fusion: one of `FUSIONS` (`"center"`: spherekit's; `"min"`: PanoFlow's code).

    Returns:
        `(B, 2, H, W)` the fused flow (pixels), differentiable wherever `estimate` is.

    Raises:
        TypeError: `estimate` not callable, frames or its output not tensors.
        ValueError: frames of different or wrong shapes, narrower than 4 columns; an output of the
            wrong shape; unknown `fusion`.

    Examples:
        >>> import torch
        >>> im = torch.rand(1, 3, 8, 16)
        >>> zero = lambda a, b: torch.zeros(a.shape[0], 2, *a.shape[-2:])
        >>> tuple(cyclic_flow(zero, im, im).shape)
        (1, 2, 8, 16)
    """
    if not callable(estimate):
        raise InputTypeError(f"estimate must be a callable (image1, image2) -> flow, got {type(estimate).__name__}")
    _check_tensor(image1, "image1")
    _check_tensor(image2, "image2")
    if image1.shape != image2.shape:
        raise InputError(f"image1 and image2 must have the same shape, got {tuple(image1.shape)} and "
                         f"{tuple(image2.shape)}")
    if fusion not in FUSIONS:
        raise InputError(f"fusion must be one of {FUSIONS}, got {fusion!r}")
    B, _, H, W = image1.shape
    out = estimate(torch.cat([image1, half_turn(image1)]), torch.cat([image2, half_turn(image2)]))
    if not isinstance(out, torch.Tensor):
        raise InputTypeError(f"estimate must return a torch.Tensor, got {type(out).__name__}")
    if tuple(out.shape) != (2 * B, 2, H, W):
        raise InputError(f"estimate must return flows of shape {(2 * B, 2, H, W)} for {2 * B} pairs, got "
                         f"{tuple(out.shape)}")
    return fuse_cyclic(out[:B], out[B:], fusion)
