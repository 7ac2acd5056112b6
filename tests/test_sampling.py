"""SamplingGrid / sample_erp: kernels agree, seam and pole rules, dtypes, batching, autograd, errors."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import spherekit as sk
from spherekit.sampling import SamplingGrid, sample_erp

from .conftest import devices

KERNELS = ["numpy"] + (["numba"] if sk.has_numba() else [])
MODES = ["nearest", "bilinear", "bicubic"]


def _random_positions(rng, shape, H, W, spread=2.0):
    return rng.uniform(-spread * W, spread * W, shape), rng.uniform(-spread * H, spread * H, shape)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("boundary", ["sphere", "planar"])
def test_kernels_agree(mode, boundary):
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(0)
    H, W = 9, 14
    img = rng.random((2, 3, H, W))
    x, y = _random_positions(rng, (7, 11), H, W, spread=1.2)
    x = np.where(rng.random(x.shape) < 0.3, np.round(x), x)  # integer positions hit the fast paths
    grid = SamplingGrid(x, y, (H, W), boundary=boundary)
    ref = grid(img, mode, kernel="numpy")
    for k in KERNELS:
        np.testing.assert_allclose(grid(img, mode, kernel=k), ref, atol=1e-12)
    out_t = grid(torch.from_numpy(img), mode, kernel="torch").numpy()
    np.testing.assert_allclose(out_t, ref, atol=1e-12)


@given(st.integers(2, 12), st.integers(1, 8).map(lambda k: 2 * k), st.sampled_from(MODES), st.integers(0, 2**31))
def test_kernels_agree_property(H, W, mode, seed):
    rng = np.random.default_rng(seed)
    img = rng.random((2, H, W))
    x, y = _random_positions(rng, (5, 6), H, W)
    grid = SamplingGrid(x, y, (H, W))
    ref = grid(img, mode, kernel="numpy")
    for k in KERNELS:
        np.testing.assert_allclose(grid(img, mode, kernel=k), ref, atol=1e-12)


def test_seam_interpolates_last_and_first_columns():
    img = np.arange(8.0).reshape(1, 1, 8)
    for k in KERNELS:
        out = sample_erp(img, np.array([[7.5, -0.5, 7.25, 15.5]]), np.zeros((1, 4)), kernel=k)
        np.testing.assert_allclose(out[0, 0], [3.5, 3.5, 7 * 0.75, 3.5])
    # a constant image stays constant everywhere, seam and poles included (no zero padding)
    ones = np.ones((1, 4, 8))
    x, y = np.meshgrid(np.linspace(-1, 9, 41), np.linspace(-0.5, 3.5, 17))
    for mode in MODES:
        np.testing.assert_allclose(sample_erp(ones, x, y, mode), 1.0, atol=1e-12)


def test_pole_reflection_rule():
    rng = np.random.default_rng(3)
    H, W = 4, 8
    img = rng.random((1, H, W))
    # between row 0 and the row beyond the pole (= row 0 shifted by W/2)
    out = sample_erp(img, np.array([[2.0]]), np.array([[-0.5]]))
    assert out[0, 0, 0] == pytest.approx(0.5 * (img[0, 0, 2] + img[0, 0, 6]))
    # a position beyond the pole is the same point as its reflection
    a = sample_erp(img, np.array([[1.3]]), np.array([[-1.2]]))
    b = sample_erp(img, np.array([[1.3 + W / 2]]), np.array([[0.2]]))
    np.testing.assert_allclose(a, b, atol=1e-14)
    a = sample_erp(img, np.array([[5.7]]), np.array([[H - 0.5 + 0.8]]))
    b = sample_erp(img, np.array([[5.7 - W / 2]]), np.array([[H - 0.5 - 0.8]]))
    np.testing.assert_allclose(a, b, atol=1e-14)


def test_integer_images_are_rounded_not_truncated():
    img = np.array([[[0, 1, 0, 1]]], dtype=np.uint8)
    for k in KERNELS:
        out = sample_erp(img, np.array([[0.5, 0.4, 0.6]]), np.zeros((1, 3)), kernel=k)
        assert out.dtype == np.uint8
        assert out[0, 0].tolist() == [1, 0, 1]  # 0.5 rounds up, 0.4 down, 0.6 up
    img = np.array([[[0, 255, 0, 255]]], dtype=np.uint8)
    out = sample_erp(img, np.array([[1.5]]), np.zeros((1, 1)), "bicubic")
    assert out.dtype == np.uint8 and out[0, 0, 0] == 128  # 127.5 -> 128, and overshoot is clipped
    out = sample_erp(img, np.array([[1.0, 3.0]]), np.zeros((1, 2)), "bicubic")
    assert out[0, 0].tolist() == [255, 255]


def test_planar_boundary_is_zero_outside_the_image():
    img = np.ones((1, 4, 4))
    out = SamplingGrid(np.array([[-0.5, -0.51, 3.5, 3.51, 1.0]]), np.array([[0.0, 0.0, 3.5, 0.0, -0.6]]), (4, 4),
                       boundary="planar")(img)
    np.testing.assert_allclose(out[0, 0], [1, 0, 1, 0, 0])


def test_broadcasting_and_batches():
    rng = np.random.default_rng(0)
    img = rng.random((4, 2, 6, 12))
    x, y = _random_positions(rng, (4, 5, 7), 6, 12)
    grid = SamplingGrid(x, y, (6, 12))
    out = grid(img)
    assert out.shape == (4, 2, 5, 7)
    for b in range(4):
        np.testing.assert_allclose(out[b], SamplingGrid(x[b], y[b], (6, 12))(img[b]), atol=1e-14)
    # one image, many grids
    assert grid(img[0]).shape == (4, 2, 5, 7)
    np.testing.assert_allclose(grid(img[0])[2], SamplingGrid(x[2], y[2], (6, 12))(img[0]), atol=1e-14)
    # many images, one grid
    g1 = SamplingGrid(x[0], y[0], (6, 12))
    assert g1(img).shape == (4, 2, 5, 7)
    assert g1(img[None]).shape == (1, 4, 2, 5, 7)
    with pytest.raises(ValueError, match="does not broadcast"):
        grid(rng.random((3, 2, 6, 12)))


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
@pytest.mark.parametrize("mode", ["nearest", "bilinear", "bicubic"])
def test_strided_and_channels_last_images(kernel, mode):
    """Channels-last views, sliced and broadcast images give what their contiguous copies give."""
    if kernel == "numba" and not sk.has_numba():
        pytest.skip("needs numba")
    from spherekit.sampling.grid import _stacked

    rng = np.random.default_rng(1)
    H, W = 12, 24
    hwc = rng.random((2, H, W, 3))
    views = {
        "channels last": np.moveaxis(hwc, -1, -3),
        "one channels-last image": np.moveaxis(hwc[1], -1, -3),
        "sliced": rng.random((3, H, 2 * W))[:, :, ::2],
        "broadcast": np.broadcast_to(np.moveaxis(hwc[0], -1, -3), (4, 3, H, W)),
        "uint8 channels last": np.moveaxis((hwc * 255).astype(np.uint8), -1, -3),
    }
    one = SamplingGrid.from_rotation(sk.random_rotation(seed=3), H, W)
    two = SamplingGrid.from_rotation(sk.random_rotation(2, seed=4), H, W)
    for name, img in views.items():
        for grid in (one, two):
            if img.shape[:-3] not in ((), (2,)) and grid is two:
                continue
            want = grid(np.ascontiguousarray(img), mode, kernel=kernel)
            np.testing.assert_array_equal(grid(img, mode, kernel=kernel), want, err_msg=name)
    # a channels-last image is used in place: its planes are one strided stack over the same memory
    planes = _stacked(views["one channels-last image"], H, W)
    assert planes is not None and np.shares_memory(planes, hwc) and planes.strides[0] == hwc.itemsize
    assert _stacked(views["channels last"], H, W) is None           # no single stack: sampled image by image


def test_float_dtypes_preserved():
    rng = np.random.default_rng(0)
    x, y = _random_positions(rng, (3, 4), 5, 10)
    grid = SamplingGrid(x.astype(np.float32), y.astype(np.float32), (5, 10))
    for dt in (np.float16, np.float32, np.float64, np.uint16, np.int16):
        img = (rng.random((2, 5, 10)) * 100).astype(dt)
        assert grid(img).dtype == dt


@pytest.mark.parametrize("device", devices())
def test_torch_gradients_wrt_image_and_positions(device):
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(0)
    img = torch.tensor(rng.random((1, 2, 5, 8)), device=device, requires_grad=True)
    x = torch.tensor(rng.uniform(-3, 11, (3, 4)), device=device, requires_grad=True)
    y = torch.tensor(rng.uniform(-2, 6, (3, 4)), device=device, requires_grad=True)
    # keep away from the kinks of bilinear interpolation at integer positions
    x.data = torch.floor(x.data) + 0.3
    y.data = torch.floor(y.data) + 0.6
    for mode in ("bilinear", "bicubic"):
        assert torch.autograd.gradcheck(lambda a, b, c, mode=mode: sample_erp(a, b, c, mode), (img, x, y), eps=1e-6,
                                        atol=1e-5)


@pytest.mark.parametrize("device", devices())
def test_torch_keeps_device_and_dtype(device):
    torch = pytest.importorskip("torch")
    img = torch.rand(2, 3, 8, 16, device=device)
    x, y = _random_positions(np.random.default_rng(0), (4, 4), 8, 16)
    grid = SamplingGrid(x, y, (8, 16))
    out = grid(img)
    assert out.device.type == device and out.dtype == torch.float32 and out.shape == (2, 3, 4, 4)
    # the same float32 positions; the kernels may wrap |x| <= 2W = 32 px differently (one rounding at that scale,
    # times values in [0, 1) that change by at most 1 per px) and blend in another order (~10 roundings of values <= 1)
    atol = 2.0**-24 * 32 + 10 * 2.0**-24
    np.testing.assert_allclose(out.cpu().numpy(), grid(img.cpu().numpy()), atol=atol, rtol=0)
    u8 = (img * 255).to(torch.uint8)
    out8 = grid(u8)
    assert out8.dtype == torch.uint8
    np.testing.assert_array_equal(grid(u8, kernel="torch").cpu().numpy(), grid(u8.cpu().numpy()))


def test_errors():
    img = np.zeros((3, 4, 8))
    grid = SamplingGrid(np.zeros((2, 2)), np.zeros((2, 2)), (4, 8))
    with pytest.raises(ValueError, match=r"size \(H, W\) = \(4, 8\)"):
        grid(np.zeros((3, 5, 8)))
    with pytest.raises(ValueError, match="mode must be one of"):
        grid(img, "cubic")
    with pytest.raises(ValueError, match="kernel must be one of"):
        grid(img, kernel="cuda")
    with pytest.raises(ValueError, match="at least 3 dimensions"):
        grid(np.zeros((4, 8)))
    with pytest.raises(TypeError, match="real floating or integer"):
        grid(np.zeros((1, 4, 8), dtype=complex))
    with pytest.raises(ValueError, match="same shape"):
        SamplingGrid(np.zeros((2, 2)), np.zeros((2, 3)), (4, 8))
    with pytest.raises(ValueError, match="boundary must be one of"):
        SamplingGrid(np.zeros((2, 2)), np.zeros((2, 2)), (4, 8), boundary="wrap")
    with pytest.raises(TypeError, match="src_size"):
        SamplingGrid(np.zeros((2, 2)), np.zeros((2, 2)), 4)
    with pytest.raises(ValueError, match="kernel='torch' needs a torch tensor"):
        grid(img, kernel="torch")
    torch = pytest.importorskip("torch")
    with pytest.raises(ValueError, match="CPU image and positions without autograd"):
        grid(torch.zeros(3, 4, 8, requires_grad=True), kernel="numpy")


@pytest.mark.skipif(not hasattr(__import__("os"), "fork") or not sk.has_numba(), reason="needs fork() and numba")
def test_regression_numba_kernel_in_forked_child():
    """DataLoader-style workers forked after the parallel kernel ran must not abort (GNU OpenMP fork issue)."""
    import multiprocessing as mp

    img = np.random.default_rng(0).random((3, 16, 32)).astype(np.float32)
    ref = sk.rotate_erp(img, sk.rotation_z(0.3))  # starts the kernel's thread pool in this process
    with mp.get_context("fork").Pool(1) as pool:
        out = pool.apply(sk.rotate_erp, (img, sk.rotation_z(0.3)))
    np.testing.assert_array_equal(out, ref)
