"""Flow distortion augmentation (PanoFlow's FDA): a planar rotation flow distorted into ERP is the ERP rotation flow."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spherekit.data.distortion import FlowDistortion, distort_to_erp
from spherekit.flowfields import endpoint_rays, rotation_flow
from spherekit.projections import ERP, Perspective, resample, view_rotation
from spherekit.strategies import small_rotations

VIEW = (12, 16)
H, W = 32, 64


def planar_rotation_flow(cam: Perspective, Q: np.ndarray) -> np.ndarray:
    """`(2, h, w)`: the exact pinhole flow of the camera rotation `Q` (content at ray `d` moves to `Qᵀ d`)."""
    d = cam.pixel_rays(dtype=np.float64)
    x, y, _ = cam.ray_to_pixel(d @ Q)  # rows d·Q = (Qᵀ d)ᵀ
    px, py = np.meshgrid(np.arange(cam.size[1], dtype=np.float64), np.arange(cam.size[0], dtype=np.float64))
    return np.stack([x - px, y - py])


def endpoint_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ra, rb = np.asarray(endpoint_rays(a)), np.asarray(endpoint_rays(b))
    return np.arctan2(np.linalg.norm(np.cross(ra, rb, axis=-3), axis=-3), np.sum(ra * rb, axis=-3))


@settings(max_examples=25, deadline=None)
@given(Q=small_rotations(20.0), fov=st.floats(50.0, 100.0), yaw=st.floats(-180.0, 180.0),
       pitch=st.floats(-60.0, 60.0))
def test_planar_rotation_flow_becomes_the_erp_rotation_flow(Q, fov, yaw, pitch) -> None:
    cam = Perspective(VIEW, fov_deg=fov, R=view_rotation(yaw=yaw, pitch=pitch))
    flow = planar_rotation_flow(cam, Q)
    img = np.zeros((1, *VIEW))
    out = distort_to_erp({"image1": img, "image2": img, "flow": flow}, cam, H, W)
    valid = out["valid"]
    assert valid.any()
    err = endpoint_angle(out["flow"], rotation_flow(Q, H, W))[valid]
    # the only approximation: the start ray ŝ interpolated between view pixels, off the ERP pixel's ray r
    # by at most 1.5 / f² (bilinear error 0.75 / f² of a unit-ray field whose second derivative along
    # a pixel step is at most 3 / f², doubled by the normalisation), moves the endpoint by
    # (Qᵀ - I)(ŝ - r): |Qᵀ - I| = 2 sin(θ/2); plus float64 rounding of O(1e-15) per operation
    f = (VIEW[1] / 2) / np.tan(np.radians(fov) / 2)
    theta = np.arccos(np.clip((np.trace(Q) - 1) / 2, -1.0, 1.0))
    assert err.max() <= 2 * np.sin(theta / 2) * 1.5 / f**2 + 1e-12


def test_zero_flow_stays_exactly_zero_and_valid_is_the_view() -> None:
    cam = Perspective(VIEW, fov_deg=80, R=view_rotation(yaw=170.0))   # across the seam
    img = np.random.default_rng(0).random((3, *VIEW))
    out = distort_to_erp({"image1": img, "image2": img, "flow": np.zeros((2, *VIEW))}, cam, H, W)
    assert np.all(out["flow"] == 0)
    seen = resample(np.ones((1, *VIEW)), cam, ERP(H, W))[0] > 0
    assert out["valid"].any() and not np.any(out["valid"] & ~seen)
    assert out["valid"][:, 0].any() and out["valid"][:, -1].any()   # the view straddles the seam
    assert np.array_equal(out["image1"], resample(img, cam, ERP(H, W)))


def test_planar_valid_mask_is_respected_and_torch_batches() -> None:
    torch = pytest.importorskip("torch")
    cam = Perspective(VIEW, fov_deg=90)
    flow = torch.from_numpy(planar_rotation_flow(cam, view_rotation(yaw=5.0))).expand(2, 2, *VIEW).clone()
    valid = torch.ones(2, *VIEW, dtype=torch.bool)
    valid[1, :, : VIEW[1] // 2] = False
    img = torch.zeros(2, 3, *VIEW)
    out = distort_to_erp({"image1": img, "image2": img, "flow": flow, "valid": valid}, cam, H, W)
    assert isinstance(out["flow"], torch.Tensor) and tuple(out["flow"].shape) == (2, 2, H, W)
    assert out["valid"][1].sum() < out["valid"][0].sum() and not torch.any(out["valid"][1] & ~out["valid"][0])
    assert torch.equal(out["flow"][0][:, out["valid"][1]], out["flow"][1][:, out["valid"][1]])


def test_nan_flow_makes_its_pixels_invalid() -> None:
    cam = Perspective(VIEW, fov_deg=90)
    flow = planar_rotation_flow(cam, view_rotation(yaw=5.0))
    flow[:, 6, 8] = np.nan
    img = np.zeros((3, *VIEW))
    out = distort_to_erp({"image1": img, "image2": img, "flow": flow}, cam, H, W)
    ref = distort_to_erp({"image1": img, "image2": img, "flow": np.nan_to_num(flow)}, cam, H, W)
    lost = ref["valid"] & ~out["valid"]
    # the ERP pixels that read the NaN view pixel become invalid (flow 0), no other pixel changes
    assert lost.any() and not (out["valid"] & ~ref["valid"]).any()
    assert not np.isnan(out["flow"]).any() and np.all(out["flow"][:, lost] == 0)
    keep = out["valid"]
    assert np.array_equal(out["flow"][:, keep], ref["flow"][:, keep])


def test_bad_input() -> None:
    cam = Perspective(VIEW, fov_deg=90)
    s = {"image1": np.zeros((3, *VIEW)), "image2": np.zeros((3, *VIEW)), "flow": np.zeros((2, *VIEW))}
    with pytest.raises(TypeError, match="sample must be a mapping"):
        distort_to_erp([1, 2], cam, H, W)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="camera must be a Perspective"):
        distort_to_erp(s, ERP(H, W), H, W)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="missing \\['image2'\\]"):
        distort_to_erp({"image1": s["image1"], "flow": s["flow"]}, cam, H, W)
    with pytest.raises(ValueError, match="sample\\['image2'\\] must have the camera's size"):
        distort_to_erp({**s, "image2": np.zeros((3, 8, 8))}, cam, H, W)
    with pytest.raises(ValueError, match="sample\\['valid'\\] must have the camera's size"):
        distort_to_erp({**s, "valid": np.ones((8, 8), bool)}, cam, H, W)
    with pytest.raises(ValueError, match="flow"):
        distort_to_erp({**s, "flow": np.zeros((2, 8, 8))}, cam, H, W)
    with pytest.raises(ValueError, match="fov_deg must lie in"):
        FlowDistortion(H, W, fov_deg=(10.0, 190.0))
    with pytest.raises(ValueError, match="pitch must lie in"):
        FlowDistortion(H, W, pitch=(20.0, 10.0))


def test_flow_distortion_is_seeded() -> None:
    s = {"image1": np.ones((3, *VIEW)), "image2": np.ones((3, *VIEW)), "flow": np.ones((2, *VIEW))}
    a, b = FlowDistortion(H, W, seed=3)(s), FlowDistortion(H, W, seed=3)(s)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    c = FlowDistortion(H, W, seed=4)(s)
    assert not np.array_equal(a["valid"], c["valid"])
