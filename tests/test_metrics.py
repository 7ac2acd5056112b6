"""EPE / SEPE / MPF RAD / Fl maps, the named protocols, the streaming accumulator (spherekit.metrics)."""

from __future__ import annotations

import importlib
import math
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from spherekit import R_ORTHO, erp_rays, pixel_grid, pixel_to_ray, ray_to_pixel, rotation_z, wrap_flow
from spherekit import strategies as sks
from spherekit.area import pixel_area
from spherekit.metrics import (
    PROTOCOLS,
    FlowMetricAccumulator,
    Protocol,
    angle_between,
    epe,
    fl_outliers,
    flow_metrics,
    mpf_rad,
    px_within,
    sepe,
    sepe_endpoints,
)
from spherekit.regions import region_masks

from .conftest import devices

# ---------------------------------------------------------------- helpers


def rot_flow(Q: np.ndarray, H: int, W: int) -> np.ndarray:
    """Flow of a camera rotation, from the contract: flow(d) = pix(Qᵀ d) − pix(d), du wrapped."""
    d = erp_rays(H, W)
    x, y = ray_to_pixel(d @ Q, H, W)  # rows of d @ Q are Qᵀ d
    gx, gy = pixel_grid(H, W)
    u = np.remainder(x - gx + W / 2, W) - W / 2
    return np.stack([u, y - gy])


def exact_rotation_angles(Q1: np.ndarray, Q2: np.ndarray, H: int, W: int) -> np.ndarray:
    """Angle between Q1ᵀ d and Q2ᵀ d at every pixel centre d."""
    d = erp_rays(H, W)
    return angle_between(d @ Q1, d @ Q2)


def crossing(flow: np.ndarray) -> np.ndarray:
    """Pixels whose endpoint row leaves [−0.5, H − 0.5] (crosses a pole)."""
    H = flow.shape[-2]
    y = np.arange(H)[:, None] + flow[..., 1, :, :]
    return (y < -0.5) | (y > H - 0.5)


def random_flows(seed: int, shape, scale: float = 3.0):
    rng = np.random.default_rng(seed)
    g = rng.uniform(-scale, scale, shape)
    p = g + rng.normal(0, 0.5, shape)
    return p, g


# ---------------------------------------------------------------- official fixtures


def test_sepe_official_matches_great_circle_distance(geometry_fixture):
    p, g = geometry_fixture["in_flow_pred"], geometry_fixture["in_flow"]
    ref = geometry_fixture["great_circle_distance"]
    s32 = sepe(p, g, endpoint="official")
    assert s32.dtype == np.float32 and s32.shape == ref.shape
    assert np.abs(s32 - ref).max() < 1e-6
    s64 = sepe(p.astype(np.float64), g.astype(np.float64), endpoint="official")
    assert np.abs(s64 - ref).max() < 1e-6
    # the "Cosine" variant of the official code loses ~5e-5 rad to float32 arccos
    assert np.abs(s64 - geometry_fixture["great_circle_distance_cosine"]).max() < 1e-4
    # calculate_veclen_spherical = SEPE of the flow against zero flow
    z = np.zeros_like(g, dtype=np.float64)
    assert np.abs(sepe(g.astype(np.float64), z, endpoint="official") - geometry_fixture["veclen_spherical"]).max() < 1e-6


def test_sepe_sphere_differs_from_official_exactly_beyond_the_poles(geometry_fixture):
    """The intended difference: clamped endpoints (official) vs endpoints continued across the pole."""
    p = geometry_fixture["in_flow_pred"].astype(np.float64)
    g = geometry_fixture["in_flow"].astype(np.float64)
    off = sepe(p, g, endpoint="official")
    sph = sepe(p, g, endpoint="sphere")
    cross = crossing(p) | crossing(g)
    assert 100 < cross.sum() < 200  # 137 of 2048 pixels cross a pole in this fixture
    np.testing.assert_allclose(sph[~cross], off[~cross], atol=1e-12)
    assert np.all(np.abs(sph - off)[cross] > 1e-4)
    # "sphere" is the angle between the rays pixel_to_ray(x + u, y + v)
    H, W = g.shape[-2:]
    x, y = pixel_grid(H, W)
    rp = pixel_to_ray(x + p[:, 0], y + p[:, 1], H, W)
    rg = pixel_to_ray(x + g[:, 0], y + g[:, 1], H, W)
    np.testing.assert_allclose(sph, angle_between(rp, rg), atol=1e-12)


def test_endpoint_rays_official_match_flow2endpoint(geometry_fixture):
    g = geometry_fixture["in_flow"]
    ends = geometry_fixture["flow2endpoint"]  # official (x wrapped, y clamped) endpoint coordinates
    H, W = g.shape[-2:]
    ref = pixel_to_ray(ends[:, 0].astype(np.float64), ends[:, 1].astype(np.float64), H, W)
    np.testing.assert_allclose(sepe_endpoints(g.astype(np.float64), endpoint="official"), ref, atol=2e-6)
    cross = crossing(g)
    sph = sepe_endpoints(g.astype(np.float64))
    assert np.all(np.linalg.norm(sph - ref, axis=-1)[~cross] < 2e-6)
    assert np.all(np.linalg.norm(sph - ref, axis=-1)[cross] > 1e-3)


@pytest.mark.parametrize("device", devices())
def test_torch_matches_fixture(geometry_fixture, device):
    torch = pytest.importorskip("torch")
    p = torch.from_numpy(geometry_fixture["in_flow_pred"]).to(device)
    g = torch.from_numpy(geometry_fixture["in_flow"]).to(device)
    s = sepe(p, g, endpoint="official")
    assert isinstance(s, torch.Tensor) and s.dtype == torch.float32 and s.device.type == device
    assert (s.cpu() - torch.from_numpy(geometry_fixture["great_circle_distance"])).abs().max() < 1e-6
    e = epe(p.double(), g.double())
    np.testing.assert_allclose(e.cpu().numpy(), epe(p.double().cpu().numpy(), g.double().cpu().numpy()), atol=1e-14)


# ---------------------------------------------------------------- sepe properties


@given(st.integers(0, 10_000), sks.erp_sizes(2, 24, ratio=None))
def test_sepe_zero_on_identical_and_symmetric(seed, size):
    H, W = size
    p, g = random_flows(seed, (2, 2, H, W), scale=H)  # large flows: many cross the poles
    for endpoint in ("sphere", "official", "torus"):
        assert np.all(sepe(g, g, endpoint=endpoint) == 0)
        a, b = sepe(p, g, endpoint=endpoint), sepe(g, p, endpoint=endpoint)
        np.testing.assert_allclose(a, b, atol=1e-12)
        assert np.all((a >= 0) & (a <= math.pi))


@given(st.integers(0, 10_000), sks.erp_sizes(2, 24, ratio=None))
def test_sepe_sphere_is_the_ray_angle(seed, size):
    """Everywhere, poles crossed or not, SEPE equals atan2(|a×b|, a·b) of the exact endpoint rays."""
    H, W = size
    p, g = random_flows(seed, (2, H, W), scale=H)
    np.testing.assert_allclose(sepe(p, g), angle_between(sepe_endpoints(p), sepe_endpoints(g)), atol=1e-11)
    x, y = pixel_grid(H, W)
    np.testing.assert_allclose(sepe_endpoints(p), pixel_to_ray(x + p[0], y + p[1], H, W), atol=1e-12)


@given(sks.small_rotations(10.0), sks.small_rotations(10.0), sks.erp_sizes(4, 32))
def test_sepe_exact_for_two_rotation_flows(Q1, Q2, size):
    H, W = size
    got = sepe(rot_flow(Q1, H, W), rot_flow(Q2, H, W))
    np.testing.assert_allclose(got, exact_rotation_angles(Q1, Q2, H, W), atol=1e-10)


@given(sks.small_rotations(10.0), sks.small_rotations(10.0), st.integers(4, 24), st.integers(0, 100))
def test_sepe_rotation_invariant_column_shift(Q1, Q2, H, k):
    """The same two motions seen in a view turned by k columns give the same angles, shifted by k."""
    W = 2 * H
    R = rotation_z(2 * math.pi * k / W)
    a = sepe(rot_flow(Q1, H, W), rot_flow(Q2, H, W))
    b = sepe(rot_flow(R.T @ Q1 @ R, H, W), rot_flow(R.T @ Q2 @ R, H, W))
    np.testing.assert_allclose(b, np.roll(a, -k, axis=1), atol=1e-10)


@given(sks.small_rotations(10.0), sks.small_rotations(10.0))
def test_sepe_rotation_invariant_orthogonal_view(Q1, Q2):
    """In the PriOr orthogonal view the same motions give the same angles at the same rays.

    Pixel e of the orthogonal view sees ray R_o e of the primitive view; the angle
    there is the exact angle at that ray, and the area-weighted mean over the
    sphere is the same in both views (up to quadrature error).
    """
    H, W = 48, 96
    R = np.asarray(R_ORTHO, dtype=np.float64)
    b = sepe(rot_flow(R.T @ Q1 @ R, H, W), rot_flow(R.T @ Q2 @ R, H, W))
    e = erp_rays(H, W) @ R.T  # R e for every pixel e
    np.testing.assert_allclose(b, angle_between(e @ Q1, e @ Q2), atol=1e-10)
    a = sepe(rot_flow(Q1, H, W), rot_flow(Q2, H, W))
    w = pixel_area(H, W)
    ma, mb = (w * a).sum() / (4 * math.pi), (w * b).sum() / (4 * math.pi)
    assert abs(ma - mb) <= 2e-3 * max(ma, 1e-9) + 1e-12


def test_sepe_against_spherekit_rotation_flow():
    """Cross-check the local helper with spherekit.flowfields.rotation_flow when it is available."""
    ff = pytest.importorskip("spherekit.flowfields")
    from spherekit import random_rotation

    Q1, Q2 = random_rotation(2, max_angle=math.radians(10), seed=3)
    H, W = 32, 64
    f1 = np.asarray(ff.rotation_flow(Q1, H, W))
    np.testing.assert_allclose(f1, rot_flow(Q1, H, W), atol=1e-9)
    got = sepe(f1, np.asarray(ff.rotation_flow(Q2, H, W)))
    np.testing.assert_allclose(got, exact_rotation_angles(Q1, Q2, H, W), atol=1e-9)
    p, _ = random_flows(2, (2, H, W), scale=H)
    np.testing.assert_allclose(sepe_endpoints(p), np.moveaxis(np.asarray(ff.endpoint_rays(p)), -3, -1), atol=1e-12)


@pytest.mark.parametrize("d", [1e-3, 1e-1, 10.0])
def test_sepe_float32_against_float64(d):
    """float32 SEPE is accurate to ~1e-5 relative (no cancellation in x + u), unlike float32 ray angles."""
    rng = np.random.default_rng(7)
    H, W = 128, 256
    g = rng.uniform(-20, 20, (2, H, W)).astype(np.float32)
    p = (g + rng.normal(0, d, (2, H, W))).astype(np.float32)
    ref = sepe(p.astype(np.float64), g.astype(np.float64))
    s32 = sepe(p, g)
    ok = (~(crossing(p) | crossing(g))) & (ref > 0)
    rel = np.abs(s32 - ref)[ok] / ref[ok]
    assert rel.max() < 2e-5
    assert np.abs(s32 - ref).max() < 1e-6  # pole-crossing pixels: absolute accuracy
    naive = angle_between(sepe_endpoints(p), sepe_endpoints(g))  # float32 rays from x + u
    assert (np.abs(naive - ref)[ok] / ref[ok]).max() > 10 * rel.max()


def test_sepe_near_antipodal_float32():
    H, W = 64, 128
    rng = np.random.default_rng(1)
    g = np.zeros((2, H, W), np.float32)
    p = g.copy()
    p[0] = W / 2
    p[1] = rng.uniform(-1e-3, 1e-3, (H, W))
    ref = sepe(p.astype(np.float64), g.astype(np.float64))
    assert np.abs(sepe(p, g) - ref).max() < 1e-6
    row = H // 2
    # half a turn of longitude at latitude φ: the path over the nearer pole, π − 2|φ|
    lat = math.pi / 2 - (row + 0.5) * math.pi / H
    assert abs(ref[row, 0] - (math.pi - 2 * abs(lat))) < 1e-3


@pytest.mark.parametrize("device", devices())
def test_sepe_torch_autograd(device):
    torch = pytest.importorskip("torch")
    g = torch.zeros(1, 2, 6, 12, dtype=torch.float64, device=device)
    p = g.clone().requires_grad_(True)
    sepe(p, g).sum().backward()
    assert torch.isfinite(p.grad).all()  # no NaN gradient at zero error
    p = (torch.randn(1, 2, 6, 12, dtype=torch.float64, device=device) * 2).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda a: sepe(a, g), (p,))


# ---------------------------------------------------------------- EPE, wrap, thresholds, Fl


def test_epe_and_wrap_at_half_width():
    H, W = 4, 8
    g = np.zeros((2, H, W))
    p = g.copy()
    g[0] = -W / 2
    p[0] = W / 2  # the same motion: half a turn either way
    assert np.all(epe(p, g) == W)
    assert np.all(epe(p, g, wrap=True) == 0)
    assert np.all(sepe(p, g) < 1e-12)
    w = wrap_flow(p)
    assert np.all(w[0] == -W / 2) and np.all(w[1] == p[1])


@given(st.integers(0, 10_000))
def test_wrap_flow_range_and_sepe_invariance(seed):
    rng = np.random.default_rng(seed)
    W = 16
    f = rng.uniform(-3 * W, 3 * W, (2, 4, W))
    w = wrap_flow(f)
    assert np.all((w[0] >= -W / 2) & (w[0] < W / 2))
    np.testing.assert_allclose(np.remainder(w[0] - f[0], W) % W, 0, atol=1e-9)
    np.testing.assert_allclose(sepe(w, np.zeros_like(f)), sepe(f, np.zeros_like(f)), atol=1e-9)


def test_px_within_and_fl_outliers():
    g = np.zeros((2, 1, 5))
    g[0] = [0.0, 100.0, 40.0, 10.0, 2.0]
    p = g.copy()
    p[0] += [0.5, 4.0, 4.0, 2.9, 3.5]
    e = epe(p, g)
    assert px_within(e, 1).tolist() == [[True, False, False, False, False]]
    assert px_within(e, 3).tolist() == [[True, False, False, True, False]]
    assert fl_outliers(p, g).tolist() == [[False, False, True, False, True]]
    assert fl_outliers(p, g, abs_px=3.6).tolist() == [[False, False, True, False, False]]
    assert fl_outliers(p, g, rel=0.01).tolist() == [[False, True, True, False, True]]


def test_fl_outliers_definition():
    rng = np.random.default_rng(3)
    g = rng.uniform(-50, 50, (2, 16, 32))
    p = g + rng.normal(0, 4, g.shape)
    e = np.linalg.norm(p - g, axis=0)
    mag = np.linalg.norm(g, axis=0)
    np.testing.assert_array_equal(fl_outliers(p, g), (e > 3) & (e / mag > 0.05))


# ---------------------------------------------------------------- other papers' definitions


def mpf_reference(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """MPF-Net's calculate_great_circle_distance (compair_different_optical_flow_*.py), per pixel, any size."""
    H, W = pred.shape[-2:]
    h, w = np.meshgrid(np.arange(H), np.arange(W), indexing="ij")
    theta = ((w + 0.5) / W * 2 - 1) * math.pi
    phi = ((h + 0.5) / H * 2 - 1) * math.pi / 2

    def rays(f):
        t = theta + f[0] / (W / 2) * math.pi
        ph = phi + f[1] / (H / 2) * math.pi  # the quirk: 2π/H per row
        return np.stack([np.cos(ph) * np.cos(t), np.sin(ph), np.cos(ph) * np.sin(t)])

    dot = np.clip((rays(pred) * rays(gt)).sum(0), -1, 1)
    return np.arccos(dot) * W / (2 * math.pi)


def tanimg_reference(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """TanImg's EPE_mat(spherical=True): flow_warp_meshgrid + erp2sph + haversine (arctan2 form)."""
    H, W = pred.shape[-2:]
    x, y = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))

    def sph(f):
        u, v = x + f[0], y + f[1]
        u = np.where(u >= W - 0.5, u - W, u)
        u = np.where(u < -0.5, u + W, u)
        v = np.where(v >= H - 0.5, v - H, v)
        v = np.where(v < -0.5, v + H, v)
        return u * (2 * np.pi / W) + np.pi / W - np.pi, -(v * (np.pi / H) + np.pi / H * 0.5) + 0.5 * np.pi

    t1, p1 = sph(gt)
    t2, p2 = sph(pred)
    a = np.sin((p2 - p1) * 0.5) ** 2 + np.cos(p1) * np.cos(p2) * np.sin((t2 - t1) * 0.5) ** 2
    return np.abs(2 * np.arctan2(np.sqrt(a), np.sqrt(1 - a)))


@given(st.integers(0, 10_000), sks.erp_sizes(4, 24))
def test_mpf_rad_matches_the_mpf_code(seed, size):
    H, W = size
    p, g = random_flows(seed, (2, H, W), scale=H / 2)
    ref = mpf_reference(p, g)
    got = mpf_rad(p, g)
    big = ref > 1e-3
    np.testing.assert_allclose(got[big], ref[big], rtol=1e-7)
    np.testing.assert_allclose(got, ref, atol=1e-5)


def test_mpf_vertical_quirk():
    H, W = 16, 32
    g = np.zeros((2, H, W))
    vert, horiz = g.copy(), g.copy()
    vert[1] = 1.0
    horiz[0] = 1.0
    px = W / (2 * math.pi)
    assert np.allclose(mpf_rad(vert, g), 2.0)  # one row counts as two equatorial pixels
    assert np.allclose(sepe(vert, g) * px, 1.0)  # one row is π/H = one equatorial pixel (W = 2H)
    np.testing.assert_allclose(mpf_rad(horiz, g), sepe(horiz, g) * px, rtol=1e-12)  # horizontal is exact


@given(st.integers(0, 10_000), sks.erp_sizes(4, 24))
def test_torus_matches_the_tanimg_code(seed, size):
    H, W = size
    p, g = random_flows(seed, (2, H, W), scale=H / 3)  # |v| < H: TanImg wraps once
    ref = tanimg_reference(p, g)
    got = sepe(p, g, endpoint="torus")
    np.testing.assert_allclose(got, ref, atol=1e-7)
    assert (crossing(p) | crossing(g)).any() or H > 20


# ---------------------------------------------------------------- summary and protocols


def _dataset(n=4, H=16, W=32, seed=0):
    rng = np.random.default_rng(seed)
    g = rng.uniform(-4, 4, (n, 2, H, W))
    p = g + rng.normal(0, 1.5, g.shape)
    return p, g


def test_prior_protocol_reproduces_evaluate_py(geometry_fixture):
    """validate_MPF_regions: EPE = mean over all pixels; sd = mean of per-image region means (×1000 in tables)."""
    p1, g1 = geometry_fixture["in_flow_pred"][0], geometry_fixture["in_flow"][0]
    p2 = g1 + 0.3 * (p1 - g1) + 0.2
    pred = np.stack([p1, p2]).astype(np.float64)
    gt = np.stack([g1, g1]).astype(np.float64)
    r = flow_metrics(pred, gt, protocol="prior")
    masks = {"all": np.ones((32, 64), bool), "equator": ~geometry_fixture["polemask_A"][0].astype(bool),
             "poles": geometry_fixture["polemask_A"][0].astype(bool),
             "center": geometry_fixture["polemask_B"][0].astype(bool)}
    sd_img = [geometry_fixture["great_circle_distance"][0].astype(np.float64),
              sepe(p2.astype(np.float64), g1.astype(np.float64), endpoint="official")]
    epe_img = [np.linalg.norm(pred[i] - gt[i], axis=0) for i in range(2)]
    for name, m in masks.items():
        assert abs(r[name]["epe"] - np.concatenate([e[m] for e in epe_img]).mean()) < 1e-12
        sd = np.mean([s[m].mean() for s in sd_img])
        assert abs(r[name]["sepe"] - 1000 * sd) < 1e-3  # float32 fixture, printed ×1000
    assert r.protocol.endpoint == "official" and r.protocol.unit == "mrad"
    assert set(r.values) == {"all", "equator", "poles", "center"}


def test_table1_equator_example_units():
    """PriOr-Flow Table 1: equator EPE 1.09 px ↔ SEPE 6.29 (mrad) at 1024×512 — consistent, explained.

    One equatorial pixel is 2π/1024 = 6.136 mrad, so 1.09 px would be 6.69 mrad if every
    error were horizontal at φ = 0. Over |φ| ≤ 45° a horizontal pixel spans only cos φ of
    that (mean 0.900), a vertical one all of it: the ratio SEPE / (EPE·2π/W) lies in
    [0.900, 1] — 0.951 for isotropic errors (measured here), 0.940 in the table.
    """
    H, W = 512, 1024
    rng = np.random.default_rng(11)
    g = rng.uniform(-5, 5, (1, 2, H, W))
    r_px = rng.uniform(0, 2 * 1.09, (H, W))
    ang = rng.uniform(0, 2 * np.pi, (H, W))
    p = g + np.stack([r_px * np.cos(ang), r_px * np.sin(ang)])[None]
    res = flow_metrics(p, g, protocol="prior", regions=("equator",))
    eq = res["equator"]
    assert abs(eq["epe"] - 1.09) < 0.01
    ratio = eq["sepe"] / (eq["epe"] * 2 * math.pi / W * 1000)
    assert abs(ratio - 0.951) < 0.003
    table = 6.29 / (1.09 * 2 * math.pi / W * 1000)
    lat = math.pi / 2 - (np.arange(H) + 0.5) * math.pi / H
    mean_cos = np.cos(lat[np.abs(lat) <= math.pi / 4]).mean()
    assert mean_cos < table < 1.0 and abs(mean_cos - 0.900) < 1e-3


def test_units_and_aggregations():
    p, g = _dataset()
    W = g.shape[-1]
    rad = flow_metrics(p, g)["all"]["sepe"]
    assert abs(flow_metrics(p, g, unit="mrad")["all"]["sepe"] - 1000 * rad) < 1e-9
    assert abs(flow_metrics(p, g, unit="deg")["all"]["sepe"] - math.degrees(rad)) < 1e-9
    assert abs(flow_metrics(p, g, unit="px_equator")["all"]["sepe"] - rad * W / (2 * math.pi)) < 1e-9
    # direct definitions
    e = np.linalg.norm(p - g, axis=1)
    s = sepe(p, g)
    r = flow_metrics(p, g)
    assert abs(r["all"]["epe"] - e.mean()) < 1e-12 and abs(r["all"]["sepe"] - s.mean()) < 1e-12
    assert abs(r["all"]["px1"] - (e < 1).mean()) < 1e-12 and abs(r["all"]["px5"] - (e < 5).mean()) < 1e-12
    assert abs(r["all"]["fl_all"] - fl_outliers(p, g).mean()) < 1e-12
    poles = region_masks(16, 32)["poles"]
    assert abs(r["poles"]["epe"] - e[:, poles].mean()) < 1e-12
    assert r.counts["poles"] == {"images": 4, "pixels": 4 * int(poles.sum())}


def test_pixels_vs_images_aggregation_with_valid_masks():
    p, g = _dataset(n=2)
    valid = np.zeros((2, 16, 32), bool)
    valid[0] = True
    valid[1, :2, :3] = True  # image 1: only 6 valid pixels
    e = np.linalg.norm(p - g, axis=1)
    by_pixels = flow_metrics(p, g, valid=valid)["all"]["epe"]
    by_images = flow_metrics(p, g, valid=valid, aggregation="images")["all"]["epe"]
    assert abs(by_pixels - e[valid].mean()) < 1e-12
    assert abs(by_images - (e[0].mean() + e[1][valid[1]].mean()) / 2) < 1e-12
    mixed = flow_metrics(p, g, valid=valid, aggregation={"sepe": "images"})["all"]
    assert mixed["epe"] == by_pixels
    # an image without valid pixels in a region does not enter the per-image mean
    r = flow_metrics(p, g, valid=valid, aggregation="images", regions=("all", "poles"))
    assert r.counts["poles"]["images"] == 2 and r.counts["all"]["pixels"] == 512 + 6
    only_top = valid.copy()
    only_top[1] = False
    only_top[1, 7, 0] = True  # equator row: image 1 has no polar pixel
    r = flow_metrics(p, g, valid=only_top, aggregation="images", regions=("poles",))
    assert r.counts["poles"]["images"] == 1
    assert abs(r["poles"]["epe"] - e[0][region_masks(16, 32)["poles"]].mean()) < 1e-12


def test_area_weighting():
    H, W = 32, 64
    g = np.zeros((1, 2, H, W))
    lat = math.pi / 2 - (np.arange(H) + 0.5) * math.pi / H
    p = g.copy()
    p[0, 1] = np.abs(np.sin(lat))[:, None]  # vertical error |sin φ| px: larger near the poles
    a = pixel_area(H, W)
    r = flow_metrics(p, g, area_weighted=True)
    e = p[0, 1]
    assert abs(r["all"]["epe"] - (a * e).sum() / a.sum()) < 1e-12
    assert r["all"]["epe"] < flow_metrics(p, g)["all"]["epe"]  # poles count less by area
    assert abs(r["all"]["epe"] - 0.5) < 2e-3  # ∫|z| dΩ / 4π = 1/2
    const = flow_metrics(g + 1.0, g, area_weighted=True)["all"]["epe"]
    assert abs(const - math.sqrt(2)) < 1e-12


def test_invalid_and_nan_ground_truth():
    p, g = _dataset(n=1)
    g = g.copy()
    g[0, 0, 3, 4] = np.nan
    r = flow_metrics(p, g)
    assert math.isfinite(r["all"]["epe"]) and r.counts["all"]["pixels"] == 16 * 32 - 1
    none = flow_metrics(p, g, valid=np.zeros((16, 32), bool))
    assert math.isnan(none["all"]["epe"]) and none.counts["all"] == {"images": 0, "pixels": 0}


def test_tanimg_protocol():
    p, g = _dataset(n=3, seed=5)
    g = g.copy()
    g[:, :, 0, :] = 0.0  # zero ground truth: not "available" in the TanImg code
    r = flow_metrics(p, g, protocol="tanimg")
    per_img = []
    for i in range(3):
        ok = (g[i, 0] != 0) | (g[i, 1] != 0)
        per_img.append(tanimg_reference(p[i], g[i])[ok].mean())
    assert abs(r["all"]["sepe"] - np.mean(per_img)) < 1e-9
    assert r.counts["all"]["pixels"] == 3 * 15 * 32


def test_mpf_protocol():
    p, g = _dataset(n=3, seed=6)
    r = flow_metrics(p, g, protocol="mpf")
    assert abs(r["all"]["sepe"] - np.mean([mpf_reference(p[i], g[i]).mean() for i in range(3)])) < 1e-9
    assert abs(r["all"]["epe"] - np.mean([np.linalg.norm(p[i] - g[i], axis=0).mean() for i in range(3)])) < 1e-12


def test_protocol_overrides_and_presets():
    p, g = _dataset(n=1)
    r = flow_metrics(p, g, protocol="prior", unit="rad", regions=["all"])
    assert r.protocol.unit == "rad" and r.protocol.endpoint == "official" and list(r.values) == ["all"]
    assert PROTOCOLS["prior"].aggregation_of("epe") == "pixels" and PROTOCOLS["prior"].aggregation_of("sepe") == "images"
    assert PROTOCOLS["spherekit"].area_weighted and PROTOCOLS["spherekit"].epe_wrap
    custom = Protocol(name="mine", unit="deg", regions=("poles",))
    assert flow_metrics(p, g, protocol=custom).protocol == custom
    assert set(r.as_dict()) == {f"all/{k}" for k in ("epe", "sepe", "px1", "px3", "px5", "fl_all")}
    assert "protocol=prior" in str(r)


def test_protocol_errors():
    with pytest.raises(ValueError, match="unit must be one of"):
        Protocol(unit="px")
    with pytest.raises(ValueError, match="aggregation must be one of"):
        Protocol(aggregation="mean")
    with pytest.raises(ValueError, match="aggregation mapping keys"):
        Protocol(aggregation={"aepe": "images"})
    with pytest.raises(ValueError, match="aggregation of 'sepe'"):
        Protocol(aggregation={"sepe": "dataset"})
    with pytest.raises(TypeError, match="aggregation must be a string or a mapping"):
        Protocol(aggregation=3)
    with pytest.raises(ValueError, match="endpoint must be one of"):
        Protocol(endpoint="clamp")
    with pytest.raises(ValueError, match="regions must be distinct names"):
        Protocol(regions=("all", "arctic"))
    with pytest.raises(ValueError, match="regions must be distinct names"):
        Protocol(regions=("all", "all"))
    with pytest.raises(TypeError, match="area_weighted must be a bool"):
        Protocol(area_weighted=1)
    with pytest.raises(ValueError, match="polar_lat_deg"):
        Protocol(polar_lat_deg=95)
    with pytest.raises(ValueError, match="protocol must be one of"):
        flow_metrics(np.zeros((2, 4, 8)), np.zeros((2, 4, 8)), protocol="raft")
    with pytest.raises(TypeError, match="protocol must be a name"):
        FlowMetricAccumulator(protocol=3)


def test_metric_input_errors():
    z = np.zeros((2, 4, 8))
    with pytest.raises(ValueError, match=r"pred must have shape \(\.\.\., 2, H, W\)"):
        sepe(np.zeros((3, 4, 8)), z)
    with pytest.raises(ValueError, match="same shape"):
        epe(np.zeros((1, 2, 4, 8)), z)
    with pytest.raises(TypeError, match="gt must be a real floating or integer array, got dtype bool"):
        sepe(z, z.astype(bool))
    with pytest.raises(TypeError, match="gt must be a real floating or integer array, got dtype complex128"):
        epe(z, z.astype(complex))
    with pytest.raises(TypeError, match="pred must be a numpy array or a torch tensor"):
        sepe(z.tolist(), z)
    with pytest.raises(ValueError, match="endpoint must be one of"):
        sepe(z, z, endpoint="clamp")
    with pytest.raises(ValueError, match="a must have shape"):
        angle_between(np.zeros((4, 2)), np.zeros((4, 3)))
    torch = pytest.importorskip("torch")
    with pytest.raises(TypeError, match="same array type"):
        sepe(torch.zeros(2, 4, 8), z)
    with pytest.raises(TypeError, match="pred must be a real floating or integer tensor, got dtype torch.bool"):
        epe(torch.zeros(2, 4, 8, dtype=torch.bool), torch.zeros(2, 4, 8))


def test_integer_flows_are_measured_as_floats():
    """The one flow rule (`check_flow`): integer flows are exact pixel values, measured in float."""
    rng = np.random.default_rng(1)
    p, g = rng.integers(-5, 6, (2, 4, 8)), rng.integers(-5, 6, (2, 4, 8))
    np.testing.assert_array_equal(epe(p, g), epe(p.astype(float), g.astype(float)))
    np.testing.assert_allclose(sepe(p, g), sepe(p.astype(float), g.astype(float)), rtol=0, atol=0)


def test_accumulator_errors():
    acc = FlowMetricAccumulator()
    with pytest.raises(RuntimeError, match="before any update"):
        acc.compute()
    z = np.zeros((1, 2, 4, 8))
    acc.update(z, z)
    with pytest.raises(ValueError, match="same size"):
        acc.update(np.zeros((1, 2, 8, 16)), np.zeros((1, 2, 8, 16)))
    with pytest.raises(ValueError, match="valid must have shape"):
        acc.update(z, z, valid=np.ones((4, 9), bool))
    with pytest.raises(ValueError, match="does not broadcast"):
        acc.update(np.zeros((2, 2, 4, 8)), np.zeros((2, 2, 4, 8)), valid=np.ones((3, 4, 8), bool))
    with pytest.raises(ValueError, match="same shape"):
        acc.update(z, np.zeros((2, 2, 4, 8)))
    assert acc.n_images == 1
    with pytest.raises(ValueError, match="rows must have shape"):
        acc.summarise(np.zeros((1, 2, 3)), (4, 8))


# ---------------------------------------------------------------- streaming == one-shot


@pytest.mark.parametrize("protocol", ["default", "spherekit", "prior", "mpf", "tanimg"])
def test_streaming_equals_one_shot_numpy(protocol):
    p, g = _dataset(n=5, H=12, W=20, seed=9)
    valid = np.random.default_rng(2).uniform(size=(5, 12, 20)) > 0.2
    one = flow_metrics(p, g, valid=valid, protocol=protocol)
    for splits in ([1, 1, 1, 1, 1], [2, 3], [4, 1]):
        acc = FlowMetricAccumulator(protocol)
        i = 0
        for s in splits:
            acc.update(p[i:i + s], g[i:i + s], valid[i:i + s])
            i += s
        assert acc.compute().values == one.values  # bit for bit
        assert acc.compute().counts == one.counts
    acc.reset()
    assert acc.n_images == 0
    acc.update(p[:1], g[:1], valid[:1])
    assert acc.compute().values == flow_metrics(p[:1], g[:1], valid=valid[:1], protocol=protocol).values


@pytest.mark.parametrize("device", devices())
def test_streaming_equals_one_shot_torch(device):
    torch = pytest.importorskip("torch")
    p, g = _dataset(n=5, H=12, W=20, seed=4)
    pt = torch.tensor(p, dtype=torch.float32, device=device, requires_grad=True)
    gt = torch.tensor(g, dtype=torch.float32, device=device)
    valid = torch.rand(5, 1, 12, 20, generator=torch.Generator().manual_seed(0)).to(device) > 0.1
    for protocol in ("default", "prior"):
        one = flow_metrics(pt, gt, valid=valid, protocol=protocol, aggregation="images")
        acc = FlowMetricAccumulator(protocol, aggregation="images")
        acc.update(pt[:3], gt[:3], valid[:3])
        acc.update(pt[3:], gt[3:], valid[3:])
        assert acc.compute().values == one.values
        assert acc._rows[0].device.type == device and not acc._rows[0].requires_grad
    # torch float32 and numpy float64 agree to float32 accuracy
    ref = flow_metrics(p.astype(np.float32).astype(np.float64), g.astype(np.float32).astype(np.float64),
                       valid=valid.cpu().numpy()[:, 0])
    got = flow_metrics(pt, gt, valid=valid)
    for k, v in ref["all"].items():
        assert abs(got["all"][k] - v) < 1e-5 * max(1.0, abs(v))


def test_batch_shapes():
    p, g = _dataset(n=6)
    flat = flow_metrics(p, g, aggregation="images")
    nested = flow_metrics(p.reshape(2, 3, 2, 16, 32), g.reshape(2, 3, 2, 16, 32), aggregation="images")
    single = flow_metrics(p[0], g[0])
    assert flat.values == nested.values
    assert single.counts["all"]["images"] == 1


# ---------------------------------------------------------------- cached regions, row blocks


def test_flow_metrics_repeated_calls_hit_the_cache(monkeypatch):
    from spherekit.metrics import accumulator as acc_mod

    monkeypatch.setattr(acc_mod, "_STATIC", acc_mod.LRUCache(4))
    p, g = _dataset(n=3, seed=12)
    valid = np.random.default_rng(3).uniform(size=(3, 16, 32)) > 0.3
    for protocol in ("prior", "spherekit"):
        first = flow_metrics(p, g, valid=valid, protocol=protocol)  # builds the masks
        n = len(acc_mod._STATIC)
        second = flow_metrics(p, g, valid=valid, protocol=protocol)  # reuses them
        assert len(acc_mod._STATIC) == n
        assert second.values == first.values and second.counts == first.counts
    st = acc_mod._static(PROTOCOLS["prior"], 16, 32, p)
    assert not st.masks.flags.writeable and not st.den.flags.writeable  # shared: read-only


def test_cached_regions_are_keyed_by_size_and_region_fields(monkeypatch):
    """A cached entry for one size / region choice is never used for another."""
    from spherekit.metrics import accumulator as acc_mod

    monkeypatch.setattr(acc_mod, "_STATIC", acc_mod.LRUCache(4))
    variants = [
        {"H": 16, "W": 32}, {"H": 8, "W": 16}, {"H": 16, "W": 32, "polar_lat_deg": 30.0},
        {"H": 16, "W": 32, "polar_lat_deg": 60}, {"H": 12, "W": 24, "rounding": "official"},
        {"H": 12, "W": 24, "rounding": "center"}, {"H": 16, "W": 32, "regions": ("poles", "all")},
        {"H": 16, "W": 32, "area_weighted": True}, {"H": 16, "W": 32, "regions": ("center",), "polar_lat_deg": 30.0},
    ]
    warm = []
    for v in variants:  # more variants than the cache holds: entries are evicted and rebuilt
        kw = dict(v)
        H, W = kw.pop("H"), kw.pop("W")
        p, g = _dataset(n=2, H=H, W=W, seed=H)
        r = flow_metrics(p, g, **kw)
        masks = region_masks(H, W, kw.get("polar_lat_deg", 45.0), rounding=kw.get("rounding", "center"))
        e = np.linalg.norm(p - g, axis=1)
        for region in r.values:
            m = masks[region]
            assert r.counts[region]["pixels"] == 2 * int(m.sum())
            if not kw.get("area_weighted"):
                assert abs(r[region]["epe"] - e[:, m].mean()) < 1e-12
        warm.append(r)
    for v, r in zip(variants, warm, strict=False):  # each one again from a cold cache: the same numbers
        acc_mod._STATIC.clear()
        kw = dict(v)
        H, W = kw.pop("H"), kw.pop("W")
        p, g = _dataset(n=2, H=H, W=W, seed=H)
        cold = flow_metrics(p, g, **kw)
        assert cold.values == r.values and cold.counts == r.counts
    assert warm[2].counts["poles"] != warm[0].counts["poles"] != warm[3].counts["poles"]


@pytest.mark.parametrize("device", devices())
@pytest.mark.parametrize("protocol", ["default", "spherekit", "prior", "mpf", "tanimg"])
def test_torch_input_matches_numpy_input(protocol, device):
    torch = pytest.importorskip("torch")
    p, g = _dataset(n=3, seed=13)
    g = g.copy()
    g[1, :, 2, :5] = 0.0  # zero ground truth (invalid for tanimg)
    g[2, 0, 5, 7] = np.nan
    valid = np.random.default_rng(4).uniform(size=(3, 16, 32)) > 0.25
    for v in (None, valid):
        ref = flow_metrics(p, g, valid=v, protocol=protocol)
        vt = None if v is None else torch.tensor(v, device=device)
        for _ in range(2):  # the second call uses the cached device masks
            got = flow_metrics(torch.tensor(p, device=device), torch.tensor(g, device=device), valid=vt,
                               protocol=protocol)
            assert got.counts == ref.counts
            for k, x in ref.as_dict().items():
                assert abs(got.as_dict()[k] - x) <= 1e-12 * max(1.0, abs(x)), k


@pytest.mark.parametrize("block", [1, 32, 3 * 32, 5 * 32 + 7, 1 << 20])
def test_row_blocks_match_the_definitions(monkeypatch, block):
    """Region sums over row blocks of any size (one row, uneven last block, one block) are the definitions."""
    from spherekit.metrics import accumulator as acc_mod

    monkeypatch.setattr(acc_mod, "_BLOCK_PIXELS", {"numpy": block, "cpu": block, "device": block})
    p, g = _dataset(n=2, seed=14)
    valid = np.random.default_rng(6).uniform(size=(2, 16, 32)) > 0.3
    e = np.linalg.norm(p - g, axis=1)
    s = sepe(p, g)
    fl = fl_outliers(p, g)
    a = np.broadcast_to(pixel_area(16, 32), valid.shape)
    masks = region_masks(16, 32)
    for v in (None, valid):
        ok = np.ones_like(valid) if v is None else v
        for weighted in (False, True):
            r = flow_metrics(p, g, valid=v, area_weighted=weighted)
            for region in ("all", "equator", "poles"):
                sel = ok & masks[region]
                w = a[sel] if weighted else np.ones(int(sel.sum()))
                assert r.counts[region]["pixels"] == int(sel.sum())
                for name, ref in (("epe", e), ("sepe", s), ("px1", e < 1), ("px3", e < 3), ("fl_all", fl)):
                    want = (w * ref[sel]).sum() / w.sum()
                    assert abs(r[region][name] - want) < 1e-12, (region, name, weighted, v is None)


def test_all_valid_mask_equals_no_mask():
    p, g = _dataset(n=3, seed=15)
    for protocol in ("prior", "spherekit", "tanimg"):
        a = flow_metrics(p, g, protocol=protocol)
        b = flow_metrics(p, g, valid=np.ones((16, 32), bool), protocol=protocol)
        assert a.values == b.values and a.counts == b.counts


# ---------------------------------------------------------------- torchmetrics wrapper


def test_torchmetrics_wrapper_optional(monkeypatch):
    """spherekit.metrics never needs torchmetrics; the wrapper says clearly when it is missing."""
    monkeypatch.setitem(sys.modules, "torchmetrics", None)
    import spherekit.metrics.torchmetrics as tmw

    tmw = importlib.reload(tmw)
    try:
        assert not tmw.HAS_TORCHMETRICS
        with pytest.raises(ImportError, match="pip install torchmetrics"):
            from spherekit.metrics.torchmetrics import SphericalFlowMetrics  # noqa: F401
        importlib.reload(importlib.import_module("spherekit.metrics"))
    finally:
        monkeypatch.undo()
        importlib.reload(tmw)


def test_torchmetrics_wrapper_matches_accumulator():
    pytest.importorskip("torchmetrics")
    torch = pytest.importorskip("torch")
    from spherekit.metrics.torchmetrics import SphericalFlowMetrics

    p, g = _dataset(n=4, seed=8)
    pt, gt = torch.tensor(p), torch.tensor(g)
    m = SphericalFlowMetrics("prior")
    m.update(pt[:1], gt[:1])
    m.update(pt[1:], gt[1:])
    out = m.compute()
    ref = flow_metrics(pt, gt, protocol="prior").as_dict()
    assert set(out) == set(ref)
    for k in ref:
        assert float(out[k]) == ref[k]
    m.reset()
    with pytest.raises(RuntimeError, match="before any update"):
        m.compute_result()


@pytest.mark.parametrize("protocol", ["prior", "spherekit", "mpf"])
def test_per_image_metrics_are_each_images_flow_metrics(protocol):
    """`FlowMetricAccumulator.per_image()` summarises the kept rows one image at a time: the same numbers as
    `flow_metrics` of that image alone (valid masks and NaN predictions included)."""
    from spherekit.metrics import FlowMetricAccumulator, flow_metrics

    rng = np.random.default_rng(3)
    gt = rng.normal(size=(3, 2, 8, 16)).astype(np.float32)
    pred = gt + rng.normal(scale=0.3, size=gt.shape).astype(np.float32)
    pred[2, :, 0, 0] = np.nan  # a NaN prediction in a polar row
    valid = rng.random((3, 8, 16)) > 0.2
    acc = FlowMetricAccumulator(protocol)
    acc.update(pred[:2], gt[:2], valid[:2])
    acc.update(pred[2:], gt[2:], valid[2:])
    got = acc.per_image()
    assert len(got) == 3
    for i, m in enumerate(got):
        want = flow_metrics(pred[i], gt[i], valid=valid[i], protocol=protocol)
        assert m.counts == want.counts
        for region, values in want.values.items():
            for name, v in values.items():
                assert m.values[region][name] == pytest.approx(v, rel=1e-12, nan_ok=True), (i, region, name)
    with pytest.raises(RuntimeError, match="before any update"):
        FlowMetricAccumulator(protocol).per_image()
