"""Flow distortion augmentation (FDA, PanoFlow): planar flow training data distorted into ERP geometry.

PanoFlow (Shi et al., T-ITS 2023) trains its networks on planar data (FlyingChairs, FlyingThings)
distorted to look like panoramas. Here the planar sample is taken as what a pinhole camera
([`Perspective`][spherekit.projections.perspective.Perspective]: field of view and orientation)
saw, and both frames and the flow are re-projected into an `H × W` ERP panorama through that one
camera: the frames by [`resample`][spherekit.projections.antialias.resample], the flow by
[`perspective_flow_to_erp`][spherekit.projections.flow.perspective_flow_to_erp] (the flow's
endpoint rays carried to the sphere and projected again: the motion is transformed through the
same mapping as the pixels, not resampled as a picture). Outside the camera's view the panorama is
zero and `valid` is False.

The planar flow must be the motion of a pinhole image (its endpoints in front of the camera);
the ERP flow is exact up to the bilinear interpolation of the endpoint rays between view
pixels (for a camera rotation, an angle of at most `2 sin(θ/2) · 1.5 / f²` rad, `f` the focal
length in view pixels; see `tests/data/test_distortion.py`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .._array import array_namespace, check_flow, check_image, check_size, is_torch
from ..errors import InputError, InputTypeError
from ..projections import ERP, Perspective, resample, view_rotation
from ..projections.flow import perspective_flow_to_erp

__all__ = ["FlowDistortion", "distort_to_erp"]


def distort_to_erp(sample: Mapping[str, Any], camera: Perspective, H: int, W: int, *,
                   mode: str = "bilinear") -> dict[str, Any]:
    """A planar flow sample seen by `camera`, re-projected into an `H × W` ERP panorama.

    Args:
        sample: `image1`, `image2` `(C, h, w)` (or batched `(..., C, h, w)`), `flow` `(..., 2, h, w)`
            in view pixels and optionally `valid` `(..., h, w)`; numpy or torch. Other entries are
            not carried over.
        camera: the pinhole camera of the planar frames; `camera.size` must be `(h, w)`.
        H: ERP height.
        W: ERP width.
        mode: image interpolation, `"nearest"`, `"bilinear"` or `"bicubic"`.

    Returns:
        `{"image1", "image2"}` `(..., C, H, W)` (zero where the camera does not see),
        `"flow"` `(..., 2, H, W)` in ERP pixels (zero where invalid) and `"valid"` `(..., H, W)`
        boolean: the ray falls between the view's pixel centres, the planar `valid` is true at its
        four bilinear neighbours, the endpoint is imaged. Same array type as the sample.

    Raises:
        TypeError: `sample` not a mapping, `camera` not a `Perspective`.
        ValueError: missing entries, shapes that do not match each other or `camera.size`.

    Examples:
        >>> import numpy as np
        >>> from spherekit.projections import Perspective
        >>> s = {"image1": np.ones((3, 16, 16)), "image2": np.ones((3, 16, 16)), "flow": np.zeros((2, 16, 16))}
        >>> out = distort_to_erp(s, Perspective(16, fov_deg=90), 32, 64)
        >>> out["flow"].shape, bool(out["valid"][16, 32]), bool(out["valid"][16, 0])
        ((2, 32, 64), True, False)
    """
    if not isinstance(sample, Mapping):
        raise InputTypeError(f"sample must be a mapping of arrays, got {type(sample).__name__}")
    if not isinstance(camera, Perspective):
        raise InputTypeError(f"camera must be a Perspective, got {type(camera).__name__}")
    missing = [k for k in ("image1", "image2", "flow") if k not in sample]
    if missing:
        raise InputError(f"sample must have entries 'image1', 'image2' and 'flow', missing {missing}")
    H, W = check_size(H, W)
    flow = sample["flow"]
    check_flow(flow, "sample['flow']", size=camera.size)
    for k in ("image1", "image2"):
        check_image(sample[k], f"sample[{k!r}]")
        if tuple(sample[k].shape[-2:]) != tuple(camera.size):
            raise InputError(f"sample[{k!r}] must have the camera's size {camera.size}, got shape "
                             f"{tuple(sample[k].shape)}")
    valid = sample.get("valid")
    if valid is not None and tuple(valid.shape[-2:]) != tuple(camera.size):
        raise InputError(f"sample['valid'] must have the camera's size {camera.size}, got shape {tuple(valid.shape)}")
    if valid is None:  # every view pixel valid: ERP pixels then need all their bilinear neighbours in the view
        xp = array_namespace(flow)
        valid = xp.ones(tuple(flow.shape[:-3]) + tuple(flow.shape[-2:]), dtype=xp.bool,
                        **({"device": flow.device} if is_torch(flow) else {}))
    erp = ERP(H, W)
    erp_flow, erp_valid = perspective_flow_to_erp(flow, camera, H, W, valid=valid)
    inner: Any = _inside_centres(camera, erp)
    if is_torch(erp_valid):
        import torch

        inner = torch.from_numpy(inner).to(erp_valid.device)
    keep = erp_valid & inner
    erp_flow = erp_flow * keep[..., None, :, :]
    return {"image1": resample(sample["image1"], camera, erp, mode=mode),  # type: ignore[arg-type]
            "image2": resample(sample["image2"], camera, erp, mode=mode),  # type: ignore[arg-type]
            "flow": erp_flow, "valid": keep}


def _inside_centres(camera: Perspective, erp: ERP) -> np.ndarray:
    """`(H, W)`: ERP pixels whose ray falls between the view's pixel centres (`[0, w-1] × [0, h-1]`).

    There the view's fields are interpolated between four pixels; in the half-pixel border
    outside the centres the sampling repeats the border pixels (an extrapolation, up to half a
    pixel off for the ray fields of the flow).
    """
    x, y, seen = camera.ray_to_pixel(erp.pixel_rays(dtype=np.float64))
    h, w = camera.size
    return np.asarray(seen & (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1))


def _range(value: float | Sequence[float], name: str, lo: float, hi: float) -> tuple[float, float]:
    pair: tuple[Any, ...] = (value, value) if np.isscalar(value) else tuple(value)  # type: ignore[arg-type]
    if len(pair) != 2:
        raise InputError(f"{name} must be a number or a range (lo, hi), got {value!r}")
    a, b = float(pair[0]), float(pair[1])
    if not (np.isfinite(a) and np.isfinite(b) and lo <= a <= b <= hi):
        raise InputError(f"{name} must lie in [{lo}, {hi}] with lo <= hi, got {value!r}")
    return a, b


class FlowDistortion:
    """Random FDA of planar flow samples: a random pinhole camera, the sample distorted into ERP.

    Each call draws a horizontal field of view (degrees, uniform in `fov_deg`), a yaw (uniform in
    `yaw`) and a pitch (uniform in `pitch`), builds the `Perspective` of the sample's size with
    [`view_rotation`][spherekit.projections.perspective.view_rotation] and applies
    [`distort_to_erp`][spherekit.data.distortion.distort_to_erp]. Usable as a dataset `transform`.

    Args:
        H: ERP height of the output.
        W: ERP width of the output.
        fov_deg: field of view, a number or a range `(lo, hi)` in `(0, 180)`.
        yaw: yaw range in degrees, within `[-180, 180]`.
        pitch: pitch range in degrees, within `[-90, 90]`.
        seed: seed of the generator used when `__call__` gets no `rng`.

    Examples:
        >>> import numpy as np
        >>> fda = FlowDistortion(32, 64, fov_deg=(60, 100), seed=0)
        >>> s = {"image1": np.ones((3, 12, 16)), "image2": np.ones((3, 12, 16)), "flow": np.zeros((2, 12, 16))}
        >>> sorted(fda(s)), fda(s)["flow"].shape
        (['flow', 'image1', 'image2', 'valid'], (2, 32, 64))
    """

    def __init__(self, H: int, W: int, *, fov_deg: float | Sequence[float] = (60.0, 120.0),
                 yaw: float | Sequence[float] = (-180.0, 180.0), pitch: float | Sequence[float] = (-30.0, 30.0),
                 seed: int | None = None) -> None:
        self.H, self.W = check_size(H, W)
        self.fov = _range(fov_deg, "fov_deg", 1e-3, 180.0 - 1e-3)
        self.yaw = _range(yaw, "yaw", -180.0, 180.0)
        self.pitch = _range(pitch, "pitch", -90.0, 90.0)
        self.rng = np.random.default_rng(seed)

    def camera(self, size: tuple[int, int], rng: np.random.Generator | None = None) -> Perspective:
        """A random camera of `size` `(h, w)` (the draws of one call)."""
        rng = self.rng if rng is None else rng
        fov = float(rng.uniform(*self.fov))
        R = view_rotation(yaw=float(rng.uniform(*self.yaw)), pitch=float(rng.uniform(*self.pitch)))
        return Perspective(size, fov_deg=fov, R=R)

    def __call__(self, sample: Mapping[str, Any], rng: np.random.Generator | None = None) -> dict[str, Any]:
        if not isinstance(sample, Mapping) or "flow" not in sample:
            raise InputError("sample must be a mapping with 'image1', 'image2' and 'flow' entries")
        size = tuple(int(n) for n in sample["flow"].shape[-2:])
        return distort_to_erp(sample, self.camera((size[0], size[1]), rng), self.H, self.W)
