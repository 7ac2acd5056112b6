"""Any planar flow model on a panorama: run it on the views of a projection and merge the flows on the sphere.

`planar_on_sphere(model, image1, image2, projection)` renders both ERP frames into the
views of `projection` (tangent images, a cubemap, or a list of perspective views), runs
the planar model on all view pairs at once (batched over views and images), turns every
view's flow into endpoint rays and merges the overlapping estimates into one ERP flow in
the primitive view (`spherekit.projections.merge`: weights falling off towards each view's
border, averaged on the sphere), with a mask of the pixels some view sees. This is the
"TanImg" baseline of the PriOr-Flow paper (a planar RAFT on tangent images) for any
planar model: `spherekit.flow.models.adapters` wraps spherekit's networks and torchvision's RAFT.

The registered models `"tanimg-raft"` and `"cubemap-raft"` (`TanImgRAFT`, `CubemapRAFT`)
are the same pipeline around a planar RAFT as `FlowModel`s, so that `estimate_flow`,
`evaluate`, `train` and the command lines take them like any other model.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, ClassVar

import numpy as np
import torch

from ..._array import array_namespace, as_float, check_image, dtype_kind, is_torch
from ..._tiles import TiledProjection
from ...errors import InputError, InputTypeError
from ...projections import ERP, Cubemap, TangentImages, resample
from ...projections.merge import check_merge, merge_plan, merge_view_flows, view_tiles
from ..blocks.ondemand import CorrMode, check_corr_mode
from ..geometry import resolve_geometry
from ..geometry.base import Geometry
from .adapters import FlowModelAdapter, as_planar_model
from .base import FlowModel, FlowOutput
from .registry import get_model, register_model

__all__ = ["CubemapRAFT", "PlanarOnSphereModel", "TanImgRAFT", "planar_on_sphere", "render_views"]


def render_views(images: Any, projection: Any, *, antialias: Any = None) -> Any:
    """ERP images `(..., C, H, W)` seen in the views of `projection`: `(..., N, C, S, S)`, in view order.

    Args:
        images: ERP images (numpy or torch; differentiable in torch).
        projection: views, as `spherekit.projections.merge.view_tiles` takes them.
        antialias: as for `spherekit.resample` (`None`: one bilinear sample per view pixel).

    Returns:
        `(..., N, C, S, S)` views, same array type and dtype as `images`.
    """
    check_image(images, "images")
    tiles = view_tiles(projection)
    H, W = images.shape[-2:]
    return tiles.to_tiles(resample(images, ERP(H, W), tiles, antialias=antialias))


def _check_pair(image1: Any, image2: Any) -> tuple[Any, Any]:
    for name, im in (("image1", image1), ("image2", image2)):
        check_image(im, name)
        if im.ndim != 4:
            raise InputError(f"{name} must have shape (B, C, H, W), got shape {tuple(im.shape)}")
    if tuple(image1.shape) != tuple(image2.shape) or is_torch(image1) != is_torch(image2):
        raise InputError(f"image1 and image2 must be arrays of one type and shape, got {type(image1).__name__} "
                         f"{tuple(image1.shape)} and {type(image2).__name__} {tuple(image2.shape)}")
    if image1.shape[0] == 0:
        raise InputError("image1 and image2 must hold at least one image pair, got a batch of 0 (shape "
                         f"{tuple(image1.shape)})")
    if dtype_kind(image1) != "f":
        image1, image2 = as_float(image1, _float32(image1)), as_float(image2, _float32(image2))
    return image1, image2


def _at_least_float32(a: Any) -> Any:
    """`a`, with float16 / bfloat16 raised to float32 (the merge runs in float32 or float64)."""
    if is_torch(a):
        return a.float() if a.dtype in (torch.float16, torch.bfloat16) else a
    return a.astype(np.float32) if a.dtype.itemsize < 4 else a


def _float32(like: Any) -> Any:
    return torch.float32 if is_torch(like) else np.float32


def _check_output(out: Any, faces: Any) -> tuple[Any, Any]:
    """The `(flow, confidence or None)` of a planar model's output for the view pairs `faces (n, C, S, S)`."""
    n, _, h, w = faces.shape
    confidence = None
    if isinstance(out, tuple) and len(out) == 2:
        out, confidence = out
    if not (is_torch(out) if is_torch(faces) else isinstance(out, np.ndarray)) or dtype_kind(out) != "f":
        raise InputTypeError(f"the planar model must return a floating {type(faces).__name__} flow (N, 2, h, w) (or "
                        f"(flow, confidence)) for {type(faces).__name__} views, got {type(out).__name__}; wrap "
                        "networks that return lists with spherekit.flow.models.adapters.as_planar_model")
    if tuple(out.shape) != (n, 2, h, w):
        raise InputError(f"the planar model must return a flow of shape {(n, 2, h, w)} for {n} view pairs of "
                         f"{h}x{w} px, got shape {tuple(out.shape)}")
    if confidence is not None and (is_torch(confidence) != is_torch(out)
                                   or tuple(getattr(confidence, "shape", ())) != (n, h, w)):
        raise InputError(f"the planar model's confidence must be an array of shape {(n, h, w)} like its flow, "
                         f"got {type(confidence).__name__} of shape {tuple(getattr(confidence, 'shape', ()))}")
    return _at_least_float32(out), None if confidence is None else _at_least_float32(confidence)


def planar_on_sphere(model: Any, image1: Any, image2: Any, projection: Any, *, merge: str = "hann",
                     iters: int = 12, max_batch: int | None = None, antialias: Any = None) -> tuple[Any, Any]:
    """The ERP flow of a planar flow model run on the views of `projection`, merged on the sphere.

    Args:
        model: a planar model: a callable `f(image1, image2) -> flow` on view pairs `(n, C, S, S)`
            returning `(n, 2, S, S)` in view pixels (x right, y down), or `(flow, confidence)`
            with a confidence `(n, S, S)`; spherekit and torchvision networks are wrapped by
            `spherekit.flow.models.adapters.as_planar_model`. Pair `b·N + t` is image `b` in view `t`.
        image1: first ERP frame `(B, C, H, W)`, numpy or torch (integers are converted to
            float32), in the range the model expects (0..255 for spherekit's networks).
        image2: second ERP frame, same shape and type.
        projection: the views: `TangentImages(S, level=..., fov_deg=...)`, `Cubemap(S)`, a
            `Perspective` or a list of `Perspective` views of one square size and field of view.
        merge: how overlapping views are merged: `"hann"` (default; weights falling smoothly to
            zero at each view's border), `"uniform"` or `"nearest"` (see
            `spherekit.projections.merge`).
        iters: refinement iterations given to the adapters of spherekit and torchvision networks.
        max_batch: at most this many view pairs per model call (default: all in one call).
        antialias: how the views are rendered (as for `spherekit.resample`; `None`: bilinear).

    Returns:
        `(flow, valid)`: `(B, 2, H, W)` in ERP pixels of the primitive view (`du` wrapped into
        `[-W/2, W/2)`, 0 where invalid) and `(B, H, W)` bool, True where some view sees the pixel.
        Differentiable in torch with respect to the images and the model. A model returning
        float16 or bfloat16 (mixed precision) is merged in float32, and the flow is float32.

    Raises:
        TypeError: bad images, projection or model output.
        ValueError: bad shapes, an empty batch, a view size the model does not take, bad `merge`
            or `max_batch`, a negative, infinite or NaN confidence.

    Examples:
        >>> import torch
        >>> from spherekit.projections import Cubemap
        >>> def still(a, b):                                  # a planar model that sees no motion
        ...     return torch.zeros(a.shape[0], 2, *a.shape[-2:])
        >>> im = torch.rand(1, 3, 32, 64) * 255
        >>> flow, valid = planar_on_sphere(still, im, im, Cubemap(16))
        >>> tuple(flow.shape), bool(valid.all()), float(flow.abs().max())
        ((1, 2, 32, 64), True, 0.0)
    """
    tiles = view_tiles(projection)
    merge = check_merge(merge)
    if max_batch is not None and (isinstance(max_batch, bool) or not isinstance(max_batch, int) or max_batch < 1):
        raise InputError(f"max_batch must be None or a positive int, got {max_batch!r}")
    planar = as_planar_model(model, iters)
    image1, image2 = _check_pair(image1, image2)
    N, S = tiles.num_tiles, tiles.S
    check_size = getattr(planar, "check_size", None)
    if check_size is not None:
        check_size(S, S)
    B, C, H, W = image1.shape
    xp = array_namespace(image1)
    a = xp.reshape(render_views(image1, tiles, antialias=antialias), (B * N, C, S, S))
    b = xp.reshape(render_views(image2, tiles, antialias=antialias), (B * N, C, S, S))
    step = B * N if max_batch is None else max_batch
    flows, confidences = [], []
    for i in range(0, B * N, step):
        f, c = _check_output(planar(a[i:i + step], b[i:i + step]), a[i:i + step])
        flows.append(f)
        confidences.append(c)
    if any(c is None for c in confidences) and any(c is not None for c in confidences):
        raise InputError("the planar model returned a confidence for some calls and not for others")
    flow = xp.reshape(flows[0] if len(flows) == 1 else xp.concat(flows, axis=0), (B, N, 2, S, S))
    conf = None
    if confidences[0] is not None:
        conf = xp.reshape(confidences[0] if len(confidences) == 1 else xp.concat(confidences, axis=0), (B, N, S, S))
    return merge_view_flows(flow, merge_plan(tiles, H, W, merge=merge, dtype=flow.dtype), conf)


# ---------------------------------------------------------------------------------------- registered models
def _no_official_geometry() -> Geometry:
    raise InputError("planar-on-sphere models have only geometry='spherical': their planar network always runs its "
                     "planar (official) geometry on the flat views, and the sphere is handled by the projection "
                     "and the merge")


class PlanarOnSphereModel(FlowModel):
    """A planar spherekit network run on the views of a projection, merged on the sphere, as a `FlowModel`.

    `forward_all(image1, image2, iters)`: ERP images `(B, 3, H, W)` in 0..255 (`H`, `W`
    multiples of 8, at least 64) are rendered into the `N` views, the planar network (built
    with its planar geometry, `geometry="official"`) runs on the `B·N` view pairs, and every
    iteration's flows are merged (`spherekit.projections.merge`): `flows_primitive` holds the
    merged ERP flows `(B, 2, H, W)`, `low_primitive` the merged 1/8-resolution flows
    `(B, 2, H/8, W/8)` (the views' own 1/8-resolution flows merged the same way).

    Training: `loss` is the area-weighted sequence loss of the merged ERP flows against the
    ERP ground truth (gradients flow through the differentiable merge into the planar
    network), restricted to the pixels some view sees. Checkpoints: the planar network's
    parameters are `planar.*`; a checkpoint of the planar network itself (e.g. RAFT's
    `raft-things.pth`) loads into them through `load_checkpoint` (`planar_transfer`).

    Args:
        geometry: `"spherical"` (the only geometry: the model takes whole panoramas and handles
            the sphere through its views; `estimate_flow` therefore resizes panoramas instead of
            padding them).
        projection: the views (see `planar_on_sphere`); default `default_projection()`. Their size
            must suit the planar network (multiples of 8, at least 128 px).
        merge: `"hann"`, `"uniform"` or `"nearest"` (`spherekit.projections.merge`).
        mixed_precision: CUDA autocast in the planar network.
        dropout: the planar network's encoder dropout in training mode.
        corr: the planar network's cost lookups, `"auto"` (default), `"all-pairs"` or `"on-demand"`
            (`FlowModel`; `"auto"` counts the volumes of all views at once, one batch).
    """

    official_geometry = _no_official_geometry
    planar_name: ClassVar[str] = "raft"
    """the registered planar network this model runs"""
    planar_transfer = ("planar.", "", "planar.planar.")
    """a planar checkpoint's keys fill `planar.*` (no key of the model starts with `planar.planar.`: none is kept)"""

    def __init__(self, geometry: str | Geometry = "spherical", projection: Any = None, merge: str = "hann",
                 mixed_precision: bool = False, dropout: float = 0.0, corr: CorrMode = "auto") -> None:
        super().__init__(self._spherical(geometry), mixed_precision, corr)
        self.views = view_tiles(self.default_projection() if projection is None else projection)
        self.merge = check_merge(merge)
        self.planar = get_model(self.planar_name, geometry="official", mixed_precision=mixed_precision,
                                dropout=dropout, corr=corr)
        S = self.views.S
        FlowModelAdapter(self.planar).check_size(S, S)
        v = self.views
        #: the views at the planar network's 1/8 resolution (pixel centres of its 8 x 8 blocks)
        self.low_views = TiledProjection(S // 8, v.rotations, v.focal / 8.0, v.cells, v.grid_shape)

    @staticmethod
    @abstractmethod
    def default_projection() -> Any:
        """The views used when `projection` is not given."""

    @classmethod
    def _spherical(cls, geometry: str | Geometry) -> Geometry:
        g = resolve_geometry(geometry, official=cls.official_geometry)
        if g.name != "spherical":
            _no_official_geometry()
        return g

    @property
    def mixed_precision(self) -> bool:
        """CUDA autocast in the planar network (set on both)."""
        return bool(self.__dict__.get("_mixed_precision", False))

    @mixed_precision.setter
    def mixed_precision(self, value: bool) -> None:
        self.__dict__["_mixed_precision"] = bool(value)
        planar = self._modules.get("planar")
        if isinstance(planar, FlowModel):
            planar.mixed_precision = bool(value)

    @property
    def corr(self) -> CorrMode:
        """The planar network's cost lookups (set on both)."""
        return self.__dict__.get("_corr", "auto")

    @corr.setter
    def corr(self, value: CorrMode) -> None:
        self.__dict__["_corr"] = check_corr_mode(value)
        planar = self._modules.get("planar")
        if isinstance(planar, FlowModel):
            planar.corr = self.__dict__["_corr"]

    def set_geometry(self, geometry: str | Geometry) -> None:
        """Only `"spherical"` (or a spherical instance): the planar network keeps its planar geometry."""
        self.geometry = self._spherical(geometry)

    def coverage(self, H: int, W: int, like: torch.Tensor | None = None) -> torch.Tensor:
        """`(H, W)` bool: the ERP pixels some view sees (on `like`'s device)."""
        ref = torch.empty(0) if like is None else like.float()
        return merge_plan(self.views, H, W, merge=self.merge).like("covered", ref)

    def forward_all(self, image1: torch.Tensor, image2: torch.Tensor, iters: int = 12,
                    init_flow: torch.Tensor | None = None, *, upsample: str = "all") -> FlowOutput:
        """Render, run the planar network on all view pairs, merge every iteration (see the class docs)."""
        if init_flow is not None:
            raise InputError(f"{type(self).__name__} takes no init_flow (its planar network starts from zero "
                             "flow in every view)")
        self._check_inputs(image1, image2, iters, None)
        self._check_upsample(upsample)
        B, C, H, W = image1.shape
        v, lo = self.views, self.low_views
        N, S = v.num_tiles, v.S
        a = render_views(image1, v).reshape(B * N, C, S, S)
        b = render_views(image2, v).reshape(B * N, C, S, S)
        inner = self.planar.forward_all(a, b, iters, upsample=upsample)
        plan = merge_plan(v, H, W, merge=self.merge)
        low_plan = merge_plan(lo, H // 8, W // 8, merge=self.merge)
        out = FlowOutput()
        out.flows_primitive = [merge_view_flows(f.reshape(B, N, 2, S, S), plan)[0] for f in inner.flows_primitive]
        out.low_primitive = [merge_view_flows(f.reshape(B, N, 2, lo.S, lo.S), low_plan)[0]
                             for f in inner.low_primitive]
        return out

    def loss(self, outputs: Any, flow_gt: torch.Tensor, valid: torch.Tensor | None = None, **options: Any
             ) -> tuple[torch.Tensor, dict[str, float]]:
        """`FlowModel.loss` of the merged flows, the pixels no view sees left out (same options)."""
        if isinstance(flow_gt, torch.Tensor) and flow_gt.dim() == 4:
            cover = self.coverage(int(flow_gt.shape[-2]), int(flow_gt.shape[-1]), flow_gt).to(flow_gt.dtype)
            valid = cover.expand(flow_gt.shape[0], -1, -1) if valid is None else valid * cover
        return super().loss(outputs, flow_gt, valid, **options)


@register_model("tanimg-raft", description="TanImg: planar RAFT on 80 tangent images (level 1, 52°, 128 px), "
                                           "flows merged on the sphere")
class TanImgRAFT(PlanarOnSphereModel):
    """Planar RAFT on icosahedral tangent images, merged on the sphere (the TanImg baseline).

    Default views: `TangentImages(128, level=1, fov_deg=52)`, 80 tiles of 128 × 128 px (0.41° per
    pixel; every ray is seen by 3 to 8 tiles). Options as `PlanarOnSphereModel`.
    """

    @staticmethod
    def default_projection() -> Any:
        """`TangentImages(128, level=1, fov_deg=52.0)`."""
        return TangentImages(128, level=1, fov_deg=52.0)


@register_model("cubemap-raft", description="planar RAFT on the six 256-px cube faces, flows merged on the sphere")
class CubemapRAFT(PlanarOnSphereModel):
    """Planar RAFT on the faces of a cubemap, merged on the sphere.

    Default views: `Cubemap(256)` (90° faces, which touch without overlapping; pass wider views,
    e.g. `[Perspective(256, 100, R=R) for R in FACE_ROTATIONS]`, for an overlap to blend).
    Options as `PlanarOnSphereModel`.
    """

    @staticmethod
    def default_projection() -> Any:
        """`Cubemap(256)`."""
        return Cubemap(256)
