"""Flow fields: endpoints, wrapping, warping, conversion between rotated views, angular displacement.

Accuracy numbers are printed (``pytest -s``) and asserted against the targets
of issue 3; ``docs/flows.md`` quotes them.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import spherekit as sk
from spherekit import _displacement as _disp
from spherekit import strategies as sks
from spherekit.flowfields import (
    angular_velocity_to_flow,
    convert_flow,
    endpoint_rays,
    flow_endpoints,
    flow_to_angular_velocity,
    flow_to_orthogonal,
    flow_to_primitive,
    rotation_flow,
    warp_erp,
    wrap_flow,
)
from spherekit.metrics import sepe

from .conftest import devices

torch = pytest.importorskip("torch")


# ---------------------------------------------------------------------------------------------- helpers
def _angle(a, b):
    """Geodesic angle between ray fields ``(..., 3, H, W)``: ``atan2(|a × b|, a · b)`` (any lengths)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    c = np.cross(a, b, axis=-3)
    return np.arctan2(np.linalg.norm(c, axis=-3), np.sum(a * b, axis=-3))


def _endpoint_error_px(f, g):
    """Endpoint error of two flows as a geodesic angle in equatorial-pixel equivalents (angle · W / 2π)."""
    W = np.shape(f)[-1]
    return _angle(endpoint_rays(f), endpoint_rays(g)) * W / (2 * np.pi)


def _grid(H, W):
    x, y = sk.pixel_grid(H, W)
    return np.asarray(x), np.asarray(y)


def _smooth_motion(H, W, A, b, scale):
    """A flow that is smooth on the sphere: rotation vectors ``ω(d) = scale·(A d + b)`` applied at each ray."""
    d = np.moveaxis(sk.erp_rays(H, W), -1, 0)                   # (3, H, W)
    omega = scale * (np.einsum("ij,jhw->ihw", A, d) + b[:, None, None])
    return angular_velocity_to_flow(omega)


def _canonical(flow):
    return wrap_flow(flow, across_poles=True)


def _t(a, dtype=None):
    return torch.from_numpy(np.array(a, dtype=dtype, copy=True))


# ---------------------------------------------------------------------------------------------- acceptance
def test_convert_rotation_flow_acceptance_256x512():
    """convert_flow(rotation_flow(Q), R) == rotation_flow(Rᵀ Q R): seam and poles included, < 0.05 px."""
    H, W = 256, 512
    Qs = sk.random_rotation(12, max_angle=np.radians(10.0), seed=3)
    Rs = {"R_ORTHO": sk.R_ORTHO, "R_ORTHO.T": sk.R_ORTHO.T, "random": sk.random_rotation(1, seed=11)[0]}
    rows = np.arange(H)
    poles = (rows < H // 8) | (rows >= H - H // 8)                 # |lat| > 67.5°
    seam = np.zeros(W, bool)
    seam[:4] = seam[-4:] = True
    for name, R in Rs.items():
        errs = []
        for Q in Qs:
            got = convert_flow(rotation_flow(Q, H, W), R)
            want = rotation_flow(R.T @ Q @ R, H, W)
            e = sepe(got, want) * W / (2 * np.pi)                       # spherekit.metrics, equatorial px
            np.testing.assert_allclose(e, _endpoint_error_px(got, want), atol=1e-9)
            errs.append(e)
        e = np.stack(errs)
        print(f"\n  {name}: max {e.max():.5f} px, p99 {np.percentile(e, 99):.5f} px, median {np.median(e):.6f} px; "
              f"poles max {e[:, poles].max():.5f}, seam max {e[:, :, seam].max():.5f}")
        assert e.max() < 0.05
        assert e[:, poles].max() < 0.05 and e[:, :, seam].max() < 0.05
        assert np.percentile(e, 99) < 0.01


def test_convert_rotation_flow_float32():
    H, W = 128, 256
    Q = sk.random_rotation(1, max_angle=np.radians(10.0), seed=5)[0]
    f32 = rotation_flow(Q, H, W, dtype=np.float32)
    got = convert_flow(f32, sk.R_ORTHO)
    assert got.dtype == np.float32
    e = _endpoint_error_px(got, rotation_flow(sk.R_ORTHO.T @ Q @ sk.R_ORTHO, H, W))
    print(f"\n  float32 128x256: max {e.max():.5f} px")
    assert e.max() < 0.05


@given(sks.small_rotations(10.0), sks.rotations(), st.sampled_from([(32, 64), (48, 96), (64, 128)]))
@settings(max_examples=20)
def test_convert_rotation_flow_property(Q, R, size):
    H, W = size
    got = convert_flow(rotation_flow(Q, H, W), R)
    e = _endpoint_error_px(got, rotation_flow(R.T @ Q @ R, H, W))
    assert e.max() < 0.05
    assert np.all(got[0] >= -W / 2) and np.all(got[0] < W / 2)
    assert np.all(got[1] + _grid(H, W)[1] >= -0.5 - 1e-9) and np.all(got[1] + _grid(H, W)[1] <= H - 0.5 + 1e-9)


@given(sks.rotations(), sks.rotations())
@settings(max_examples=10)
def test_convert_large_rotation_flow(Q, R):
    """Any camera rotation, not only small ones (flows up to W/2 and across the poles)."""
    H, W = 48, 96
    e = _endpoint_error_px(convert_flow(rotation_flow(Q, H, W), R), rotation_flow(R.T @ Q @ R, H, W))
    assert e.max() < 0.05


@given(sks.rotations(), sks.rotations(), st.integers(0, 2**32 - 1))
@settings(max_examples=10)
def test_convert_composes_like_views(R1, R2, seed):
    """Rotating the view by R1 then by R2 is rotating it by R1·R2, for flows as for images."""
    H, W = 48, 96
    rng = np.random.default_rng(seed)
    f = _smooth_motion(H, W, rng.uniform(-1, 1, (3, 3)), rng.uniform(-1, 1, 3), 0.05)
    two = convert_flow(convert_flow(f, R1), R2)
    assert _endpoint_error_px(two, convert_flow(f, R1 @ R2)).max() < 0.05


@given(st.integers(0, 2**32 - 1), st.floats(0.1, 50.0))
@settings(max_examples=10)
def test_identity_rotation_gives_the_canonical_flow(seed, scale):
    f = np.random.default_rng(seed).normal(0, scale, (2, 12, 24))
    np.testing.assert_allclose(convert_flow(f, np.eye(3)), _canonical(f), atol=1e-8)


@given(sks.rotations(), st.sampled_from(["nearest", "bilinear", "bicubic"]))
@settings(max_examples=10)
def test_zero_flow_stays_exactly_zero(R, mode):
    for zero in (np.zeros((2, 24, 48)), np.zeros((2, 24, 48), np.float32), torch.zeros(2, 24, 48)):
        out = convert_flow(zero, R, mode=mode)
        assert float(abs(out).max()) == 0.0


def test_start_and_end_rays_are_normalised_separately():
    """Regression: normalising the interpolated start and end rays apart cancels the radial shrinkage.

    At 256x512, R_o and a 10-degree camera rotation (seed 1), adding the interpolated displacement
    itself was off by 5.0e-4 px; the renormalised end rays are off by 1.2e-4 px, as resample_flow.
    """
    H, W = 256, 512
    Q = sk.random_rotation(max_angle=np.radians(10), seed=1)
    want = rotation_flow(sk.R_ORTHO.T @ Q @ sk.R_ORTHO, H, W)
    f = rotation_flow(Q, H, W)
    e = _endpoint_error_px(convert_flow(f, sk.R_ORTHO), want).max()
    r, valid = sk.resample_flow(f, sk.ERP(H, W), sk.ERP(H, W), sk.R_ORTHO)
    assert e < 1.5e-4 and bool(valid.all())
    assert abs(e - _endpoint_error_px(r, want).max()) < 1e-6
    e_naive = _endpoint_error_px(_disp.displacement_to_flow(
        sk.SamplingGrid.from_rotation(sk.R_ORTHO, H, W, dtype=np.float64)(_disp.displacement(f, sk.R_ORTHO.T))),
        want).max()
    assert e_naive > 3 * e


@given(st.integers(0, 2**32 - 1), st.floats(1e-6, 1.5))
@settings(max_examples=20)
def test_renormalized_equals_the_naive_difference(seed, scale):
    rng = np.random.default_rng(seed)
    s = rng.normal(size=(2, 3, 4, 5))
    s *= rng.uniform(0.9, 1.0, (2, 1, 4, 5)) / np.linalg.norm(s, axis=1, keepdims=True)
    D = scale * rng.normal(size=(2, 3, 4, 5))
    a = s + D
    naive = a / np.linalg.norm(a, axis=1, keepdims=True) - s / np.linalg.norm(s, axis=1, keepdims=True)
    got = _disp.renormalized(D, s)
    np.testing.assert_allclose(got, naive, atol=1e-12 * (1 + scale), rtol=1e-9)
    np.testing.assert_allclose(_disp.renormalized(torch.from_numpy(D), torch.from_numpy(s)).numpy(), got, atol=1e-15)
    assert np.array_equal(_disp.renormalized(np.zeros_like(D), s), np.zeros_like(D))
    # small displacements keep their relative precision (no cancellation)
    tiny = _disp.renormalized(1e-9 * D / scale, s)
    lin = D / scale - s * np.sum(s * D / scale, axis=1, keepdims=True) / np.sum(s * s, axis=1, keepdims=True)
    want = lin / np.linalg.norm(s, axis=1, keepdims=True)   # the first-order term; the rest is O(1e-9) of it
    np.testing.assert_allclose(tiny * 1e9, want, rtol=1e-6, atol=1e-7 * float(np.abs(want).max()))


def test_round_trip_orthogonal_primitive_smooth_motions():
    """flow_to_primitive(flow_to_orthogonal(f)) ≈ f for flows that are smooth on the sphere."""
    rng = np.random.default_rng(7)
    H, W = 64, 128
    worst = 0.0
    for _ in range(4):
        f = _smooth_motion(H, W, rng.uniform(-1, 1, (3, 3)), rng.uniform(-1, 1, 3), 0.05)
        back = flow_to_primitive(flow_to_orthogonal(f))
        worst = max(worst, _endpoint_error_px(back, f).max())
    print(f"\n  round trip 64x128 (smooth motions up to ~{np.degrees(0.1):.0f} deg): max {worst:.5f} px")
    assert worst < 0.05


def test_round_trip_seam_periodic_pixel_flows():
    """Seam-periodic sinusoids in pixel space, vanishing at the poles (so that they are smooth on the sphere)."""
    H, W = 64, 128
    x, y = _grid(H, W)
    lon, lat = (x + 0.5) * 2 * np.pi / W - np.pi, np.pi / 2 - (y + 0.5) * np.pi / H
    taper = np.cos(lat) ** 2
    f = np.stack([3 * np.sin(2 * lon + 1) * taper + 1.5, 2 * np.cos(3 * lon) * np.sin(2 * lat) * taper])
    back = flow_to_primitive(flow_to_orthogonal(f))
    e = _endpoint_error_px(back, f)
    d = wrap_flow(back - f)
    eq = np.abs(lat) < np.radians(60)
    print(f"\n  round trip sinusoid 64x128: endpoint max {e.max():.4f} px-eq, pixel-flow max "
          f"{np.abs(d[:, eq]).max():.4f} px at |lat| < 60")
    assert e.max() < 0.05
    assert np.abs(d[:, eq]).max() < 0.05


def test_official_flo_A2B_fixture(geometry_fixture):
    """Against the official flo_A2B: equal where both methods are valid, official off near the orthogonal poles.

    ``in_flow`` is a pixel-space sinusoid that is not continuous at the primitive poles, so only orthogonal
    pixels whose source lies at |lat_A| < 60° are compared. A reference built from the same samples
    (pixel flow interpolated in view A, which is safe there, endpoint mapped exactly) tells which
    method is right near the orthogonal poles.
    """
    fl = geometry_fixture["in_flow"][0].astype(np.float64)
    official = geometry_fixture["flo_A2B"][0].astype(np.float64)
    H, W = fl.shape[-2:]
    ours = flow_to_orthogonal(fl)
    grid = sk.SamplingGrid.from_rotation(sk.R_ORTHO, H, W, dtype=np.float64)
    lat_a = 90.0 - (grid.y + 0.5) * 180.0 / H
    lat_b = np.degrees(sk.row_latitudes(H))[:, None] + np.zeros((1, W))
    valid = np.abs(lat_a) < 60
    # reference: interpolate the pixel flow in A (fine away from A's poles), map the endpoint exactly
    f_a = sk.sample_erp(fl, grid.x, grid.y, "bilinear")
    ray = sk.pixel_to_ray(grid.x + f_a[0], grid.y + f_a[1], H, W) @ sk.R_ORTHO      # Rᵀ·ray, row vectors
    xb, yb = sk.ray_to_pixel(ray, H, W)
    gx, gy = _grid(H, W)
    ref = np.stack([xb - gx, yb - gy])
    e_ours = _endpoint_error_px(ours, ref)[valid]
    e_off = _endpoint_error_px(official, ref)[valid]
    near_b_poles = (np.abs(lat_b) >= 60)[valid]
    diff = np.hypot(*wrap_flow(ours - official))
    both = valid & (np.abs(lat_b) < 60)
    print(f"\n  ours vs reference: max {e_ours.max():.4f} px-eq; official vs reference: max {e_off.max():.4f} px-eq "
          f"(near B poles {e_off[near_b_poles].max():.4f}); ours vs official, |lat_A|,|lat_B| < 60: "
          f"median {np.median(diff[both]):.4f} px, max {diff[both].max():.4f} px")
    assert e_ours.max() < 0.05
    assert e_off[near_b_poles].max() > 1.0                         # the documented official defect
    assert np.median(diff[both]) < 0.02 and np.percentile(diff[both], 90) < 0.1


@pytest.mark.parametrize("seed", [0, 1])
def test_invalid_pixels_as_nan_mark_exactly_the_outputs_they_touch(seed):
    """NaN flow pixels (invalid ground truth) give NaN exactly where rotate_erp of the valid mask is below 1."""
    H, W = 32, 64
    rng = np.random.default_rng(seed)
    f = _smooth_motion(H, W, rng.uniform(-1, 1, (3, 3)), rng.uniform(-1, 1, 3), 0.05)
    valid = np.ones((H, W))
    idx = rng.integers(0, H * W, 20)
    f.reshape(2, -1)[:, idx] = np.nan
    valid.reshape(-1)[idx] = 0.0
    R = sk.random_rotation(1, seed=seed)[0]
    out = convert_flow(f, R)
    valid_out = sk.rotate_erp(valid[None], R)[0] >= 1.0
    np.testing.assert_array_equal(np.isfinite(out).all(axis=0), valid_out)
    assert 0 < (~valid_out).sum() < 20 * 8


def test_modes_nearest_bicubic():
    H, W = 64, 128
    Q = sk.random_rotation(1, max_angle=np.radians(8.0), seed=2)[0]
    want = rotation_flow(sk.R_ORTHO.T @ Q @ sk.R_ORTHO, H, W)
    f = rotation_flow(Q, H, W)
    e_cubic = _endpoint_error_px(convert_flow(f, sk.R_ORTHO, mode="bicubic"), want).max()
    e_near = _endpoint_error_px(convert_flow(f, sk.R_ORTHO, mode="nearest"), want).max()
    e_lin = _endpoint_error_px(convert_flow(f, sk.R_ORTHO), want).max()
    assert e_cubic < e_lin < 0.05
    # nearest reads the displacement of the nearest pixel: off by the flow's variation over half a pixel
    assert e_near < 0.2


# ---------------------------------------------------------------------------------------------- rotation_flow
def test_rotation_flow_definition():
    H, W = 16, 32
    Q = sk.random_rotation(1, seed=4)[0]
    f = rotation_flow(Q, H, W)
    assert f.shape == (2, H, W) and f.dtype == np.float64
    x, y = _grid(H, W)
    ex, ey = sk.ray_to_pixel(sk.pixel_to_ray(x, y, H, W) @ Q, H, W)   # row vectors: d @ Q = Qᵀ d
    np.testing.assert_allclose(f[1], ey - y, atol=1e-9)
    np.testing.assert_allclose(np.remainder(f[0] - (ex - x) + W / 2, W) - W / 2, 0, atol=1e-9)
    assert np.all(f[0] >= -W / 2) and np.all(f[0] < W / 2)
    assert np.abs(rotation_flow(np.eye(3), H, W)).max() < 1e-12


def test_rotation_flow_quarter_turn_is_exact_shift():
    f = rotation_flow(sk.rotation_z(np.pi / 2), 8, 16)
    np.testing.assert_allclose(f[0], -4.0, atol=1e-12)
    np.testing.assert_allclose(f[1], 0.0, atol=1e-12)
    g = rotation_flow(sk.rotation_z(np.pi), 8, 16)                   # exactly W/2: canonical is -W/2
    np.testing.assert_allclose(g[0], -8.0, atol=1e-9)
    assert np.all(g[0] < 8.0)


@given(sks.smooth_images(32, 64, 2), sks.small_rotations(10.0))
@settings(max_examples=15)
def test_rotation_flow_photometric(img, Q):
    """warp_erp(rotate_erp(I, Q), rotation_flow(Q)) ≈ I: the flow really is the motion of rotate_erp."""
    frame2 = sk.rotate_erp(img, Q, mode="bicubic")
    back = warp_erp(frame2, rotation_flow(Q, 32, 64), mode="bicubic")
    scale = np.abs(img).max() + 1.0
    assert np.abs(back - img).max() / scale < 2e-2
    # against a wrong sign convention the error would be of the order of the image's variation
    wrong = warp_erp(frame2, rotation_flow(Q.T, 32, 64), mode="bicubic")
    assert np.abs(back - img).max() <= np.abs(wrong - img).max() + 1e-12


def test_rotation_flow_batched_and_dtypes():
    Qs = sk.random_rotation(3, max_angle=0.2, seed=1)
    f = rotation_flow(Qs, 8, 16)
    assert f.shape == (3, 2, 8, 16)
    for k in range(3):
        np.testing.assert_allclose(f[k], rotation_flow(Qs[k], 8, 16), atol=1e-12)
    assert rotation_flow(Qs[0], 8, 16, dtype=np.float32).dtype == np.float32
    ft = rotation_flow(_t(Qs[0]), 8, 16)
    assert isinstance(ft, torch.Tensor) and ft.dtype == torch.float64
    np.testing.assert_allclose(ft.numpy(), f[0], atol=1e-12)
    like = torch.zeros(1, dtype=torch.float32)
    fl = rotation_flow(Qs[0], 8, 16, dtype=torch.float32, like=like)
    assert isinstance(fl, torch.Tensor) and fl.dtype == torch.float32
    assert rotation_flow(Qs[0].tolist(), 8, 16).shape == (2, 8, 16)


# ---------------------------------------------------------------------------------------------- wrap / endpoints
def test_wrap_flow_exact_half_width():
    W = 8
    f = np.zeros((2, 1, W))
    f[0, 0, :6] = [W / 2, -W / 2, 3 * W / 2, -3 * W / 2, np.nextafter(W / 2, 0), np.nextafter(-W / 2, -W)]
    out = wrap_flow(f)[0, 0]
    assert out[:4].tolist() == [-W / 2] * 4
    assert out[4] == np.nextafter(W / 2, 0)                           # in range: unchanged, bit for bit
    assert -W / 2 <= out[5] < W / 2
    for dt in (np.float32, np.float64):                               # the values just below -W/2 as well
        v = np.full((2, 1, 4), np.nextafter(dt(-W / 2), dt(-W)), dtype=dt)
        w = wrap_flow(v)[0]
        assert np.all(w >= -W / 2) and np.all(w < W / 2) and w.dtype == dt


@given(st.lists(st.floats(-1e4, 1e4, allow_nan=False), min_size=8, max_size=8), st.sampled_from([8, 10, 64]))
def test_wrap_flow_property(values, W):
    f = np.zeros((2, 1, W))
    f[0, 0, :8] = values
    f[1, 0, :8] = values
    out = wrap_flow(f)
    assert np.all(out[0] >= -W / 2) and np.all(out[0] < W / 2)
    k = (f[0] - out[0]) / W
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    np.testing.assert_array_equal(out[1], f[1])
    np.testing.assert_array_equal(wrap_flow(out), out)               # idempotent
    inside = (f[0] >= -W / 2) & (f[0] < W / 2)
    np.testing.assert_array_equal(out[0][inside], f[0][inside])


def test_flow_endpoints_seam_and_poles():
    H, W = 4, 8
    f = np.zeros((2, H, W))
    f[0, 2, 7] = 1.0                                                   # across the seam
    f[1, 0, 1] = -1.0                                                  # one row past the north pole
    f[1, 3, 2] = 1.5                                                   # 1.5 rows past the south pole
    f[1, 1, 3] = -2 * H                                                # once around the meridian circle
    e = flow_endpoints(f)
    assert e[:, 2, 7].tolist() == [0.0, 2.0]
    assert e[:, 0, 1].tolist() == [5.0, 0.0]
    assert e[:, 3, 2].tolist() == [6.0, 2.5]
    np.testing.assert_allclose(e[:, 1, 3], [3.0, 1.0], atol=1e-12)
    x, y = _grid(H, W)
    untouched = np.ones((H, W), bool)
    untouched[2, 7] = untouched[0, 1] = untouched[3, 2] = untouched[1, 3] = False
    np.testing.assert_array_equal(e[0][untouched], x[untouched])
    np.testing.assert_array_equal(e[1][untouched], y[untouched])


@given(st.integers(0, 2**32 - 1), st.floats(0.1, 40.0))
@settings(max_examples=20)
def test_endpoints_canonical_and_same_rays(seed, scale):
    H, W = 6, 12
    f = np.random.default_rng(seed).normal(0, scale, (2, H, W))
    e = flow_endpoints(f)
    assert np.all(e[0] >= -0.5) and np.all(e[0] < W - 0.5)
    assert np.all(e[1] >= -0.5) and np.all(e[1] <= H - 0.5)
    x, y = _grid(H, W)
    canon = np.stack([e[0] - x, e[1] - y])
    assert _angle(endpoint_rays(canon), endpoint_rays(f)).max() < 1e-9
    c = _canonical(f)
    assert _angle(endpoint_rays(c), endpoint_rays(f)).max() < 1e-9
    assert np.all(c[0] >= -W / 2) and np.all(c[0] < W / 2)
    np.testing.assert_allclose(c[1], canon[1], atol=1e-9)


def test_flow_endpoints_float_edge_of_the_canonical_range():
    """Just below column -0.5 (where remainder(x + 0.5, W) - 0.5 rounds to W - 0.5): still canonical."""
    for dt in (np.float32, np.float64):
        f = np.zeros((2, 2, 8), dt)
        f[0, :, 0] = np.nextafter(dt(-0.5), dt(-1))
        e = flow_endpoints(f)
        assert e.dtype == dt and np.all(e[0] >= -0.5) and np.all(e[0] < 8 - 0.5)
        off = np.remainder(e[0, :, 0].astype(np.float64) + 0.5 + 4.0, 8.0) - 4.0    # distance to column -0.5
        assert np.all(np.abs(off) < 1e-6)


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="needs os.fork")
def test_row_block_pool_survives_fork():
    """The numpy row-block thread pool is recreated in a forked child (DataLoader workers), not deadlocked."""
    import os

    from spherekit._blocks import run_row_blocks

    out = np.zeros((256, 1024))

    def add(r0, r1):
        out[r0:r1] += 1.0

    run_row_blocks(add, 256, 1024)
    pid = os.fork()
    if pid == 0:  # child: only numpy and threads, no OpenMP
        try:
            run_row_blocks(add, 256, 1024)
            os._exit(0 if np.all(out == 2.0) else 1)
        finally:
            os._exit(2)
    _, status = os.waitpid(pid, 0)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
    assert np.all(out == 1.0)


def test_conversion_in_a_forked_child_after_the_parent_used_the_kernels():
    """DataLoader-style workers: the compiled conversion passes switch to their serial twins, same result."""
    import multiprocessing as mp

    f = _smooth_motion(16, 32, np.eye(3), np.array([0.3, -0.2, 0.5]), 0.2).astype(np.float32)
    R = sk.random_rotation(seed=5)
    ref = convert_flow(f, R)  # starts the parallel kernels' thread pool here
    with mp.get_context("fork").Pool(1) as pool:
        out = pool.apply(convert_flow, (f, R))
    np.testing.assert_array_equal(out, ref)


def test_endpoint_rays_values_and_unit_length():
    H, W = 8, 16
    f = np.random.default_rng(0).normal(0, 5, (3, 2, H, W))
    r = endpoint_rays(f)
    assert r.shape == (3, 3, H, W)
    np.testing.assert_allclose(np.linalg.norm(r, axis=-3), 1.0, atol=1e-12)
    x, y = _grid(H, W)
    want = np.moveaxis(sk.pixel_to_ray(x + f[:, 0], y + f[:, 1], H, W), -1, -3)
    np.testing.assert_allclose(r, want, atol=1e-12)
    assert endpoint_rays(f.astype(np.float32)).dtype == np.float32


# ---------------------------------------------------------------------------------------------- warping
@given(st.integers(0, 2**32 - 1), st.floats(0.5, 200.0), st.sampled_from(["nearest", "bilinear", "bicubic"]))
@settings(max_examples=15)
def test_warp_constant_is_constant(seed, scale, mode):
    """No seam, no pole artefact: any flow, endpoints across the seam and beyond the poles included."""
    H, W = 8, 16
    f = np.random.default_rng(seed).normal(0, scale, (2, H, W))
    out = warp_erp(np.full((2, H, W), 3.25), f, mode=mode)
    np.testing.assert_allclose(out, 3.25, atol=1e-12)


@given(sks.spherical_polynomials(1), st.integers(0, 2**32 - 1))
@settings(max_examples=15)
def test_warp_reads_the_endpoint(poly, seed):
    """out(p) = I2(p + flow(p)) on a smooth spherical function, endpoints beyond the poles included."""
    H, W = 48, 96
    f = np.random.default_rng(seed).normal(0, 6, (2, H, W))
    out = warp_erp(poly.image(H, W), f, mode="bicubic")
    want = poly(np.moveaxis(endpoint_rays(f), 0, -1))
    assert np.abs(out - want).max() < 5e-3 * (poly.gradient_bound() + 1)


def test_warp_seam_example_and_batches():
    img = np.arange(8.0).reshape(1, 1, 8)
    f = np.zeros((2, 1, 8))
    f[0] = -1.0
    assert warp_erp(img, f)[0, 0].tolist() == [7.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    imgs = np.random.default_rng(0).random((3, 2, 4, 8))
    flows = np.random.default_rng(1).normal(0, 2, (3, 2, 4, 8))
    out = warp_erp(imgs, flows)
    assert out.shape == (3, 2, 4, 8)
    for k in range(3):
        np.testing.assert_allclose(out[k], warp_erp(imgs[k], flows[k]), atol=1e-12)
    assert warp_erp(imgs[0], flows).shape == (3, 2, 4, 8)


# ---------------------------------------------------------------------------------------------- angular velocity
def test_angular_velocity_of_a_pan():
    """A pan by β about z: every pixel moves β·cos φ along its parallel; the great-circle angle is smaller."""
    H, W = 16, 32
    beta = 2 * np.pi / W * 3
    f = rotation_flow(sk.rotation_z(-beta), H, W)                      # content moves 3 columns east
    np.testing.assert_allclose(f[0], 3.0, atol=1e-9)
    v = flow_to_angular_velocity(f)
    lat = sk.row_latitudes(H)[:, None]
    want = 2 * np.arcsin(np.cos(lat) * np.sin(beta / 2))
    np.testing.assert_allclose(np.hypot(v[0], v[1]), want + 0 * v[0], atol=1e-12)
    np.testing.assert_allclose(np.sign(v[1]), np.sign(lat) + 0 * v[1])  # great circles bend poleward
    w = flow_to_angular_velocity(f, representation="rotvec")
    d = np.moveaxis(sk.erp_rays(H, W), -1, 0)
    np.testing.assert_allclose(np.sum(w * d, axis=0), 0, atol=1e-12)   # ω ⊥ d
    np.testing.assert_allclose(np.linalg.norm(w, axis=0), np.hypot(v[0], v[1]), atol=1e-12)


@given(st.integers(0, 2**32 - 1), st.floats(1e-9, 3.0), st.sampled_from(["tangent", "rotvec"]))
@settings(max_examples=25)
def test_angular_velocity_round_trip_from_omega(seed, max_angle, rep):
    H, W = 8, 16
    rng = np.random.default_rng(seed)
    v = rng.uniform(-1, 1, (2, H, W))
    v *= max_angle / np.maximum(np.hypot(v[0], v[1]), 1e-12).max()
    if rep == "rotvec":
        d = np.moveaxis(sk.erp_rays(H, W), -1, 0)
        e = np.stack([-d[1], d[0], 0 * d[0]]) / np.hypot(d[0], d[1])
        n = np.cross(d, e, axis=0)
        v = v[0] * n - v[1] * e                                          # ω = d × (ve·e + vn·n)
        v = v + rng.uniform(-1, 1) * d                                  # the part along d moves nothing
        back = flow_to_angular_velocity(angular_velocity_to_flow(v), representation=rep)
        v = v - np.sum(v * d, axis=0) * d
    else:
        back = flow_to_angular_velocity(angular_velocity_to_flow(v), representation=rep)
    np.testing.assert_allclose(back, v, atol=1e-9 * max(1.0, max_angle), rtol=1e-7)


@given(st.integers(0, 2**32 - 1), st.floats(0.01, 30.0))
@settings(max_examples=25)
def test_angular_velocity_round_trip_from_flow(seed, scale):
    H, W = 8, 16
    f = np.random.default_rng(seed).normal(0, scale, (2, H, W))
    for rep in ("tangent", "rotvec"):
        back = angular_velocity_to_flow(flow_to_angular_velocity(f, representation=rep))
        assert _angle(endpoint_rays(back), endpoint_rays(f)).max() < 1e-9
        np.testing.assert_allclose(back, _canonical(f), atol=1e-7)


def test_angular_velocity_units_at_the_equator_and_tiny_angles():
    H, W = 2, 8
    f = np.zeros((2, H, W))
    f[0, 0, 0] = 1e-9
    f[1, 1, 1] = -1e-9
    v = flow_to_angular_velocity(f)
    lat = sk.row_latitudes(H)[0]
    np.testing.assert_allclose(v[0, 0, 0], 1e-9 * 2 * np.pi / W * np.cos(lat), rtol=1e-6)
    np.testing.assert_allclose(v[1, 1, 1], 1e-9 * np.pi / H, rtol=1e-6)
    assert np.all(v[:, 0, 1:] == 0) and np.all(np.isfinite(v))
    f32 = flow_to_angular_velocity(f.astype(np.float32))
    assert f32.dtype == np.float32 and np.all(np.isfinite(f32))
    # an antipodal endpoint (row 0 → row 1, half a turn around): the angle is π, no NaN
    g = np.zeros((2, 2, 4))
    g[:, 0, 0] = [2.0, 1.0]
    v = flow_to_angular_velocity(g)
    assert np.isclose(np.hypot(*v[:, 0, 0]), np.pi) and np.all(np.isfinite(v))


@pytest.mark.parametrize("scale", [1e-3, 0.1, 10.0])
def test_angular_velocity_float32_precision(scale):
    """Written with the differences Δθ, Δφ: float32 keeps ~1e-5 relative precision even for 1e-3 px flows."""
    H, W = 64, 128
    f = np.random.default_rng(1).normal(0, scale, (2, H, W)).astype(np.float32)
    v32 = flow_to_angular_velocity(f)
    v64 = flow_to_angular_velocity(f.astype(np.float64))
    assert v32.dtype == np.float32
    rel = np.hypot(*(v32 - v64)) / np.hypot(*v64)
    assert rel.max() < 5e-5
    v = v64.astype(np.float32)
    b32, b64 = angular_velocity_to_flow(v), angular_velocity_to_flow(v.astype(np.float64))
    assert b32.dtype == np.float32
    # compared by SEPE, which works from the flow differences (float32 rays would lose the precision)
    assert (sepe(b32.astype(np.float64), b64) / np.hypot(*v64)).max() < 5e-5


# ---------------------------------------------------------------------------------------------- batches, R
def test_batched_flows_and_rotations():
    H, W = 16, 32
    rng = np.random.default_rng(3)
    flows = np.stack([_smooth_motion(H, W, rng.uniform(-1, 1, (3, 3)), rng.uniform(-1, 1, 3), 0.1) for _ in range(3)])
    Rs = sk.random_rotation(3, seed=9)
    out = convert_flow(flows, Rs)
    assert out.shape == (3, 2, H, W)
    for k in range(3):
        np.testing.assert_allclose(out[k], convert_flow(flows[k], Rs[k]), atol=1e-9)
    one = convert_flow(flows[0], Rs)
    assert one.shape == (3, 2, H, W)
    np.testing.assert_allclose(one[2], convert_flow(flows[0], Rs[2]), atol=1e-9)
    shared = convert_flow(flows, sk.R_ORTHO)
    np.testing.assert_allclose(shared[1], flow_to_orthogonal(flows[1]), atol=1e-12)
    assert convert_flow(flows[0], sk.R_ORTHO.tolist()).shape == (2, H, W)


def test_conversion_is_continuous_in_R():
    """Axis permutations (R_ORTHO) and rotations within 1e-15 of them give the same flow."""
    H, W = 16, 32
    f = _smooth_motion(H, W, np.eye(3), np.array([0.3, -0.2, 0.5]), 0.2)
    cycle = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    for R in (sk.R_ORTHO, sk.R_ORTHO.T, sk.rotation_z(np.pi / 2), np.diag([-1.0, -1.0, 1.0]), cycle):
        np.testing.assert_allclose(convert_flow(f, R), convert_flow(f, R @ sk.axis_angle_to_matrix(np.array([1e-15, 0, 0]))),
                                   atol=1e-9)


# ---------------------------------------------------------------------------------------------- the compiled path
needs_numba = pytest.mark.skipif(not _disp.fast_path(np.zeros(1)), reason="needs numba")


def _flows_for_paths(rng, H, W, dtype):
    """Small, large (beyond ±W/2 and across the poles), tiny and NaN flows, all in one batch."""
    f = np.stack([rng.normal(0, 2.0, (2, H, W)), rng.normal(0, 0.7 * W, (2, H, W)), rng.normal(0, 1e-5, (2, H, W))])
    f[1, 1] *= H / W
    f[0, :, 3, 5] = np.nan
    return f.astype(dtype)


@needs_numba
@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_compiled_passes_match_the_array_api_passes(dtype):
    """The numba row-block passes compute the same displacements and flows as the array-API ones."""
    H, W = 24, 48
    rng = np.random.default_rng(4)
    f = _flows_for_paths(rng, H, W, dtype)
    Rt = np.swapaxes(sk.random_rotation(3, seed=8), -1, -2).astype(dtype)
    rtol = 2e-5 if dtype == "float32" else 1e-12
    fast, ref = _disp.displacement(f, Rt), _disp._displacement_xp(f, Rt)
    assert fast.dtype == np.dtype(dtype) and fast.shape == (3, 3, H, W)
    scale = np.maximum(np.abs(ref), np.linalg.norm(ref, axis=-3, keepdims=True))
    np.testing.assert_array_less(np.abs(fast - ref)[np.isfinite(ref)], (rtol * scale + 1e-30)[np.isfinite(ref)])
    assert np.array_equal(np.isnan(fast), np.isnan(ref))
    back, back_ref = _disp.displacement_to_flow(fast), _disp._to_flow_xp(fast)
    ok = np.isfinite(back_ref)
    assert np.array_equal(ok, np.isfinite(back))
    du = (back - back_ref)[:, 0]
    du = (du + W / 2) % W - W / 2                       # -W/2 and a hair below W/2 are the same endpoint
    np.testing.assert_allclose(du[ok[:, 0]], 0.0, atol=W * rtol)
    np.testing.assert_allclose(back[:, 1][ok[:, 1]], back_ref[:, 1][ok[:, 1]], atol=H * rtol, rtol=rtol)
    # broadcasting: one flow against three rotations, three flows against one rotation
    np.testing.assert_array_equal(_disp.displacement(f[1], Rt)[2], _disp.displacement(f[1], Rt[2]))
    np.testing.assert_array_equal(_disp.displacement(f, Rt[0])[1], _disp.displacement(f[1], Rt[0]))
    # the renormalising pass (start rays s, one per rotation, broadcast against the displacements)
    s = _disp.start_rays(sk.SamplingGrid.from_rotation(np.swapaxes(Rt, -1, -2), H, W, dtype=np.dtype(dtype)),
                         "bilinear", np.zeros(1, dtype), Rt)
    assert s.shape == (3, 3, H, W) and 0.95 < np.linalg.norm(s, axis=1).min() <= np.linalg.norm(s, axis=1).max() <= 1
    back, back_ref = _disp.displacement_to_flow(fast, s), _disp._to_flow_xp(fast, s)
    ok = np.isfinite(back_ref)
    assert np.array_equal(ok, np.isfinite(back))
    du = (back - back_ref)[:, 0]
    du = (du + W / 2) % W - W / 2
    np.testing.assert_allclose(du[ok[:, 0]], 0.0, atol=W * rtol)
    np.testing.assert_allclose(back[:, 1][ok[:, 1]], back_ref[:, 1][ok[:, 1]], atol=H * rtol, rtol=rtol)
    np.testing.assert_array_equal(_disp.displacement_to_flow(fast[1], s)[2], _disp.displacement_to_flow(fast[1], s[2]))
    assert float(np.abs(_disp.displacement_to_flow(np.zeros_like(fast), s)).max()) == 0.0


@needs_numba
@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_compiled_sine_cosine_and_arctangent(dtype):
    """The kernels' own sin/cos (|x| ≤ π/2) and atan2 against numpy, including signed zeros and NaN."""
    from numba import njit

    from spherekit.flowfields import _numba as kernels

    k = kernels._KERNELS[np.dtype(dtype).str[1:]]
    c = kernels.constants(np.dtype(dtype))
    sin_cos, atan2 = k["sin_cos"], k["atan2"]

    @njit(fastmath={"contract"})  # as in the kernels
    def both(x, red, cs, cc):
        s = np.empty_like(x)
        co = np.empty_like(x)
        for i in range(x.size):
            s[i], co[i] = sin_cos(x[i], red, cs, cc)
        return s, co

    @njit(fastmath={"contract"})
    def arc(y, x, red, ca):
        out = np.empty_like(x)
        for i in range(x.size):
            out[i] = atan2(y[i], x[i], red, ca)
        return out

    rng = np.random.default_rng(0)
    eps = float(np.finfo(dtype).eps)
    x = np.concatenate([rng.uniform(-np.pi / 2, np.pi / 2, 20000), np.geomspace(1e-30, 1.0, 200),
                        [0.0, -0.0, np.pi / 4, -np.pi / 4, np.pi / 2, -np.pi / 2]]).astype(dtype)
    s, co = both(x, c["red"], c["sin"], c["cos"])
    x64 = x.astype(np.float64)
    assert np.all(np.abs(s - np.sin(x64)) <= 2 * eps * np.maximum(np.abs(np.sin(x64)), 1e-300) + 1e-300)
    assert np.all(np.abs(co - np.cos(x64)) <= 2 * eps)
    y = np.concatenate([rng.normal(0, 1, 20000), rng.normal(0, 1e-6, 2000), rng.normal(0, 1e6, 2000)]).astype(dtype)
    xx = np.concatenate([rng.normal(0, 1, 20000), rng.normal(0, 1, 2000), rng.normal(0, 1, 2000)]).astype(dtype)
    got, want = arc(y, xx, c["red"], c["atan"]), np.arctan2(y.astype(np.float64), xx.astype(np.float64))
    assert np.all(np.abs(got - want) <= 3 * eps * np.maximum(np.abs(want), 1.0))
    small = np.abs(want) < 1e-3
    assert np.all(np.abs(got - want)[small] <= 3 * eps * np.abs(want)[small])   # tiny angles: relative
    special_y = np.array([0.0, -0.0, 0.0, -0.0, 0.0, -0.0, 1.0, -1.0, np.nan, 1.0, 3.0, -2.0], dtype)
    special_x = np.array([0.0, 0.0, -0.0, -0.0, -1.0, -1.0, 0.0, 0.0, 1.0, np.nan, -3.0, 2.0], dtype)
    got = arc(special_y, special_x, c["red"], c["atan"])
    np.testing.assert_allclose(got, np.arctan2(special_y, special_x), rtol=3 * eps, atol=0)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(np.arctan2(special_y, special_x)))


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_tiny_flows_keep_their_relative_precision(dtype):
    """No cancellation: 1e-6 px flows come back from the identity conversion to a relative 1e-5 (float32 too)."""
    H, W = 16, 32
    f = np.random.default_rng(2).normal(0, 1e-6, (2, H, W)).astype(dtype)
    got = convert_flow(f, np.eye(3))
    tol = 1e-5 if dtype == "float32" else 1e-9
    np.testing.assert_allclose(got, f, rtol=tol, atol=tol * 1e-6)
    assert not np.any(convert_flow(np.zeros((2, H, W), dtype), sk.random_rotation(seed=3)))


def test_concurrent_conversions_and_uncached_buffers(monkeypatch):
    """Threads converting at once (one gets the cached buffers, the others new ones) give the serial results."""
    from concurrent.futures import ThreadPoolExecutor

    from spherekit.flowfields import convert as conv

    rng = np.random.default_rng(6)
    flows = [rng.normal(0, 3.0, (2, 64, 128)).astype(np.float32) for _ in range(6)]
    Rs = sk.random_rotation(6, seed=4)
    want = [convert_flow(f, R) for f, R in zip(flows, Rs, strict=False)]
    with ThreadPoolExecutor(3) as pool:
        for _ in range(3):
            got = list(pool.map(convert_flow, flows, Rs))
            for g, w in zip(got, want, strict=False):
                np.testing.assert_array_equal(g, w)
    monkeypatch.setattr(conv, "_SCRATCH_MAX_BYTES", 0)          # too large to keep: fresh buffers every call
    np.testing.assert_array_equal(convert_flow(flows[0], Rs[0]), want[0])


def test_conversion_without_numba(monkeypatch):
    """numpy without numba runs the array-API passes (and the numpy sampler): the same flow to float rounding."""
    f = _smooth_motion(24, 48, np.eye(3), np.array([0.3, -0.2, 0.5]), 0.2)
    R = sk.random_rotation(seed=12)
    want = convert_flow(f, R)
    monkeypatch.setattr(_disp, "kernels", lambda name: None)
    assert not _disp.fast_path(f)
    np.testing.assert_allclose(convert_flow(f, R), want, atol=1e-9)


def test_row_blocks_propagate_errors_and_cover_every_row():
    from spherekit._blocks import run_row_blocks

    seen = np.zeros(1000, int)

    def mark(r0, r1):
        seen[r0:r1] += 1

    run_row_blocks(mark, 1000, 64, block_elems=640)
    assert np.all(seen == 1)

    def boom(r0, r1):
        if r0 >= 500:
            raise KeyError("block failed")

    with pytest.raises(KeyError, match="block failed"):
        run_row_blocks(boom, 1000, 64, block_elems=640)


def test_primitive_orthogonal_shortcuts():
    f = _smooth_motion(16, 32, np.eye(3), np.array([0.1, 0.2, 0.3]), 0.2)
    np.testing.assert_array_equal(flow_to_orthogonal(f), convert_flow(f, sk.R_ORTHO))
    np.testing.assert_array_equal(flow_to_primitive(f), convert_flow(f, sk.R_ORTHO.T))


# ---------------------------------------------------------------------------------------------- errors
def test_errors():
    f = np.zeros((2, 8, 16))
    with pytest.raises(ValueError, match="flow"):
        convert_flow(np.zeros((3, 8, 16)), sk.R_ORTHO)
    with pytest.raises(ValueError, match="flow"):
        convert_flow(np.zeros((8, 16)), sk.R_ORTHO)
    with pytest.raises(TypeError, match="flow"):
        convert_flow(np.zeros((2, 8, 16), bool), sk.R_ORTHO)
    with pytest.raises(TypeError, match="flow"):
        convert_flow(np.zeros((2, 8, 16), complex), sk.R_ORTHO)
    with pytest.raises(TypeError, match="flow"):
        convert_flow([[0.0]], sk.R_ORTHO)
    with pytest.raises(ValueError, match="orthonormal"):
        convert_flow(f, 2 * np.eye(3))
    with pytest.raises(ValueError, match="reflection"):
        convert_flow(f, -np.eye(3))
    with pytest.raises(ValueError, match="R"):
        convert_flow(f, np.eye(4))
    with pytest.raises(ValueError, match="broadcast"):
        convert_flow(np.zeros((2, 2, 8, 16)), sk.random_rotation(3, seed=0))
    with pytest.raises(ValueError, match="mode"):
        convert_flow(f, sk.R_ORTHO, mode="linear")
    with pytest.raises(ValueError, match="Q"):
        rotation_flow(np.eye(2), 8, 16)
    with pytest.raises(TypeError, match="H"):
        rotation_flow(np.eye(3), 8.0, 16)
    with pytest.raises(ValueError, match="W"):
        rotation_flow(np.eye(3), 8, 0)
    with pytest.raises(TypeError, match="dtype"):
        rotation_flow(np.eye(3), 8, 16, dtype=np.int32)
    with pytest.raises(TypeError, match="dtype"):
        rotation_flow(_t(np.eye(3)), 8, 16, dtype=torch.float16)
    with pytest.raises(ValueError, match="flow"):
        wrap_flow(np.zeros((1, 8, 16)))
    with pytest.raises(ValueError, match="flow"):
        flow_endpoints(np.zeros((2, 16)))
    with pytest.raises(ValueError, match="flow"):
        endpoint_rays(np.zeros((4, 8, 16)))
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        warp_erp(np.zeros((3, 8, 8)), f)
    with pytest.raises(TypeError, match="image2"):
        warp_erp(_t(np.zeros((3, 8, 16))), f)
    with pytest.raises(ValueError, match="broadcast"):
        warp_erp(np.zeros((3, 1, 8, 16)), np.zeros((2, 2, 8, 16)))
    with pytest.raises(ValueError, match="mode"):
        warp_erp(np.zeros((1, 8, 16)), f, mode="area")
    with pytest.raises(ValueError, match="representation"):
        flow_to_angular_velocity(f, representation="euler")
    with pytest.raises(ValueError, match="omega"):
        angular_velocity_to_flow(np.zeros((4, 8, 16)))
    with pytest.raises(TypeError, match="omega"):
        angular_velocity_to_flow(np.zeros((2, 8, 16), bool))


# ---------------------------------------------------------------------------------------------- torch
@pytest.mark.parametrize("device", devices())
@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_torch_numpy_parity(device, dtype):
    H, W = 16, 32
    rng = np.random.default_rng(5)
    f = _smooth_motion(H, W, rng.uniform(-1, 1, (3, 3)), rng.uniform(-1, 1, 3), 0.2).astype(dtype)
    ft = _t(f).to(device)
    img = rng.random((3, H, W)).astype(dtype)
    tol = 1e-4 if dtype == "float32" else 1e-9
    R = sk.random_rotation(1, seed=2)[0]
    cases = [
        (convert_flow(f, R), convert_flow(ft, R)),
        (convert_flow(f, sk.R_ORTHO), convert_flow(ft, _t(sk.R_ORTHO))),
        (flow_endpoints(f), flow_endpoints(ft)),
        (endpoint_rays(f), endpoint_rays(ft)),
        (wrap_flow(f * 20), wrap_flow(ft * 20)),
        (warp_erp(img, f, mode="bicubic"), warp_erp(_t(img).to(device), ft, mode="bicubic")),
        (flow_to_angular_velocity(f), flow_to_angular_velocity(ft)),
        (flow_to_angular_velocity(f, representation="rotvec"), flow_to_angular_velocity(ft, representation="rotvec")),
        (angular_velocity_to_flow(flow_to_angular_velocity(f)), angular_velocity_to_flow(flow_to_angular_velocity(ft))),
    ]
    for want, got in cases:
        assert isinstance(got, torch.Tensor) and got.device.type == device and str(got.dtype) == f"torch.{dtype}"
        np.testing.assert_allclose(got.cpu().numpy(), want, atol=tol * 10, rtol=0)
        assert want.dtype == np.dtype(dtype)


def test_torch_kernel_matches_numba_kernel():
    """A flow that needs gradients takes the differentiable torch sampler; the result is the same."""
    H, W = 16, 32
    f = _smooth_motion(H, W, np.eye(3), np.array([0.2, 0.1, -0.3]), 0.3)
    ft = _t(f).requires_grad_(True)
    out = convert_flow(ft, sk.R_ORTHO)
    np.testing.assert_allclose(out.detach().numpy(), convert_flow(f, sk.R_ORTHO), atol=1e-9)


def test_gradcheck_convert_flow():
    H, W = 4, 8
    f = _smooth_motion(H, W, np.eye(3), np.array([0.2, 0.1, -0.3]), 0.3)
    ft = _t(f).requires_grad_(True)
    R = sk.random_rotation(1, seed=1)[0]
    assert torch.autograd.gradcheck(lambda x: convert_flow(x, R), (ft,), eps=1e-6, atol=1e-5)
    w = torch.tensor([0.3, -0.2, 0.5], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda v: convert_flow(_t(f), sk.axis_angle_to_matrix(v)), (w,), eps=1e-6, atol=1e-5)
    assert torch.autograd.gradcheck(lambda v: rotation_flow(sk.axis_angle_to_matrix(v), H, W), (w,), eps=1e-6, atol=1e-5)


def test_gradcheck_helpers():
    H, W = 4, 8
    rng = np.random.default_rng(0)
    ft = _t(rng.normal(0, 1.5, (2, H, W))).requires_grad_(True)
    img = _t(rng.random((2, H, W))).requires_grad_(True)
    assert torch.autograd.gradcheck(endpoint_rays, (ft,), eps=1e-6, atol=1e-6)
    assert torch.autograd.gradcheck(lambda i, x: warp_erp(i, x, mode="bicubic"), (img, ft), eps=1e-6, atol=1e-5)
    for rep in ("tangent", "rotvec"):
        assert torch.autograd.gradcheck(lambda x, rep=rep: flow_to_angular_velocity(x, representation=rep), (ft,), eps=1e-6,
                                        atol=1e-6)
    v = _t(rng.normal(0, 0.3, (2, H, W))).requires_grad_(True)
    assert torch.autograd.gradcheck(angular_velocity_to_flow, (v,), eps=1e-6, atol=1e-5)


def test_gradients_finite_at_zero_flow():
    z = torch.zeros(2, 4, 8, dtype=torch.float64, requires_grad=True)
    flow_to_angular_velocity(z).sum().backward()
    assert torch.all(torch.isfinite(z.grad))
    # d v / d flow at zero flow is the pixel's angular size: 2π/W·cos φ east, π/H north
    z = torch.zeros(2, 4, 8, dtype=torch.float64, requires_grad=True)
    flow_to_angular_velocity(z)[1].sum().backward()
    np.testing.assert_allclose(z.grad[1].numpy(), -np.pi / 4, atol=1e-12)
    w = torch.zeros(2, 4, 8, dtype=torch.float64, requires_grad=True)
    angular_velocity_to_flow(w).sum().backward()
    assert torch.all(torch.isfinite(w.grad))
