"""Flow estimation with a trained flow model, for panoramas of any size (`spherekit flow`).

[`estimate_flow`][spherekit.flow.inference.estimate_flow] brings the pair to a size the network accepts (multiples
of 8, at least the model's minimum) in one of two ways:

* `fit="resize"` (default for the spherical geometry): resample seamlessly to
  the nearest valid size (ERP pixel-centre scaling, columns wrap), so the input
  stays a full 360° × 180° panorama, and bring the flow back to the input size
  (components rescaled to input pixels);
* `fit="pad"` (default for the official geometry, like RAFT's `InputPadder`):
  pad to the next multiple of 8 — circularly in columns, across the poles in rows
  (the row beyond a pole is the same row shifted by W/2) — and crop the flow.
  Padding keeps every input pixel, but the padded image is no longer an exact
  panorama, which the spherical geometry assumes.
"""

from __future__ import annotations

import itertools

import torch

from ..errors import InputError
from ..sampling import pad_erp, sample_erp
from .geometry import resolve_geometry
from .geometry.base import Geometry
from .geometry.official import OfficialRAFTGeometry
from .models.base import FlowModel

__all__ = ["FITS", "estimate_flow", "model_device", "pad_erp_to_multiple", "resize_erp", "resize_flow", "valid_size"]

FITS = ("resize", "pad")


def _geometry(geometry: str | Geometry) -> Geometry:
    return resolve_geometry(geometry, official=OfficialRAFTGeometry)


def valid_size(H: int, W: int, geometry: str | Geometry) -> tuple[int, int]:
    """The nearest `(H', W')` a model accepts: multiples of 8, at least the geometry's `min_size` (64 or 128)."""
    m = _geometry(geometry).min_size
    return max(m, 8 * max(1, int(H / 8 + 0.5))), max(m, 8 * max(1, int(W / 8 + 0.5)))  # halves round up


def _grid(Ho: int, Wo: int, H: int, W: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    yy, xx = torch.meshgrid(torch.arange(Ho, dtype=torch.float32, device=device),
                            torch.arange(Wo, dtype=torch.float32, device=device), indexing="ij")
    return (xx + 0.5) * (W / Wo) - 0.5, (yy + 0.5) * (H / Ho) - 0.5


def resize_erp(image: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Resize ERP maps `(B, C, H, W)` to `size` bilinearly (same longitudes/latitudes, seam wrap, pole rule)."""
    H, W = image.shape[-2:]
    if (H, W) == tuple(size):
        return image
    x, y = _grid(size[0], size[1], H, W, image.device)
    return sample_erp(image, x, y)


def pad_erp_to_multiple(image: torch.Tensor, multiple: int = 8) -> tuple[torch.Tensor, tuple[int, int]]:
    """Pad `(B, C, H, W)` to multiples of `multiple`: columns circularly, rows across the poles (`pad_erp`).

    Returns:
        The padded tensor and the `(top, left)` offsets of the original image in it.
    """
    H, W = image.shape[-2:]
    Hp, Wp = -(-H // multiple) * multiple, -(-W // multiple) * multiple
    top, left = (Hp - H) // 2, (Wp - W) // 2
    return pad_erp(image, (left, Wp - W - left, top, Hp - H - top)), (top, left)


def resize_flow(flow: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Resize a flow `(B, 2, H, W)` to `size`: resampled (rows clamped at the poles) and rescaled to new pixels."""
    H, W = flow.shape[-2:]
    if (H, W) == tuple(size):
        return flow
    x, y = _grid(size[0], size[1], H, W, flow.device)
    out = sample_erp(flow, x, y.clamp(0, H - 1))
    scale = torch.tensor([size[1] / W, size[0] / H], dtype=out.dtype, device=out.device).view(1, 2, 1, 1)
    return out * scale


def model_device(model: torch.nn.Module) -> torch.device:
    """The device of a model's first parameter or buffer; the CPU for a model with neither (weight-free)."""
    first = next(itertools.chain(model.parameters(), model.buffers()), None)
    return torch.device("cpu") if first is None else first.device


@torch.no_grad()
def estimate_flow(
    model: FlowModel,
    image1: torch.Tensor,
    image2: torch.Tensor,
    iters: int = 12,
    orthogonal: bool = False,
    fit: str | None = None,
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """Estimate the flow from `image1` to `image2` (ERP, values 0..255) at the input size.

    Args:
        model: a `FlowModel` (e.g. `get_model("prior-raft")`; run in eval mode, restored afterwards).
        image1: first frame, `(3, H, W)` or `(B, 3, H, W)` tensor (any size, any real dtype).
        image2: second frame, same shape.
        iters: refinement iterations.
        orthogonal: also return a dual-view model's second-branch flow (view-B pixels).
        fit: `"resize"` or `"pad"` (see the module docstring); default `"resize"` for the
            spherical geometry and `"pad"` for the official one. `"pad"` falls back to
            `"resize"` below the model's minimum size.

    Returns:
        The primitive flow `([B,] 2, H, W)` in input pixels, or `(primitive, orthogonal)`.
    """
    single = image1.dim() == 3
    if single:
        image1, image2 = image1[None], image2[None]
    if image1.dim() != 4 or image1.shape[1] != 3 or image1.shape != image2.shape:
        raise InputError(f"images must both be (3, H, W) or (B, 3, H, W) with equal shapes, got "
                         f"{tuple(image1.shape)} and {tuple(image2.shape)}")
    if orthogonal and not getattr(model, "dual_view", False):
        raise InputError(f"orthogonal=True needs a dual-view model (e.g. prior-raft), got {type(model).__name__}")
    device = model_device(model)
    image1, image2 = image1.to(device).float(), image2.to(device).float()
    H, W = image1.shape[-2:]
    geometry = model.geometry
    if fit is None:
        fit = "resize" if geometry.name == "spherical" else "pad"
    if fit not in FITS:
        raise InputError(f"fit must be one of {FITS}, got {fit!r}")
    m = geometry.min_size
    if fit == "pad" and (-(-H // 8) * 8 < m or -(-W // 8) * 8 < m):
        fit = "resize"
    size = valid_size(H, W, geometry)
    was_training = model.training
    model.eval()
    try:
        if fit == "pad":
            (a, (top, left)), (b, _) = pad_erp_to_multiple(image1), pad_erp_to_multiple(image2)
        else:
            a, b = resize_erp(image1, size), resize_erp(image2, size)
        out = model.forward_all(a, b, iters=iters, upsample="last")
        flows = [out.flows_primitive[-1]] + ([out.flows_orthogonal[-1]] if orthogonal else [])
    finally:
        model.train(was_training)
    if fit == "pad":
        flows = [f[..., top:top + H, left:left + W] for f in flows]
    else:
        flows = [resize_flow(f, (H, W)) for f in flows]
    if single:
        flows = [f[0] for f in flows]
    if orthogonal:
        return flows[0], flows[1]
    return flows[0]


