"""The compiled kernel's fixed-point bilinear path for 8- and 16-bit images, against the float reference.

The bound follows the arithmetic: each weight is rounded to a multiple of `2**-FIXED_BITS`
(error at most half a step), a bilinear sample changes by at most the neighbours' range per
unit of weight in each direction, and the float32 reference adds a few ulps of the values;
rounding both to integers then differs by at most the ceiling of that sum.
"""

import math

import numpy as np
import pytest

import spherekit as sk
from spherekit.sampling import SamplingGrid

pytestmark = pytest.mark.skipif(not sk.has_numba(), reason="needs numba")

INT_DTYPES = [np.uint8, np.uint16, np.int16]  # unsigned and signed (negative sums shift right)


def _bound(dtype, positions_dtype=np.float32):
    from spherekit.sampling._numba import FIXED_BITS

    info = np.iinfo(dtype)
    span = float(info.max) - float(info.min)
    step = 2.0 ** -(FIXED_BITS + 1)                      # half a weight step
    quantised = span * (2 * step + step * step * 2)      # both directions and their cross term
    reference = 8 * span * np.finfo(positions_dtype).eps  # the float32 reference's own rounding
    return math.ceil(quantised + reference)


def _images(dtype, H, W, rng):
    info = np.iinfo(dtype)
    lo, hi = float(info.min), float(info.max)
    ramp = np.linspace(lo, hi, W)[None, None, :] * np.ones((1, H, 1))   # a full-range gradient
    noise = rng.uniform(lo, hi, (2, H, W))                              # steep edges everywhere
    return np.concatenate([ramp, noise]).round().astype(dtype)


@pytest.mark.parametrize("dtype", INT_DTYPES)
def test_fixed_point_is_within_the_documented_bound_of_the_float_kernel(dtype):
    rng = np.random.default_rng(0)
    H, W = 24, 48
    img = _images(dtype, H, W, rng)
    grid = SamplingGrid.from_rotation(sk.random_rotation(seed=5), H, W)
    fixed = grid(img, "bilinear", kernel="numba").astype(np.float64)
    ref = grid(img, "bilinear", kernel="numpy").astype(np.float64)
    bound = _bound(dtype)
    assert bound == (1 if np.dtype(dtype).itemsize == 1 else 3)  # the documented differences
    assert np.abs(fixed - ref).max() <= bound


@pytest.mark.parametrize("dtype", INT_DTYPES)
def test_fixed_point_is_exact_at_representable_weights(dtype):
    """Quarter-pixel positions have exact weights in both kernels: the results are identical."""
    rng = np.random.default_rng(1)
    H, W = 16, 32
    img = _images(dtype, H, W, rng)
    qx = rng.integers(0, 4 * (W - 1), (9, 13)) / 4.0
    qy = rng.integers(0, 4 * (H - 1), (9, 13)) / 4.0
    grid = SamplingGrid(qx, qy, (H, W))
    np.testing.assert_array_equal(grid(img, "bilinear", kernel="numba"), grid(img, "bilinear", kernel="numpy"))


@pytest.mark.parametrize("dtype", INT_DTYPES)
def test_every_layout_and_batch_gives_the_same_fixed_point_result(dtype):
    rng = np.random.default_rng(2)
    H, W = 12, 24
    hwc = _images(dtype, H, W, rng)                      # (3, H, W)
    batch = np.stack([hwc, hwc[::-1]])                   # (2, 3, H, W)
    grid = SamplingGrid.from_rotation(sk.random_rotation(seed=3), H, W)
    two = SamplingGrid.from_rotation(sk.random_rotation(2, seed=4), H, W)
    want = grid(batch, "bilinear", kernel="numba")
    last = np.ascontiguousarray(np.moveaxis(batch, 1, -1))
    np.testing.assert_array_equal(np.moveaxis(grid(last, "bilinear", kernel="numba", channel_axis=-1), -1, 1), want)
    np.testing.assert_array_equal(grid(batch[1], "bilinear", kernel="numba"), want[1])
    per_sample = two(batch, "bilinear", kernel="numba")
    for k in range(2):
        one = SamplingGrid(two.x[k], two.y[k], (H, W))
        np.testing.assert_array_equal(per_sample[k], one(batch[k], "bilinear", kernel="numba"))
    assert np.abs(per_sample.astype(float) - two(batch, "bilinear", kernel="numpy")).max() <= _bound(dtype)


def test_wide_integers_and_other_modes_keep_float_weights():
    from spherekit.sampling._numba import uses_fixed_point

    assert uses_fixed_point(np.dtype(np.uint8), 1) and uses_fixed_point(np.dtype(np.int16), 1)
    assert not uses_fixed_point(np.dtype(np.int32), 1) and not uses_fixed_point(np.dtype(np.float32), 1)
    assert not uses_fixed_point(np.dtype(np.uint8), 0) and not uses_fixed_point(np.dtype(np.uint8), 2)


def test_strided_channels_last_and_read_only_images_share_one_specialisation():
    """Channels-last, strided and read-only images run the same compiled specialisation."""
    from spherekit._parallel import parallel_allowed
    from spherekit.sampling import _numba

    rng = np.random.default_rng(3)
    H, W = 12, 24
    hwc = (rng.random((H, W, 3)) * 255).astype(np.uint8)
    grid = SamplingGrid.from_rotation(sk.random_rotation(seed=6), H, W)
    want = grid(hwc, "bilinear", kernel="numba", channel_axis=-1)
    build = _numba._BILINEAR_FIXED.builds[0 if parallel_allowed() else 1]
    n = len(build.signatures)
    frozen = hwc.copy()
    frozen.flags.writeable = False
    wide = np.zeros((H, 2 * W, 3), np.uint8)
    wide[:, ::2] = hwc
    np.testing.assert_array_equal(grid(frozen, "bilinear", kernel="numba", channel_axis=-1), want)
    np.testing.assert_array_equal(grid(wide[:, ::2], "bilinear", kernel="numba", channel_axis=-1), want)
    assert len(build.signatures) == n
