"""Perspective (pinhole) views: geometry, conventions, intrinsics, kornia interop, errors."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import spherekit as sk
from spherekit import strategies as sks
from spherekit.projections.perspective import CV_TO_CAMERA, Perspective, view_rotation

from ..conftest import devices

fovs = st.floats(20.0, 150.0)
sizes = st.tuples(st.integers(1, 40), st.integers(1, 40))


@given(sizes, fovs, sks.rotations(), st.floats(0, 1), st.floats(0, 1))
def test_pixel_ray_pixel_round_trip(size, fov, R, u, v):
    cam = Perspective(size, fov, R=R)
    H, W = size
    x, y = np.array(-0.5 + u * W), np.array(-0.5 + v * H)
    d = cam.pixel_to_ray(x, y)
    assert abs(np.linalg.norm(d) - 1) < 1e-12
    px, py, valid = cam.ray_to_pixel(d)
    assert bool(valid)
    np.testing.assert_allclose([px, py], [x, y], atol=1e-9)


@given(sks.unit_vectors(), sks.rotations(), fovs)
def test_ray_pixel_ray_round_trip_and_valid_mask(d, R, fov):
    cam = Perspective((12, 20), fov, R=R)
    x, y, valid = cam.ray_to_pixel(d)
    cam_d = R.T @ d
    f = cam.K[0, 0]
    u = abs(cam_d[1] / max(cam_d[0], 1e-300)) * f     # distance from the centre in pixels (cx = 9.5, cy = 5.5)
    v = abs(cam_d[2] / max(cam_d[0], 1e-300)) * f
    expected = cam_d[0] > 0 and u <= 10 and v <= 6
    # valid ⇔ in front of the camera and inside the image area [-0.5, W-0.5] x [-0.5, H-0.5]
    if abs(u - 10) > 1e-6 and abs(v - 6) > 1e-6:
        assert bool(valid) == bool(expected)
    if valid:
        np.testing.assert_allclose(cam.pixel_to_ray(x, y), d, atol=1e-10)
    else:
        assert cam_d[0] <= 0 or not (-0.5 <= x <= 19.5 and -0.5 <= y <= 11.5)


def test_orientation_identity():
    cam = Perspective((5, 7), 90)
    c = cam.pixel_to_ray(np.array(3.0), np.array(2.0))
    np.testing.assert_allclose(c, [1, 0, 0], atol=1e-15)
    right = cam.pixel_to_ray(np.array(6.0), np.array(2.0))
    up = cam.pixel_to_ray(np.array(3.0), np.array(0.0))
    assert right[1] > 0 and abs(right[2]) < 1e-15          # image right = +y
    assert up[2] > 0 and abs(up[1]) < 1e-15                # image up = +z
    # the horizontal field of view spans the outer pixel edges
    edge = cam.pixel_to_ray(np.array(6.5), np.array(2.0))
    assert math.degrees(math.atan2(edge[1], edge[0])) == pytest.approx(45.0, abs=1e-12)
    assert cam.fov_deg[0] == pytest.approx(90.0)
    assert cam.fov_deg[1] == pytest.approx(math.degrees(2 * math.atan(5 / 7)))


@given(sks.rotations(), sks.rotations())
def test_rotated_view_shows_R_d(R, Q):
    base = Perspective((6, 9), 70)
    cam = Perspective((6, 9), 70, R=R)
    np.testing.assert_allclose(cam.pixel_rays(), base.pixel_rays() @ R.T, atol=1e-12)
    np.testing.assert_allclose(cam.rotated(Q).pixel_rays(), base.pixel_rays() @ (Q @ R).T, atol=1e-12)


def test_resample_matches_erp_rule():
    """A perspective view of an ERP image reads it at R·d, like rotate_erp."""
    rng = np.random.default_rng(0)
    img = rng.random((2, 16, 32))
    R = sk.random_rotation(seed=3)
    cam = Perspective((8, 10), 80, R=R)
    out = sk.resample(img, sk.ERP(16, 32), cam)
    x, y = sk.ray_to_pixel(cam.pixel_rays(), 16, 32)
    np.testing.assert_allclose(out, sk.sample_erp(img, x, y), atol=1e-12)


def test_fov_pair_and_intrinsics_equivalence():
    a = Perspective((10, 20), (100, 60))
    fx = 20 / (2 * math.tan(math.radians(50)))
    fy = 10 / (2 * math.tan(math.radians(30)))
    b = Perspective((10, 20), K=[[fx, 0, 9.5], [0, fy, 4.5], [0, 0, 1]])
    np.testing.assert_allclose(a.pixel_rays(), b.pixel_rays(), atol=1e-14)
    assert a == b and hash(a) == hash(b) and a != Perspective((10, 20), 100)
    np.testing.assert_allclose(a.fov_deg, (100, 60))


def test_skewed_and_offcentre_intrinsics_round_trip():
    K = np.array([[30.0, 2.0, 11.0], [0.0, 25.0, 6.0], [0.0, 0.0, 1.0]])
    cam = Perspective((12, 20), K=K, R=view_rotation(20, -10, 5))
    x, y = sk.pixel_grid(12, 20)
    px, py, valid = cam.ray_to_pixel(cam.pixel_to_ray(x, y))
    assert bool(valid.all())
    np.testing.assert_allclose(px, x, atol=1e-10)
    np.testing.assert_allclose(py, y, atol=1e-10)
    # OpenCV projection: K @ (X, Y, 1) with (X, Y, Z) = CV_TO_CAMERA^T @ camera ray
    d = cam.R.T @ cam.pixel_to_ray(np.array(3.0), np.array(4.0))
    v = CV_TO_CAMERA.T @ d
    np.testing.assert_allclose((K @ (v / v[2]))[:2], [3.0, 4.0], atol=1e-10)


def test_rays_behind_invalid_and_valid_mask():
    cam = Perspective(8, 170)
    x, y, valid = cam.ray_to_pixel(np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.1, 0.0]]))
    assert valid.tolist() == [False, False, False, True]
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(y))
    assert cam.valid_mask().shape == (8, 8) and bool(cam.valid_mask().all())
    # resample from a perspective source: zeros outside the view
    img = np.ones((1, 8, 8))
    erp = sk.resample(img, cam, sk.ERP(8, 16))
    assert erp[0, 4, 8] == 1.0 and erp[0, 4, 0] == 0.0


@given(st.floats(-180, 180), st.floats(-89, 89), st.floats(-180, 180))
def test_view_rotation(yaw, pitch, roll):
    R = view_rotation(yaw, pitch, roll)
    sk.check_rotation(R)
    fwd = R[:, 0]
    lon, lat = sk.ray_to_lonlat(fwd)
    assert math.degrees(lat) == pytest.approx(pitch, abs=1e-9)
    assert math.degrees(math.remainder(lon - math.radians(yaw), 2 * math.pi)) == pytest.approx(0, abs=1e-7)
    # positive roll tilts the camera's right direction down
    r = view_rotation(yaw, pitch, 0.0).T @ view_rotation(yaw, pitch, 30.0)[:, 1]
    np.testing.assert_allclose(r, [0, math.cos(math.radians(30)), -math.sin(math.radians(30))], atol=1e-12)


@pytest.mark.parametrize("device", devices())
def test_torch_parity_and_autograd(device):
    torch = pytest.importorskip("torch")
    cam = Perspective((6, 8), 75, R=view_rotation(10, 20, 30))
    x, y = sk.pixel_grid(6, 8)
    ref = cam.pixel_to_ray(x, y)
    xt = torch.tensor(x, device=device, requires_grad=True)
    yt = torch.tensor(y, device=device)
    rt = cam.pixel_to_ray(xt, yt)
    assert rt.device.type == device and rt.dtype == torch.float64
    np.testing.assert_allclose(rt.detach().cpu().numpy(), ref, atol=1e-14)
    px, py, v = cam.ray_to_pixel(rt)
    px.sum().backward()
    np.testing.assert_allclose(xt.grad.cpu().numpy(), 1.0, atol=1e-10)   # d(ray_to_pixel ∘ pixel_to_ray)/dx = 1
    img = torch.rand(2, 3, 16, 32, dtype=torch.float64, device=device, requires_grad=True)
    out = sk.resample(img, sk.ERP(16, 32), cam)
    out.sum().backward()
    assert out.shape == (2, 3, 6, 8) and img.grad.shape == img.shape
    np.testing.assert_allclose(out.detach().cpu().numpy(), sk.resample(img.detach().cpu().numpy(), sk.ERP(16, 32), cam),
                               atol=1e-12)


def test_kornia_interop():
    torch = pytest.importorskip("torch")
    pytest.importorskip("kornia")
    K = np.array([[14.0, 0.0, 7.5], [0.0, 12.0, 4.5], [0.0, 0.0, 1.0]])
    cam = Perspective((10, 16), K=K, R=view_rotation(35, -20, 15))
    kc = cam.to_kornia()
    x, y = sk.pixel_grid(10, 16)
    w = cam.pixel_to_ray(x, y).reshape(-1, 3)
    pts = torch.tensor((w @ CV_TO_CAMERA) * 3.0)[None]      # world points at depth 3 in kornia's frame
    uv = kc.project(pts)[0].numpy()
    np.testing.assert_allclose(uv, np.stack([x.ravel(), y.ravel()], -1), atol=1e-9)
    back = Perspective.from_kornia(kc)
    assert back == cam or (np.allclose(back.R, cam.R, atol=1e-12) and np.allclose(back.K, cam.K))
    # identity spherekit view = identity kornia extrinsics
    np.testing.assert_allclose(Perspective(4, 90).to_kornia().extrinsics[0].numpy(), np.eye(4))


def test_errors():
    with pytest.raises(TypeError, match="exactly one of fov_deg and K"):
        Perspective(8)
    with pytest.raises(TypeError, match="exactly one of fov_deg and K"):
        Perspective(8, 90, K=np.eye(3))
    with pytest.raises(ValueError, match=r"fov_deg must be in \(0, 180\)"):
        Perspective(8, 180)
    with pytest.raises(TypeError, match="fov_deg must be a real number"):
        Perspective(8, "90")
    with pytest.raises(ValueError, match=r"K must have shape \(3, 3\)"):
        Perspective(8, K=np.eye(4))
    with pytest.raises(ValueError, match="K must be"):
        Perspective(8, K=[[-1, 0, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match="R is not orthonormal"):
        Perspective(8, 90, R=np.ones((3, 3)))
    with pytest.raises(ValueError, match="size must be >= 1"):
        Perspective(0, 90)
    with pytest.raises(TypeError, match="size must be an int or a pair"):
        Perspective((1, 2, 3), 90)
    with pytest.raises(ValueError, match=r"ray must have shape \(\.\.\., 3\)"):
        Perspective(8, 90).ray_to_pixel(np.zeros((4, 2)))
    with pytest.raises(TypeError, match="yaw must be a finite real number"):
        view_rotation("left")
