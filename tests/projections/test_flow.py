"""Flow across projections: exact rotation ground truths, validity masks, zero flow, agreement with the ERP rule."""

import numpy as np
import pytest
from hypothesis import given, settings

import spherekit as sk
from spherekit import strategies as sks
from spherekit.projections import ERP
from spherekit.projections.cubemap import Cubemap
from spherekit.projections.flow import (
    cubemap_flow_to_erp,
    erp_flow_to_cubemap,
    erp_flow_to_perspective,
    erp_flow_to_tiles,
    perspective_flow_to_erp,
    resample_flow,
    tiles_flow_to_erp,
)
from spherekit.projections.perspective import Perspective, view_rotation
from spherekit.projections.tangent import TangentImages

from ..conftest import devices


def rotation_flow(Q, proj):
    """Exact flow of the camera rotation Q (I2 = rotate(I1, Q)) in a single-camera projection, and its mask."""
    x, y = sk.pixel_grid(*proj.size)
    ex, ey, valid = proj.ray_to_pixel(proj.pixel_to_ray(x, y) @ Q)      # pixel of Qᵀ·d
    du, dv = ex - x, ey - y
    if isinstance(proj, ERP):
        du = np.remainder(du + proj.W / 2, proj.W) - proj.W / 2
    return np.stack([du, dv]), valid


Q = sk.random_rotation(max_angle=np.radians(6), seed=11)
H, W = 48, 96


def test_erp_to_erp_is_the_rotated_view_flow():
    """ERP → ERP with R: the rotated-view rule of the conventions (and of spherekit.flowfields.convert_flow)."""
    from spherekit.flowfields import convert_flow

    R = sk.random_rotation(seed=4)
    flow, _ = rotation_flow(Q, ERP(H, W))
    gt, _ = rotation_flow(R.T @ Q @ R, ERP(H, W))
    out, valid = resample_flow(flow, ERP(H, W), ERP(H, W), R)
    assert bool(valid.all())
    lat = np.abs(sk.row_latitudes(H))[:, None] < np.radians(60)
    err = np.abs(out - gt).max(axis=0)
    assert err[lat.repeat(W, 1)].max() < 1e-4 and err.max() < 1e-4      # measured 1.1e-5 / 1.5e-5
    # one algorithm: the same flow as convert_flow, to float rounding, and exactly zero for zero flow
    np.testing.assert_allclose(out, convert_flow(flow, R), atol=1e-9)
    zero, zvalid = resample_flow(np.zeros_like(flow), ERP(H, W), ERP(H, W), R)
    assert bool(zvalid.all()) and float(np.abs(zero).max()) == 0.0


@pytest.mark.parametrize("cam", [Perspective(24, 90), Perspective((20, 30), (100, 70), R=view_rotation(40, 30, 10)),
                                 Perspective(16, 60, R=view_rotation(0, 80))])
def test_erp_to_perspective_and_back(cam):
    flow, _ = rotation_flow(Q, ERP(H, W))
    gt, gt_valid = rotation_flow(Q, cam)
    out, valid = erp_flow_to_perspective(flow, cam)
    assert out.shape == (2,) + cam.size and valid.shape == cam.size
    assert bool(np.all(gt_valid[valid]))                     # valid only where the endpoint stays in the view
    assert valid.mean() > 0.98 * gt_valid.mean()
    assert np.abs(out - gt)[:, valid].max() < 1e-4        # measured 1.6e-5 .. 1.8e-5
    assert np.count_nonzero(out[:, ~valid]) == 0
    back, bvalid = perspective_flow_to_erp(gt, cam, H, W, valid=gt_valid)
    erp_gt, _ = rotation_flow(Q, ERP(H, W))
    _, _, seen = cam.ray_to_pixel(sk.erp_rays(H, W))
    assert bool(np.all(seen[bvalid])) and bvalid.sum() > 0.8 * seen.sum()
    assert np.abs(back - erp_gt)[:, bvalid].max() < 5e-3      # measured 5.2e-4 .. 2.0e-3


def test_zero_flow_stays_exactly_zero():
    zero = np.zeros((2, H, W))
    cam = Perspective(12, 75, R=view_rotation(-30, 15))
    out, valid = erp_flow_to_perspective(zero, cam)
    assert bool(valid.all()) and float(np.abs(out).max()) == 0.0
    faces, fvalid = erp_flow_to_cubemap(zero, 8)
    assert bool(fvalid.all()) and float(np.abs(faces).max()) == 0.0
    back, bvalid = cubemap_flow_to_erp(np.zeros((6, 2, 8, 8)), H, W)
    assert bool(bvalid.all()) and float(np.abs(back).max()) == 0.0


def test_erp_to_cubemap_faces_and_back():
    S = 16
    cube = Cubemap(S)
    flow, _ = rotation_flow(Q, ERP(H, W))
    faces, valid = erp_flow_to_cubemap(flow, S)
    assert faces.shape == (6, 2, S, S) and valid.shape == (6, S, S)
    gts = [rotation_flow(Q, cam) for cam in cube.cameras()]
    gt = np.stack([g[0] for g in gts])
    gt_valid = np.stack([g[1] for g in gts])
    assert bool(np.all(gt_valid[valid])) and valid.sum() > 0.97 * gt_valid.sum()
    assert np.abs(np.moveaxis(faces - gt, 1, 0))[:, valid].max() < 1e-4     # measured 8.9e-6
    # back to ERP from the exact face flows: everywhere valid, no seam along the face edges
    back, bvalid = cubemap_flow_to_erp(gt, H, W)
    assert bool(bvalid.all())
    erp_gt, _ = rotation_flow(Q, ERP(H, W))
    err = np.abs(back - erp_gt).max(axis=0)
    lat = (np.abs(sk.row_latitudes(H))[:, None] < np.radians(60)).repeat(W, 1)
    _, lx, ly, _ = cube._locate(sk.erp_rays(H, W))
    edge = np.minimum(np.minimum(lx + 0.5, S - 0.5 - lx), np.minimum(ly + 0.5, S - 0.5 - ly)) < 1
    assert err[lat].max() < 1e-3 and err.max() < 1e-3       # measured 1.1e-4 / 1.4e-4
    assert err[lat & edge].max() <= 2 * err[lat & ~edge].max() + 1e-4


def test_validity_when_endpoints_leave_the_target():
    """A 15° pan: endpoints near the views' edges leave them; those pixels, and only those, are invalid."""
    Qb = sk.rotation_z(np.radians(15)) @ sk.rotation_x(np.radians(4))
    flow, _ = rotation_flow(Qb, ERP(H, W))
    for cam in (Perspective(20, 90), Perspective((16, 24), 70, R=view_rotation(100, -20))):
        gt, gt_valid = rotation_flow(Qb, cam)
        out, valid = erp_flow_to_perspective(flow, cam)
        assert 0.5 < gt_valid.mean() < 0.95
        assert bool(np.all(gt_valid[valid])) and valid.sum() >= gt_valid.sum() - 2
        assert np.abs(out - gt)[:, valid].max() < 1e-3
    faces, fvalid = erp_flow_to_cubemap(flow, 12)
    gtv = np.stack([rotation_flow(Qb, c)[1] for c in Cubemap(12).cameras()])
    assert 0.5 < gtv.mean() < 0.95 and bool(np.all(gtv[fvalid])) and fvalid.sum() >= gtv.sum() - 6


def test_tangent_tiles_round_trip():
    tiles = TangentImages(12)
    flow, _ = rotation_flow(Q, ERP(H, W))
    t, v = erp_flow_to_tiles(flow, tiles)
    assert t.shape == (20, 2, 12, 12) and v.mean() > 0.8
    back, bv = tiles_flow_to_erp(t, tiles, H, W, valid=v)
    erp_gt, _ = rotation_flow(Q, ERP(H, W))
    lat = (np.abs(sk.row_latitudes(H))[:, None] < np.radians(60)).repeat(W, 1)
    assert bv[lat].mean() > 0.7 and np.abs(back - erp_gt)[:, bv & lat].max() < 1e-2


@given(sks.small_rotations(8), sks.rotations())
@settings(max_examples=8)
def test_perspective_rotation_flows(Qh, R):
    cam = Perspective(10, 80, R=R)
    flow, _ = rotation_flow(Qh, ERP(32, 64))
    gt, gt_valid = rotation_flow(Qh, cam)
    out, valid = erp_flow_to_perspective(flow, cam)
    assert bool(np.all(gt_valid[valid]))
    if valid.any():
        assert np.abs(out - gt)[:, valid].max() < 2e-2


def test_valid_mask_propagates():
    flow, _ = rotation_flow(Q, ERP(H, W))
    mask = np.ones((H, W), bool)
    mask[:, W // 2:] = False                                  # the right half (longitude > 0) is unknown
    cam = Perspective(16, 90)                      # looks at longitude 0: half its pixels read the right half
    out, valid = erp_flow_to_perspective(flow, cam, valid=mask)
    assert valid[:, :6].mean() > 0.9 and not valid[:, 9:].any()
    faces, fvalid = erp_flow_to_cubemap(flow, 8, valid=mask)
    assert not fvalid[1].any() and fvalid[3].mean() > 0.9      # face R (lon +90°) unknown, L known


@pytest.mark.parametrize("device", devices())
def test_torch(device):
    torch = pytest.importorskip("torch")
    flow, _ = rotation_flow(Q, ERP(H, W))
    cam = Perspective(12, 80, R=view_rotation(20, 10))
    ref, rvalid = erp_flow_to_perspective(flow, cam)
    ft = torch.tensor(flow, device=device, requires_grad=True)
    out, valid = erp_flow_to_perspective(ft, cam)
    assert out.device.type == device and out.dtype == torch.float64
    np.testing.assert_allclose(out.detach().cpu().numpy(), ref, atol=1e-10)
    np.testing.assert_array_equal(valid.cpu().numpy(), rvalid)
    out.sum().backward()
    assert ft.grad is not None and bool(torch.isfinite(ft.grad).all())
    faces, _ = erp_flow_to_cubemap(ft.detach()[None].float(), 8)
    assert faces.shape == (1, 6, 2, 8, 8) and faces.dtype == torch.float32


def test_errors():
    flow = np.zeros((2, 16, 32))
    with pytest.raises(TypeError, match="use erp_flow_to_tiles"):
        resample_flow(flow, ERP(16, 32), Cubemap(4))
    with pytest.raises(ValueError, match=r"flow must have shape \(\.\.\., 2, 8, 16\)"):
        resample_flow(flow, ERP(8, 16), ERP(8, 16))
    with pytest.raises(TypeError, match="camera must be a Perspective"):
        erp_flow_to_perspective(flow, ERP(8, 16))
    with pytest.raises(ValueError, match=r"valid must have shape \(\.\.\., 16, 32\)"):
        erp_flow_to_cubemap(flow, 4, valid=np.ones((8, 8), bool))
    with pytest.raises(ValueError, match=r"flows must have shape \(\.\.\., 6, 2, 4, 4\)"):
        cubemap_flow_to_erp(np.zeros((5, 2, 4, 4)), 16, 32)
    with pytest.raises(TypeError, match="tiles must be a TiledProjection"):
        erp_flow_to_tiles(flow, Perspective(4, 90))
