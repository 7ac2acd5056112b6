"""rotate_erp and the PriOr views: identities (hypothesis), analytic accuracy, the official fixture, errors."""

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

import spherekit as sk
from spherekit import strategies as sks

from .conftest import devices

# Measured maximum bilinear errors on degree-2 spherical polynomials with coefficients in [-1, 1]
# (|grad f| <= ~4.5 per radian) are ~1.1e-2 at 32x64, 3e-3 at 64x128 and 2e-4 at 256x512 (O(h^2)),
# with the seam and the poles no worse than the interior; see docs/conventions.md.


@given(sks.spherical_polynomials(2), sks.rotations())
def test_rotating_an_analytic_function_equals_sampling_it_rotated(f, R):
    H, W = 64, 128
    out = sk.rotate_erp(f.image(H, W), R)
    truth = f(sk.erp_rays(H, W) @ R.T)
    err = np.abs(out - truth).max(axis=0)
    assert err.max() < 6e-3
    seam = max(err[:, :2].max(), err[:, -2:].max())
    poles = max(err[:3].max(), err[-3:].max())
    assert seam < 6e-3 and poles < 6e-3


@given(sks.spherical_polynomials(1), sks.rotations(), sks.rotations())
def test_composition(f, R1, R2):
    H, W = 64, 128
    img = f.image(H, W)
    a = sk.rotate_erp(sk.rotate_erp(img, R1), R2)
    b = sk.rotate_erp(img, R1 @ R2)
    assert np.abs(a - b).max() < 1.2e-2


@given(st.integers(1, 6), st.integers(-40, 40), st.sampled_from(["nearest", "bilinear", "bicubic"]))
def test_rotation_about_z_by_whole_columns_is_an_exact_roll(h, k, mode):
    H, W = 4 * h, 8 * h
    img = np.random.default_rng(k + 100).random((2, H, W))
    R = sk.rotation_z(2 * math.pi * k / W)
    out = sk.rotate_erp(img, R, mode=mode)
    np.testing.assert_allclose(out, np.roll(img, -k, axis=-1), atol=1e-9)


def test_identity_is_exact_for_uint8_and_float32():
    rng = np.random.default_rng(0)
    img8 = rng.integers(0, 256, (3, 16, 32), dtype=np.uint8)
    np.testing.assert_array_equal(sk.rotate_erp(img8, np.eye(3)), img8)
    img = rng.random((3, 16, 32), dtype=np.float32)
    # float32 grids: each position goes through ~10 rounded float32 operations (pixel -> lon/lat -> ray -> lon/lat
    # -> pixel) at a scale of at most W = 32 px, each off by at most 2**-24 of it; values in [0, 1) change by at
    # most 1 per px; the bilinear blend adds ~8 roundings of values <= 1
    atol = 10 * 2.0**-24 * 32 * 1.0 + 8 * 2.0**-24
    np.testing.assert_allclose(sk.rotate_erp(img, np.eye(3)), img, atol=atol, rtol=0)
    np.testing.assert_allclose(sk.rotate_erp(img.astype(np.float64), np.eye(3)), img, atol=1e-13)


def test_orthogonal_and_primitive_views():
    f = sks.SphericalPolynomial(np.array([0.2]), np.array([[1.0, 2.0, 3.0]]), np.zeros((1, 3, 3)))
    H, W = 128, 256
    img = f.image(H, W)
    ortho = sk.orthogonal_view(img)
    np.testing.assert_allclose(ortho, f(sk.erp_rays(H, W) @ sk.R_ORTHO.T), atol=5e-4)
    # the primitive north pole (+z) sits on the orthogonal equator at longitude -90 deg (column ~W/4)
    d = sk.R_ORTHO.T @ np.array([0.0, 0.0, 1.0])
    x, y = sk.ray_to_pixel(d, H, W)
    assert y == pytest.approx(H / 2 - 0.5) and x == pytest.approx(W / 4 - 0.5)
    back = sk.primitive_view(ortho)
    assert np.abs(back - img).max() < 2e-3
    np.testing.assert_allclose(sk.orthogonal_view(img), sk.rotate_erp(img, sk.R_ORTHO), atol=1e-12)


def test_official_img_A2B_fixture(geometry_fixture):
    """Our orthogonal view equals the official img_A2B wherever the official sampler is not in its seam gap."""
    img = geometry_fixture["in_image"]
    ours = sk.orthogonal_view(img.astype(np.float64))
    official = geometry_fixture["img_A2B"]
    grid = geometry_fixture["samplegrid_R_A2B"][0]  # official (m, n) source positions
    H, W = img.shape[-2:]
    x = grid[0] % W
    # official bilinear sampler blends with zeros for x in (W-1, W) and y outside [0, H-1]
    unaffected = (x <= W - 1) & (grid[1] >= 0) & (grid[1] <= H - 1)
    diff = np.abs(ours - official).max(axis=(0, 1))
    assert unaffected.mean() > 0.95
    assert diff[unaffected].max() < 0.02  # the images are in 0..255
    # ours interpolates across the seam where the official result drops toward zero
    gap = ~unaffected
    if gap.any():
        assert (ours[0][:, gap] >= 0).all()
    # float32 grids agree with the official float32 sample grid
    ours_grid = sk.SamplingGrid.from_rotation(sk.R_ORTHO, H, W, dtype=np.float64)
    dx = (ours_grid.x - grid[0] + W / 2) % W - W / 2
    assert np.abs(dx).max() < 1e-4 and np.abs(ours_grid.y - grid[1]).max() < 1e-4


def test_out_size_and_batched_rotations():
    rng = np.random.default_rng(0)
    img = rng.random((4, 3, 16, 32))
    Rs = sk.random_rotation(4, seed=1)
    out = sk.rotate_erp(img, Rs, out_size=(8, 20))
    assert out.shape == (4, 3, 8, 20)
    for b in range(4):
        np.testing.assert_allclose(out[b], sk.rotate_erp(img[b], Rs[b], out_size=(8, 20)), atol=1e-12)
    grid = sk.rotation_grid(Rs[0], 16, 32)
    # the same float32 grid and kernel: the same numbers, exactly
    np.testing.assert_array_equal(grid(img.astype(np.float32)), sk.rotate_erp(img.astype(np.float32), Rs[0]))


def test_accepts_nested_lists_and_float32_rotations():
    img = np.random.default_rng(0).random((1, 8, 16))
    a = sk.rotate_erp(img, [[1, 0, 0], [0, 0, 1], [0, -1, 0]])
    b = sk.rotate_erp(img, sk.R_ORTHO.astype(np.float32))
    np.testing.assert_allclose(a, b, atol=1e-5)


@pytest.mark.parametrize("device", devices())
def test_torch_rotate_matches_numpy_and_is_differentiable(device):
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(0)
    img = rng.random((2, 3, 8, 16))
    R = sk.random_rotation(seed=5)
    ref = sk.rotate_erp(img, R)
    t = torch.tensor(img, device=device, requires_grad=True)
    out = sk.rotate_erp(t, torch.tensor(R, device=device))
    assert isinstance(out, torch.Tensor) and out.device.type == device and out.dtype == torch.float64
    np.testing.assert_allclose(out.detach().cpu().numpy(), ref, atol=1e-12)
    out.sum().backward()
    assert t.grad is not None and t.grad.shape == t.shape
    # gradient with respect to the rotation, through an axis-angle parameterisation
    v = torch.tensor([0.2, -0.1, 0.3], dtype=torch.float64, device=device, requires_grad=True)
    img_t = torch.tensor(img[:1], device=device)
    assert torch.autograd.gradcheck(lambda v: sk.rotate_erp(img_t, sk.axis_angle_to_matrix(v)), (v,), eps=1e-6,
                                    atol=1e-4)
    assert sk.orthogonal_view(torch.rand(1, 3, 8, 16, device=device)).device.type == device


def test_errors():
    img = np.zeros((3, 8, 16))
    with pytest.raises(ValueError, match="not orthonormal"):
        sk.rotate_erp(img, 2 * np.eye(3))
    with pytest.raises(ValueError, match="determinant -1"):
        sk.rotate_erp(img, -np.eye(3))
    with pytest.raises(ValueError, match="NaN"):
        sk.rotate_erp(img, np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match=r"R must have shape \(\.\.\., 3, 3\)"):
        sk.rotate_erp(img, np.eye(4))
    with pytest.raises(ValueError, match="does not broadcast"):
        sk.rotate_erp(np.zeros((2, 3, 8, 16)), sk.random_rotation(3, seed=0))
    with pytest.raises(ValueError, match="at least 3 dimensions"):
        sk.rotate_erp(np.zeros((8, 16)), np.eye(3))
    with pytest.raises(TypeError, match="real floating or integer"):
        sk.rotate_erp(np.zeros((1, 8, 16), bool), np.eye(3))
    with pytest.raises(TypeError, match="numpy array or a torch tensor"):
        sk.rotate_erp([[[0.0]]], np.eye(3))
    with pytest.raises(TypeError, match="out_size"):
        sk.rotate_erp(img, np.eye(3), out_size=8)
    with pytest.raises(ValueError, match="mode must be one of"):
        sk.orthogonal_view(img, mode="area")


@given(sks.spherical_polynomials(1), sks.rotations())
@example(  # y·z under a flip of z: 32 → 64 is still pre-asymptotic (×3.2), 64 → 128 is ×6.3
    f=sks.SphericalPolynomial(c=np.array([0.0]), a=np.zeros((1, 3)),
                              B=np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, 0.5, 0.0]]])),
    R=np.array([[0.6, 0.8, 0.0], [0.8, -0.6, 0.0], [0.0, 0.0, -1.0]]),
)
def test_bicubic_is_third_order_accurate(f, R):
    """Keys a = -0.5: errors shrink ~8x per halving of the pixel size, seam and poles included."""
    errs = []
    for H in (64, 128):
        out = sk.rotate_erp(f.image(H, 2 * H), R, mode="bicubic")
        errs.append(np.abs(out - f(sk.erp_rays(H, 2 * H) @ R.T)).max())
    assert errs[1] < 1e-4
    assert errs[1] < errs[0] / 4 or errs[0] < 1e-12


def test_out_buffer_is_filled_and_returned():
    img = np.random.default_rng(0).random((2, 3, 8, 16)).astype(np.float32)
    buf = np.empty_like(img)
    res = sk.rotate_erp(img, sk.R_ORTHO, out=buf)
    assert res is buf
    np.testing.assert_array_equal(buf, sk.rotate_erp(img, sk.R_ORTHO))
    assert sk.orthogonal_view(img, out=buf) is buf and sk.primitive_view(img, out=buf) is buf
    with pytest.raises(ValueError, match="out"):
        sk.rotate_erp(img, sk.R_ORTHO, out=np.empty((2, 3, 8, 15), np.float32))


def test_out_size_may_be_a_list_everywhere():
    """Regression: a list out_size reached a cache key ("unhashable type: 'list'")."""
    img = np.random.default_rng(0).random((3, 8, 16)).astype(np.float32)
    want = sk.rotate_erp(img, sk.R_ORTHO, out_size=(4, 8))
    for size in ([4, 8], np.array([4, 8])):
        np.testing.assert_array_equal(sk.orthogonal_view(img, out_size=size), want)
        np.testing.assert_array_equal(sk.rotate_erp(img, sk.R_ORTHO, out_size=size), want)
        assert sk.rotation_grid(sk.R_ORTHO, 8, 16, out_size=size).out_size == (4, 8)
    np.testing.assert_array_equal(sk.primitive_view(img, out_size=[4, 8]),
                                  sk.rotate_erp(img, sk.R_ORTHO.T, out_size=(4, 8)))
    for bad, err in (([4], TypeError), ([4, 0], ValueError), ("48", TypeError)):
        with pytest.raises(err, match="out_size"):
            sk.orthogonal_view(img, out_size=bad)


def test_rotation_grid_dtype_follows_a_torch_rotation_or_like():
    """Regression: the numpy float32 default made torch rotations raise a TypeError."""
    torch = pytest.importorskip("torch")
    R64 = torch.tensor(sk.R_ORTHO, dtype=torch.float64)
    g = sk.rotation_grid(R64, 8, 16)
    assert isinstance(g.x, torch.Tensor) and g.x.dtype == torch.float64
    assert sk.rotation_grid(R64.float(), 8, 16).x.dtype == torch.float32
    img = torch.rand(1, 8, 16, dtype=torch.float64)
    assert sk.rotation_grid(sk.R_ORTHO, 8, 16, like=img).x.dtype == torch.float64
    assert sk.rotation_grid(R64, 8, 16, dtype=torch.float32).x.dtype == torch.float32
    np.testing.assert_allclose(g(img).numpy(), sk.rotate_erp(img, R64).numpy(), atol=1e-12)
    assert sk.rotation_grid(sk.R_ORTHO, 8, 16).x.dtype == np.float32            # numpy default unchanged


@pytest.mark.parametrize("dtype", [np.int32, "int64", np.bool_, "float16", 5])
def test_rotation_grid_rejects_non_float_dtypes(dtype):
    """Regression: dtype=np.int32 silently returned float64 positions."""
    with pytest.raises(TypeError, match="dtype"):
        sk.rotation_grid(sk.R_ORTHO, 8, 16, dtype=dtype)
    assert sk.rotation_grid(sk.R_ORTHO, 8, 16, dtype="float64").x.dtype == np.float64
