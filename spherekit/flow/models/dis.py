"""OpenCV's DIS optical flow on panoramas, weight-free: `"tanimg-dis"` (tangent images) and `"erp-dis"`.

DIS (Dense Inverse Search, Kroeger et al., ECCV 2016) is a planar, training-free flow method;
OpenCV implements it (`cv2.DISOpticalFlow_create`). Two registered models run it on ERP
panoramas:

* `"tanimg-dis"` (`TanImgDIS`): DIS on the 80 tangent images of a level-1 icosahedron through
  `planar_on_sphere` (the PriOr-Flow paper's "TanImg-DIS"), the views' flows merged on the
  sphere: no seam, no stretched poles;
* `"erp-dis"` (`ERPDIS`): DIS on the panorama itself, its columns padded with the other side's
  (wrap-around) so that motion across the ±180° seam is seen; rows are not wrapped.

Both are `FlowModel`s without parameters: `estimate_flow`, `evaluate` and `spherekit flow /
evaluate` take them; `train` refuses them (`learned = False`: there is nothing to train or load).
`DISPlanarModel` is the planar model itself (any `(n, C, h, w)` pairs, numpy or torch), for
`planar_on_sphere` on other views.

Grey levels: DIS reads 8-bit grey images. Images in 0..255 are clipped to `[0, 255]` and rounded
to 8 bits; three channels (RGB) become `Y = 0.299 R + 0.587 G + 0.114 B` as OpenCV's
`cv2.cvtColor(..., cv2.COLOR_RGB2GRAY)` computes it (ITU-R BT.601 weights, fixed-point, rounded);
one channel is used as it is. NaN pixels are read as 0 and their flow is NaN: the output is NaN
wherever either frame has a NaN in any channel (for `tanimg-dis`, wherever a view pixel that
reaches the ERP pixel is NaN: the NaN pixels and their interpolation neighbours).

OpenCV is an optional dependency (`pip install "spherekit[dis]"`): building a DIS model without it raises
a one-line `ImportError` that names the extra.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import Any, ClassVar

import numpy as np
import torch

from ..._array import is_torch
from ...errors import InputError, InputTypeError
from ...flowfields import wrap_flow
from ...projections import TangentImages
from ...projections.merge import check_merge, view_tiles
from ..geometry.base import Geometry
from .base import FlowModel, FlowOutput
from .planar_on_sphere import planar_on_sphere
from .registry import register_model

__all__ = ["PRESETS", "DISPlanarModel", "ERPDIS", "TanImgDIS", "dis_grey", "tangent_views_for"]

PRESETS = ("ultrafast", "fast", "medium")
"""OpenCV's DIS presets (`cv2.DISOPTICAL_FLOW_PRESET_*`), fastest first."""

INSTALL = 'OpenCV\'s DIS optical flow needs OpenCV: pip install "spherekit[dis]"'

#: the tangent images' pixel density relative to the ERP equator's (`tangent_views_for`)
VIEW_DENSITY = 1.2
TANGENT_LEVEL = 1
TANGENT_FOV_DEG = 75.0
MIN_VIEW_SIZE = 32


def _cv2() -> Any:
    """The `cv2` module, or a one-line `ImportError` naming the extra to install."""
    try:
        import cv2
    except ImportError as exc:
        raise ImportError(INSTALL) from exc
    return cv2


def _check_preset(preset: Any) -> str:
    if preset not in PRESETS:
        raise InputError(f"preset must be one of {PRESETS}, got {preset!r}")
    return str(preset)


def dis_grey(images: np.ndarray) -> np.ndarray:
    """8-bit grey images `(n, h, w)` of images `(n, C, h, w)` in 0..255 (C = 1 or 3), as DIS reads them.

    Values are clipped to `[0, 255]` and rounded; RGB becomes `0.299 R + 0.587 G + 0.114 B` by
    `cv2.cvtColor(COLOR_RGB2GRAY)`; NaN is read as 0.

    Args:
        images: `(n, C, h, w)` real numpy array, C = 1 (grey) or 3 (RGB).

    Returns:
        `(n, h, w)` uint8, C-contiguous.

    Raises:
        ValueError: another shape or channel count.
        ImportError: OpenCV is not installed.
    """
    if images.ndim != 4 or images.shape[1] not in (1, 3):
        raise InputError(f"images must have shape (n, 1 or 3, h, w), got shape {tuple(images.shape)}")
    cv2 = _cv2()
    u8 = np.round(np.clip(np.nan_to_num(np.asarray(images, np.float32), nan=0.0), 0.0, 255.0)).astype(np.uint8)
    if images.shape[1] == 1:
        return np.ascontiguousarray(u8[:, 0])
    return np.stack([cv2.cvtColor(np.ascontiguousarray(np.moveaxis(x, 0, -1)), cv2.COLOR_RGB2GRAY) for x in u8])


class DISPlanarModel:
    """OpenCV's DIS as a planar model `f(image1, image2) -> flow` (see `spherekit.flow.models.adapters`).

    Images `(n, C, h, w)` in 0..255 (C = 1 or 3; numpy or torch, any device); returns their
    flow `(n, 2, h, w)` float32 in pixels (x right, y down), of the images' array type and
    device, NaN where either image has a NaN. Not differentiable (the flow is computed by OpenCV).

    Args:
        preset: `"medium"` (default), `"fast"` or `"ultrafast"` (OpenCV's presets).

    Raises:
        ImportError: OpenCV is not installed (the message names `pip install "spherekit[dis]"`).
    """

    def __init__(self, preset: str = "medium") -> None:
        self.preset = _check_preset(preset)
        _cv2()  # a missing OpenCV fails here, before any view is rendered

    def check_size(self, h: int, w: int) -> None:
        """Raise `ValueError` for views smaller than DIS's coarsest patch (8 px)."""
        if h < 8 or w < 8:
            raise InputError(f"DIS needs images of at least 8 x 8 px, got {h}x{w}")

    def flow_numpy(self, image1: np.ndarray, image2: np.ndarray) -> np.ndarray:
        """The flow `(n, 2, h, w)` float32 of numpy image pairs `(n, C, h, w)`."""
        if image1.shape != image2.shape:
            raise InputError(f"image1 and image2 must have one shape, got {image1.shape} and {image2.shape}")
        cv2 = _cv2()
        dis = cv2.DISOpticalFlow_create(getattr(cv2, f"DISOPTICAL_FLOW_PRESET_{self.preset.upper()}"))
        a, b = dis_grey(image1), dis_grey(image2)
        flow = np.stack([np.moveaxis(dis.calc(x, y, None), -1, 0) for x, y in zip(a, b, strict=True)])
        flow = flow.astype(np.float32, copy=False)
        nan = np.isnan(image1).any(axis=1) | np.isnan(image2).any(axis=1)
        if nan.any():
            flow[np.broadcast_to(nan[:, None], flow.shape)] = np.nan
        return flow

    def __call__(self, image1: Any, image2: Any) -> Any:
        if is_torch(image1):
            flow = self.flow_numpy(image1.detach().float().cpu().numpy(), image2.detach().float().cpu().numpy())
            return torch.from_numpy(flow).to(image1.device)
        if not isinstance(image1, np.ndarray) or not isinstance(image2, np.ndarray):
            raise InputTypeError(f"images must be numpy arrays or torch tensors, got {type(image1).__name__} "
                                 f"and {type(image2).__name__}")
        return self.flow_numpy(image1, image2)


def tangent_views_for(W: int) -> TangentImages:
    """The default views of `TanImgDIS` for panoramas `W` columns wide: the 80 level-1 tangent images.

    Each view spans `TANGENT_FOV_DEG` (75°: wide enough that DIS keeps the content of a motion of
    several degrees inside the view) with `VIEW_DENSITY` (1.2) times the ERP equator's pixel
    density at its centre, at least 32 px: `S = round(1.2 · 2 tan(37.5°) · W / 2π)` (150 px for
    W = 512, 600 px for W = 2048).
    """
    S = round(VIEW_DENSITY * 2.0 * math.tan(math.radians(TANGENT_FOV_DEG / 2)) * W / (2.0 * math.pi))
    return TangentImages(max(MIN_VIEW_SIZE, S), level=TANGENT_LEVEL, fov_deg=TANGENT_FOV_DEG)


def _spherical_only() -> Geometry:
    raise InputError("the DIS models have only geometry='spherical': DIS runs on the panorama's tangent images or on "
                     "the panorama wrapped around its seam, never on the official planar geometry")


class _DISModel(FlowModel):
    """The `FlowModel` side of the weight-free DIS models (no parameters, spherical geometry only)."""

    official_geometry = _spherical_only
    learned: ClassVar[bool] = False
    bytes_per_pixel: ClassVar[float] = 4_000.0
    """peak memory per panorama pixel of `spherekit flow` with this model, for the CLI's size check (measured:
    about 3.9 kB for tanimg-dis and 0.6 kB for erp-dis at 512 x 1024, the process's whole peak)"""

    def __init__(self, geometry: str | Geometry = "spherical", preset: str = "medium") -> None:
        super().__init__(geometry)
        if self.geometry.name != "spherical":
            _spherical_only()
        self.planar = DISPlanarModel(preset)

    @property
    def preset(self) -> str:
        """OpenCV's DIS preset."""
        return self.planar.preset

    @abstractmethod
    def _flow(self, image1: torch.Tensor, image2: torch.Tensor) -> torch.Tensor:
        """The flow `(B, 2, H, W)` of checked float32 ERP frames `(B, 3, H, W)`."""

    def forward_all(self, image1: torch.Tensor, image2: torch.Tensor, iters: int = 12,
                    init_flow: torch.Tensor | None = None, *, upsample: str = "all") -> FlowOutput:
        """The DIS flow of ERP images `(B, 3, H, W)` in 0..255 (`H`, `W` multiples of 8, at least 64).

        `iters` is checked and ignored (DIS has its own fixed iterations per preset); `init_flow`
        must be None. `flows_primitive` holds the one flow `(B, 2, H, W)` (ERP pixels, `du` in
        `[-W/2, W/2)`); `low_primitive` the flow averaged over 8 x 8 blocks, in 1/8-resolution pixels.
        """
        self._check_inputs(image1, image2, iters, init_flow)
        self._check_upsample(upsample)
        if init_flow is not None:
            raise InputError(f"{type(self).__name__} takes no init_flow (DIS starts from zero flow)")
        flow = self._flow(image1.float(), image2.float())
        return FlowOutput(flows_primitive=[flow], low_primitive=[torch.nn.functional.avg_pool2d(flow, 8) / 8.0])


@register_model("tanimg-dis", description="OpenCV DIS on 80 tangent images, flows merged on the sphere "
                                          "(weight-free; needs spherekit[dis])")
class TanImgDIS(_DISModel):
    """OpenCV's DIS on the tangent images of an icosahedron, merged on the sphere (PriOr-Flow's TanImg-DIS).

    Args:
        geometry: `"spherical"` (the only geometry).
        projection: the views (see `planar_on_sphere`); default (`None`): `tangent_views_for(W)`,
            the 80 level-1 tangent images of 75° sized to the panorama.
        merge: `"hann"` (default), `"uniform"` or `"nearest"` (`spherekit.projections.merge`).
        preset: OpenCV's DIS preset, `"medium"` (default), `"fast"` or `"ultrafast"`.
    """

    def __init__(self, geometry: str | Geometry = "spherical", projection: Any = None, merge: str = "hann",
                 preset: str = "medium") -> None:
        super().__init__(geometry, preset)
        self.views = None if projection is None else view_tiles(projection)
        self.merge = check_merge(merge)

    def _flow(self, image1: torch.Tensor, image2: torch.Tensor) -> torch.Tensor:
        views = tangent_views_for(image1.shape[-1]) if self.views is None else self.views
        a, b = (x.detach().cpu().numpy() for x in (image1, image2))  # numpy's merge kernels: faster than torch's
        flow, _ = planar_on_sphere(self.planar, a, b, views, merge=self.merge)
        return torch.from_numpy(flow).to(image1.device)


@register_model("erp-dis", description="OpenCV DIS on the panorama, columns wrapped around the seam "
                                       "(weight-free; needs spherekit[dis])")
class ERPDIS(_DISModel):
    """OpenCV's DIS on the ERP panorama itself, with wrap-around column padding (the planar baseline).

    The frames are padded on the left and right by `margin` columns taken from the other side,
    DIS runs on the padded pair and the flow is cropped back: motion across the ±180° seam is seen
    as in the middle. Rows are not wrapped (DIS treats the poles' rows as image borders).

    Args:
        geometry: `"spherical"` (the only geometry).
        margin: columns of wrap-around padding on each side; default (`None`): `W // 8` (45°).
        preset: OpenCV's DIS preset, `"medium"` (default), `"fast"` or `"ultrafast"`.
    """

    def __init__(self, geometry: str | Geometry = "spherical", margin: int | None = None,
                 preset: str = "medium") -> None:
        super().__init__(geometry, preset)
        if margin is not None and (isinstance(margin, bool) or not isinstance(margin, int) or margin < 0):
            raise InputError(f"margin must be None or an int >= 0, got {margin!r}")
        self.margin = margin

    bytes_per_pixel: ClassVar[float] = 700.0

    def _flow(self, image1: torch.Tensor, image2: torch.Tensor) -> torch.Tensor:
        W = image1.shape[-1]
        m = W // 8 if self.margin is None else self.margin
        if m > W:
            raise InputError(f"margin must be at most the panorama's width {W}, got {m}")
        a, b = (torch.cat([x[..., W - m:], x, x[..., :m]], dim=-1) if m else x for x in (image1, image2))
        return wrap_flow(self.planar(a, b)[..., m:m + W])  # du in the convention's [-W/2, W/2)
