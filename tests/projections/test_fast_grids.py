"""The fast numpy grid builds (separable rays, closed forms for cube ⇄ ERP) agree with the full-ray-field reference.

`projection_grid` builds numpy grids from separable ray factors in row blocks, with closed
forms for an unrotated cubemap and ERP; `reference_grid` rotates the whole ray field. Both
must read the same values, seams, poles and face edges included, and give the same validity.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import spherekit as sk
from spherekit import strategies as sks
from spherekit.projections import (
    ERP,
    Cubemap,
    Perspective,
    TangentImages,
    cubemap_to_erp,
    erp_to_cubemap,
    resample_antialiased,
)
from spherekit.projections.any_to_any import reference_grid

POLY = sks.SphericalPolynomial(
    np.array([0.3, -0.1]),
    np.array([[0.5, -0.2, 0.7], [0.1, 0.3, -0.4]]),
    np.array([[[0.3, 0.2, 0.0], [0.2, -0.1, 0.4], [0.0, 0.4, 0.2]]] * 2),
)
SKEWED = np.array([[9.0, 1.5, 6.2], [0.0, 8.0, 4.9], [0.0, 0.0, 1.0]])
PROJECTIONS = {
    "erp": ERP(16, 32),
    "view": Perspective(12, 70.0, R=sk.view_rotation(40, -25, 10)),
    "skewed": Perspective((10, 14), K=SKEWED, R=sk.view_rotation(-120, 30)),
    "horizon": Cubemap(6),
    "dice": Cubemap(5, "dice"),
    "tangent": TangentImages(6),
}
ROTATIONS = {"none": None, "random": sk.random_rotation(seed=3), "quarter": np.asarray(sk.rotation_z(np.pi / 2))}


def image_of(proj):
    """Exact values of the smooth test function at the pixels of `proj` (0 where no ray)."""
    rays = np.asarray(proj.pixel_rays(dtype=np.float64))
    img = np.asarray(POLY(rays))
    return img * np.asarray(proj.valid_mask())


@pytest.mark.parametrize("rname", list(ROTATIONS))
@pytest.mark.parametrize("dname", list(PROJECTIONS))
@pytest.mark.parametrize("sname", list(PROJECTIONS))
def test_fast_grid_reads_what_the_reference_reads(sname, dname, rname):
    src, dst, R = PROJECTIONS[sname], PROJECTIONS[dname], ROTATIONS[rname]
    img = image_of(src)
    fast, fvalid = sk.projection_grid(src, dst, R, dtype=np.float64)
    ref, rvalid = reference_grid(src, dst, R, dtype=np.float64)
    np.testing.assert_array_equal(fvalid, rvalid)
    for mode in ("nearest", "bilinear", "bicubic"):
        a, b = fast(img, mode) * fvalid, ref(img, mode) * rvalid
        # rays on an edge between two tiles may be read from either tile (the same value to
        # interpolation error); everywhere else the positions are the same to float rounding
        tol = 1e-9 if mode != "nearest" and sname not in ("horizon", "dice", "tangent") else 2e-2
        if mode == "nearest":
            assert np.mean(np.abs(a - b) > 1e-9) < 0.02
        else:
            np.testing.assert_allclose(a, b, atol=tol)


def test_batched_rotations_build_one_grid_per_rotation():
    Rs = sk.random_rotation(3, seed=1)
    src, dst = Cubemap(6), Perspective(9, 80.0)
    grid, valid = sk.projection_grid(src, dst, Rs)
    assert grid.batch_shape == (3,) and valid.shape == (3, 9, 9)
    img = image_of(src).astype(np.float32)
    out = grid(img)
    for k in range(3):
        g, v = sk.projection_grid(src, dst, Rs[k])
        np.testing.assert_array_equal(out[k], g(img))
        np.testing.assert_array_equal(valid[k], v)


@settings(max_examples=25, deadline=None)
@given(R=sks.rotations(), fov=st.floats(20.0, 150.0), yaw=st.floats(-180, 180), pitch=st.floats(-89, 89))
def test_perspective_positions_match_the_reference(R, fov, yaw, pitch):
    src, dst = ERP(16, 32), Perspective((7, 9), fov, R=sk.view_rotation(yaw, pitch))
    fast, fv = sk.projection_grid(src, dst, R, dtype=np.float64)
    ref, rv = reference_grid(src, dst, R, dtype=np.float64)
    d = np.abs(fast.x - ref.x)
    np.testing.assert_allclose(np.minimum(d, 32 - d), 0, atol=1e-9)      # x is periodic
    np.testing.assert_allclose(fast.y, ref.y, atol=1e-9)
    np.testing.assert_array_equal(fv, rv)


@pytest.mark.parametrize("k", [2, 3])
def test_supersampled_grids_match_the_reference(k):
    """A torch rotation that requires grad takes the reference path: both must agree."""
    torch = pytest.importorskip("torch")
    src, dst = ERP(32, 64), Cubemap(4, "dice")
    img = image_of(src)
    R = sk.random_rotation(seed=7)
    fast, fvalid = resample_antialiased(img, src, dst, R, antialias=k, return_valid=True)
    Rt = torch.tensor(R, requires_grad=True)
    ref, rvalid = resample_antialiased(torch.from_numpy(img), src, dst, Rt, antialias=k, return_valid=True)
    np.testing.assert_allclose(fast, ref.detach().numpy(), atol=1e-9)
    np.testing.assert_array_equal(fvalid, rvalid.numpy())


@pytest.mark.parametrize("S", [1, 2, 7, 16])
def test_dice_and_horizon_give_the_same_faces(S):
    img = image_of(ERP(2 * S + 2, 4 * S + 4)).astype(np.float32)
    faces = erp_to_cubemap(img, S)
    dice = erp_to_cubemap(img, S, layout="dice")
    horizon = erp_to_cubemap(img, S, layout="horizon")
    np.testing.assert_array_equal(sk.projections.faces_from_layout(dice, "dice"), faces)
    np.testing.assert_array_equal(sk.projections.faces_from_layout(horizon, "horizon"), faces)
    assert not dice[..., :S, :S].any()                                     # blank cells are zero
    H, W = 2 * S + 2, 4 * S + 4
    back = cubemap_to_erp(faces, H, W)
    np.testing.assert_array_equal(cubemap_to_erp(dice, H, W, layout="dice"), back)
    np.testing.assert_array_equal(cubemap_to_erp(horizon, H, W, layout="horizon"), back)
    np.testing.assert_array_equal(cubemap_to_erp(list(faces), H, W, layout="list"), back)


def test_dice_grid_skips_the_blank_cells():
    """Regression: the validity pass ran over every blank cell of a dice cubemap (seconds at 1024 px)."""
    grid, valid = sk.projection_grid(ERP(8, 16), Cubemap(3, "dice"))
    assert valid.shape == (9, 12) and valid.sum() == 6 * 9
    np.testing.assert_array_equal(valid, Cubemap(3, "dice").valid_mask())
    img = np.ones((1, 8, 16), np.float32)
    out = sk.resample(img, ERP(8, 16), Cubemap(3, "dice"))
    np.testing.assert_array_equal(out[0], valid.astype(np.float32))


def test_repeated_calls_reuse_the_grid_and_give_the_same_result():
    sk.clear_caches()
    img = (np.random.default_rng(0).random((3, 32, 64)) * 255).astype(np.uint8)
    first = erp_to_cubemap(img, 16)
    again = erp_to_cubemap(img, 16)
    np.testing.assert_array_equal(first, again)
    sk.clear_caches()
    np.testing.assert_array_equal(erp_to_cubemap(img, 16), first)


def test_integer_images_are_within_a_grey_level_of_the_rounded_float_result():
    img = (np.random.default_rng(2).random((3, 32, 64)) * 255).astype(np.uint8)
    faces = erp_to_cubemap(img, 16)
    ref = np.clip(np.floor(erp_to_cubemap(img.astype(np.float32), 16) + 0.5), 0, 255)
    # ERP sources, no padding: 8-bit images are blended with 15-bit fixed-point weights, within one grey
    # level of the rounded float result (the bound tests/test_sampling_fixed_point.py derives)
    assert faces.dtype == np.uint8 and np.abs(faces.astype(np.int16) - ref).max() <= 1
    back = cubemap_to_erp(faces, 32, 64)
    fback = cubemap_to_erp(faces.astype(np.float32), 32, 64)
    assert back.dtype == np.uint8 and np.abs(back - fback).max() <= 1.0 + 1e-3   # padding rounded too


@pytest.mark.parametrize("src, dst, k", [
    (ERP(256, 512), Cubemap(128), 1), (ERP(256, 512), Cubemap(64), 2), (ERP(256, 512), Cubemap(32), 5),
    (Perspective(256, 90), ERP(256, 512), 2), (Perspective(128, 90), ERP(256, 512), 1),
])
def test_antialias_auto_triggers_as_documented(src, dst, k):
    assert sk.projections.antialias_factor(src, dst) == k
