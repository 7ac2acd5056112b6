"""Augmentations: exact against the analytic rotation flow, photometrically consistent, numpy and torch."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import spherekit as sk
from spherekit import strategies as sks
from spherekit.data import (
    SphericalAugment,
    color_jitter,
    flip_horizontal,
    flip_vertical,
    render_pair,
    roll_yaw,
)

from .helpers import analytic_rotation_flow, warp_error

H, W = 12, 24
MIRROR_Y = np.diag([1.0, -1.0, 1.0])      # θ → −θ
MIRROR_Z = np.diag([1.0, 1.0, -1.0])      # φ → −φ


def _sample(Q):
    return {"flow": analytic_rotation_flow(Q, H, W), "valid": np.ones((H, W), bool)}


def _wrapdiff(a, b):
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    d[..., 0, :, :] = np.remainder(d[..., 0, :, :] + W / 2, W) - W / 2
    return np.abs(d).max()


@given(sks.rotations())
def test_horizontal_flip_is_the_mirrored_motion(Q):
    """Flipping the pair = the motion S Q S with S the mirror y → −y (so column m ↔ W − 1 − m)."""
    flipped = flip_horizontal(_sample(Q))["flow"]
    assert _wrapdiff(flipped, analytic_rotation_flow(MIRROR_Y @ Q @ MIRROR_Y, H, W)) < 1e-9
    assert np.all(flipped[0] >= -W / 2) and np.all(flipped[0] < W / 2)


@given(sks.rotations())
def test_vertical_flip_is_the_mirrored_motion(Q):
    flipped = flip_vertical(_sample(Q))["flow"]
    assert _wrapdiff(flipped, analytic_rotation_flow(MIRROR_Z @ Q @ MIRROR_Z, H, W)) < 1e-9


@given(sks.rotations(), st.integers(-30, 30))
def test_yaw_roll_is_the_conjugated_motion(Q, k):
    """Rolling by k columns = viewing both frames rotated by Rz(−2πk/W): the motion Rzᵀ... conjugated."""
    rolled = roll_yaw(_sample(Q), k)["flow"]
    Rz = sk.rotation_z(-2 * np.pi * k / W)
    assert _wrapdiff(rolled, analytic_rotation_flow(Rz.T @ Q @ Rz, H, W)) < 1e-9


@pytest.fixture(scope="module")
def pair():
    out = render_pair(48, 96, rotation=sk.rotation_z(0.2) @ sk.rotation_x(0.15), translation=[0.15, 0.1, 0.0],
                      seed=5, texture_size=64)
    return {k: out[k] for k in ("image1", "image2", "flow", "valid", "depth", "flow_orthogonal")}


@pytest.mark.parametrize("aug", [lambda s: roll_yaw(s, 17), flip_horizontal, flip_vertical,
                                 lambda s: flip_vertical(flip_horizontal(roll_yaw(s, -5)))],
                         ids=["roll", "hflip", "vflip", "all"])
def test_photometric_consistency_is_kept(pair, aug):
    before = warp_error(pair["image1"], pair["image2"], pair["flow"]).mean()
    out = aug(pair)
    after = warp_error(out["image1"], out["image2"], out["flow"]).mean()
    assert after < 0.03 and abs(after - before) < 0.2 * before + 1e-4
    assert "flow_orthogonal" not in out and out["depth"].shape == pair["depth"].shape
    # a wrong sign would not match: flip without negating du
    if aug is flip_horizontal:
        bad = out["flow"].copy()
        bad[0] = -bad[0]
        assert warp_error(out["image1"], out["image2"], bad).mean() > 2 * after


def test_flips_are_involutions_and_rolls_compose(pair):
    for f in (flip_horizontal, flip_vertical):
        back = f(f(pair))
        for k in ("image1", "image2", "valid", "depth"):
            np.testing.assert_array_equal(back[k], pair[k])
        assert _wrapdiff_big(back["flow"], pair["flow"]) < 1e-5
    r = roll_yaw(roll_yaw(pair, 7), -7)
    np.testing.assert_array_equal(r["image1"], pair["image1"])
    np.testing.assert_array_equal(r["flow"], pair["flow"])


def _wrapdiff_big(a, b):
    Wb = a.shape[-1]
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    d[0] = np.remainder(d[0] + Wb / 2, Wb) - Wb / 2
    return np.abs(d).max()


def test_torch_and_numpy_agree(pair):
    t = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in pair.items()}
    for f in (lambda s: roll_yaw(s, 9), flip_horizontal, flip_vertical):
        a, b = f(pair), f(t)
        for k in a:
            assert isinstance(b[k], torch.Tensor)
            np.testing.assert_allclose(b[k].numpy(), a[k], atol=1e-6)
    ja = color_jitter(pair, 3)
    jb = color_jitter(t, 3)
    np.testing.assert_allclose(jb["image1"].numpy(), ja["image1"], atol=1e-5)


def test_color_jitter_changes_only_images(pair):
    j = color_jitter(pair, np.random.default_rng(1), brightness=0.4, contrast=0.4, saturation=0.4, gamma=0.3)
    np.testing.assert_array_equal(j["flow"], pair["flow"])
    assert np.abs(j["image1"] - pair["image1"]).mean() > 1e-3
    assert 0 <= j["image1"].min() and j["image1"].max() <= 1
    # the same transform on both frames: the photometric match survives
    assert warp_error(j["image1"], j["image2"], j["flow"]).mean() < 0.04
    s255 = {k: (v * 255 if k.startswith("image") else v) for k, v in pair.items()}
    j255 = color_jitter(s255, 1, brightness=0.4, contrast=0.4, saturation=0.4, gamma=0.3, max_value=255.0)
    np.testing.assert_allclose(j255["image1"], j["image1"] * 255, rtol=1e-4, atol=1e-3)
    asym = color_jitter(pair, 1, asymmetric=0.2)
    same = color_jitter(pair, 1)
    np.testing.assert_allclose(asym["image1"], same["image1"])
    assert np.abs(asym["image2"] - same["image2"]).mean() > 1e-4


@settings(max_examples=10)
@given(st.integers(0, 2**31 - 1))
def test_spherical_augment_keeps_consistency(seed):
    s = render_pair(16, 32, rotation=sk.rotation_y(0.2), seed=1, texture_size=32)
    pair = {k: s[k] for k in ("image1", "image2", "flow", "valid")}
    aug = SphericalAugment(hflip=0.5, vflip=0.5, color={"brightness": 0.2}, seed=seed)
    out = aug(pair)
    assert warp_error(out["image1"], out["image2"], out["flow"]).mean() < 0.05
    np.testing.assert_array_equal(out["valid"], pair["valid"])    # all True here; any permutation keeps it


def test_augment_errors():
    good = {"image1": np.zeros((3, 4, 8)), "flow": np.zeros((2, 4, 8))}
    with pytest.raises(TypeError, match="mapping"):
        flip_horizontal([1, 2])
    with pytest.raises(ValueError, match="'flow'"):
        flip_horizontal({"image1": np.zeros((3, 4, 8))})
    with pytest.raises(ValueError, match=r"\(\.\.\., 2, H, W\)"):
        flip_horizontal({"flow": np.zeros((3, 4, 8))})
    with pytest.raises(TypeError, match=r"sample\['flow'\] must be a numpy array or a torch tensor, got list"):
        flip_horizontal({"flow": [[[0.0]]]})
    with pytest.raises(TypeError, match=r"sample\['flow'\] must be a real floating or integer array, got dtype bool"):
        flip_horizontal({"flow": np.zeros((2, 4, 8), bool)})
    with pytest.raises(ValueError, match="spatial size"):
        flip_horizontal({"image1": np.zeros((3, 4, 9)), "flow": np.zeros((2, 4, 8))})
    with pytest.raises(TypeError, match="shift"):
        roll_yaw(good, 1.5)
    with pytest.raises(ValueError, match="brightness"):
        color_jitter(good, 0, brightness=1.5)
    with pytest.raises(ValueError, match="hflip"):
        SphericalAugment(hflip=2.0)
