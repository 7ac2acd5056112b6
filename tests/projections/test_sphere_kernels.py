"""SphereNet's kernel positions: the pixel grid at the equator, one kernel rigidly rotated at every latitude, the seam."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from spherekit import strategies as sks
from spherekit.coords import lonlat_to_ray, pixel_to_ray
from spherekit.projections.sphere_kernels import sphere_kernel_positions

EPS = np.finfo(np.float64).eps
# a position is ~10 float64 operations on angles <= pi (lon/lat of the centre, tan, cos, sin, atan2, the sum),
# each rounding by <= 1 ulp of pi, then scaled to pixels by W / (2 pi): <= 10 eps pi W / (2 pi) = 5 eps W pixels
def _position_tol(H, W):
    return 16 * EPS * max(H, W)


kernels = st.sampled_from([1, 3, 5, 7])
small = st.integers(1, 3)


def _fits(H, W, k, d):
    return (k - 1) // 2 * d * max(2 * math.pi / W, math.pi / H) < math.pi / 2


@settings(max_examples=40, deadline=None)
@given(sks.erp_sizes(3, 41, ratio=None), kernels, small)
def test_equator_kernel_is_the_regular_pixel_grid(size, k, d):
    H, W = size
    assume(H % 2 == 1 and _fits(H, W, k, d))  # odd H: row (H - 1)/2 lies on the equator
    x, y = sphere_kernel_positions(H, W, k, dilation=d)
    i, c = (H - 1) // 2, (k - 1) // 2
    off = (np.arange(k) - c) * d
    cols = np.arange(W)[:, None, None] + off[None, None, :]
    want_x = (cols + 0.5) % W - 0.5
    want_y = np.broadcast_to(i + off[:, None], (W, k, k))
    tol = _position_tol(H, W)
    gap = (x[i] - want_x + W / 2) % W - W / 2  # compared modulo the period: -0.5 and W - 0.5 are one column
    assert np.abs(gap).max() <= tol
    assert np.abs(y[i] - want_y).max() <= tol


@settings(max_examples=40, deadline=None)
@given(sks.erp_sizes(4, 40, ratio=None), kernels, small, small)
def test_every_latitude_sees_the_equator_kernel_rigidly_rotated(size, k, d, s):
    """The angles between every two taps (the centre ray among them) are those of the kernel of local
    longitudes `alpha` and latitudes `beta` around a ray on the equator, at every row."""
    H, W = size
    assume(_fits(H, W, k, d))
    x, y = sphere_kernel_positions(H, W, k, stride=s, dilation=d)
    c = (k - 1) // 2
    steps = (np.arange(k) - c) * d
    alpha = np.broadcast_to(steps[None, :] * 2 * math.pi / W, (k, k))
    beta = np.broadcast_to(-steps[:, None] * math.pi / H, (k, k))
    ref = lonlat_to_ray(alpha, beta).reshape(-1, 3)
    gram_ref = ref @ ref.T
    rays = pixel_to_ray(x, y, H, W).reshape(x.shape[0], x.shape[1], k * k, 3)
    gram = np.einsum("ijad,ijbd->ijab", rays, rays)
    # a ray moves by <= 2 pi / W per pixel of error in x (pi / H in y); a Gram entry by twice that
    tol = 2 * (2 * math.pi / min(W, 2 * H)) * _position_tol(H, W) + 8 * EPS
    assert np.abs(gram - gram_ref).max() <= tol
    cy, cx = np.meshgrid(np.arange(0, H, s) * 1.0, np.arange(0, W, s) * 1.0, indexing="ij")
    centre = pixel_to_ray(cx, cy, H, W)
    assert np.abs(rays[:, :, c * k + c] - centre).max() <= tol


@settings(max_examples=30, deadline=None)
@given(sks.erp_sizes(4, 40, ratio=None), kernels, small, small)
def test_columns_share_one_kernel_shifted_and_wrapped_at_the_seam(size, k, d, s):
    H, W = size
    assume(_fits(H, W, k, d))
    x, y = sphere_kernel_positions(H, W, k, stride=s, dilation=d)
    Ho, Wo = x.shape[:2]
    assert (Ho, Wo) == ((H - 1) // s + 1, (W - 1) // s + 1)  # nn.Conv2d's with padding d (k - 1) / 2
    pad = d * (k - 1) // 2
    assert Ho == (H + 2 * pad - d * (k - 1) - 1) // s + 1
    assert ((-0.5 <= x) & (x < W - 0.5)).all() and ((-0.5 <= y) & (y <= H - 0.5)).all()
    shift = s * np.arange(Wo)[None, :, None, None]
    gap = (x - x[:, :1] - shift + W / 2) % W - W / 2
    tol = 2 * _position_tol(H, W)
    assert np.abs(gap).max() <= tol
    assert np.abs(y - y[:, :1]).max() <= tol


def test_kernel_taps_cross_the_seam_and_the_pole():
    H, W = 9, 18
    x, y = sphere_kernel_positions(H, W, 3)
    tol = _position_tol(H, W)
    assert np.abs(x[4, 0, 1] - [W - 1, 0, 1]).max() <= tol  # on the equator, column 0's left tap is column W - 1
    # row 0 is 10 degrees from the pole: its top middle tap, 20 degrees north, is 10 degrees down the other side
    assert abs(x[0, 3, 0, 1] - (3 + W / 2)) <= tol and abs(y[0, 3, 0, 1] - 0.0) <= tol


@pytest.mark.parametrize("kwargs, err, match", [
    (dict(H=8, W=16, kernel_size=2), ValueError, "odd"),
    (dict(H=8, W=16, kernel_size=0), ValueError, "kernel_size must be >= 1"),
    (dict(H=8, W=16, kernel_size=3.0), TypeError, "kernel_size must be an int"),
    (dict(H=8, W=16, kernel_size=True), TypeError, "kernel_size must be an int"),
    (dict(H=8, W=16, kernel_size=3, stride=0), ValueError, "stride must be >= 1"),
    (dict(H=8, W=16, kernel_size=3, dilation=-1), ValueError, "dilation must be >= 1"),
    (dict(H=4, W=8, kernel_size=7), ValueError, "90 degrees"),
    (dict(H=0, W=8, kernel_size=3), ValueError, "H"),
    (dict(H=True, W=8, kernel_size=3), TypeError, "H and W"),
])
def test_bad_input_is_refused(kwargs, err, match):
    with pytest.raises(err, match=match):
        sphere_kernel_positions(**kwargs)
