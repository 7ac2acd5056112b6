"""Equator / poles / centre masks (official rounding included) and latitude bands (spherekit.regions)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from spherekit import R_ORTHO, erp_rays, row_latitudes
from spherekit.area import pixel_area
from spherekit.regions import REGIONS, band_means, latitude_bands, official_equator_rows, region_masks

from .conftest import devices


@pytest.mark.parametrize("rounding", ["center", "official"])
def test_fixture_pole_masks(geometry_fixture, rounding):
    """At 32×64 both roundings reproduce generate_polemask: Poles (A) and the rotated Center (B)."""
    m = region_masks(32, 64, rounding=rounding)
    np.testing.assert_array_equal(m["poles"], geometry_fixture["polemask_A"][0].astype(bool))
    np.testing.assert_array_equal(m["center"], geometry_fixture["polemask_B"][0].astype(bool))
    np.testing.assert_array_equal(m["equator"], ~geometry_fixture["polemask_A"][0].astype(bool))


@pytest.mark.parametrize(
    "H, top, bottom, center_fraction",
    # official_measurements.txt section 5 (generate_polemask run on CPU)
    [(12, 2, 4, 0.2222), (20, 4, 6, 0.2150), (32, 8, 8, 0.2031), (64, 16, 16, 0.2012), (100, 24, 26, 0.2020)],
)
def test_official_rounding_matches_measurements(H, top, bottom, center_fraction):
    m = region_masks(H, 2 * H, rounding="official")
    col = m["poles"][:, 0]
    assert col[: H // 2].sum() == top and col[H // 2:].sum() == bottom
    assert m["poles"].mean() == 0.5
    assert abs(m["center"].mean() - center_fraction) < 6e-5


def test_official_rows_round_half_to_even():
    assert official_equator_rows(12) == (2, 8)  # 2.5 -> 2, 8.5 -> 8
    assert official_equator_rows(20) == (4, 14)  # 4.5 -> 4, 14.5 -> 14
    assert official_equator_rows(512) == (128, 384)


@given(st.integers(1, 64))
def test_roundings_agree_when_H_divisible_by_8(k):
    H = 8 * k
    a = region_masks(H, 2 * H, rounding="center")
    b = region_masks(H, 2 * H, rounding="official")
    np.testing.assert_array_equal(a["poles"], b["poles"])


@given(st.integers(1, 40).map(lambda k: 8 * k - 4))
def test_official_rounding_is_asymmetric_for_H_4_mod_8(H):
    col = region_masks(H, 8, rounding="official")["poles"][:, 0]
    assert col[: H // 2].sum() + 2 == col[H // 2:].sum()
    c = region_masks(H, 8, rounding="center")["poles"][:, 0]
    np.testing.assert_array_equal(c, c[::-1])  # the pixel-centre rule is symmetric


@given(st.integers(2, 80), st.integers(2, 80), st.floats(5, 85))
def test_center_rounding_definitions(H, W, polar):
    m = region_masks(H, W, polar)
    lat = np.degrees(row_latitudes(H))
    np.testing.assert_array_equal(m["poles"][:, 0], np.abs(lat) > polar)
    np.testing.assert_array_equal(m["equator"] ^ m["poles"], m["all"])
    assert m["all"].all() and set(m) == set(REGIONS)
    # "center" = the orthogonal view's poles: |latitude of R_o·d| > polar, i.e. |d_y| > sin(polar)
    d = erp_rays(H, W)
    z_in_ortho = d @ np.asarray(R_ORTHO).T
    np.testing.assert_array_equal(m["center"], np.abs(z_in_ortho[..., 2]) > math.sin(math.radians(polar)))
    for v in m.values():
        assert v.dtype == bool and v.shape == (H, W)


def test_center_is_the_poles_of_the_orthogonal_view():
    """Rotating the pole mask into the orthogonal view lands on the centre mask (up to boundary pixels)."""
    from spherekit import rotate_erp

    m = region_masks(64, 128)
    rotated = rotate_erp(m["poles"].astype(np.float64)[None], R_ORTHO, mode="nearest")[0] > 0.5
    assert (rotated != m["center"]).mean() < 0.01


def test_polar_area_fraction():
    """Poles above 45° hold 1 − sin 45° of the sphere's area (29.3 %), though half the ERP pixels."""
    H, W = 512, 1024
    m = region_masks(H, W)
    a = pixel_area(H, W)
    assert abs(a[m["poles"]].sum() / (4 * math.pi) - (1 - math.sin(math.pi / 4))) < 2e-3
    assert m["poles"].mean() == 0.5


@pytest.mark.parametrize("device", devices())
def test_torch_like(device):
    torch = pytest.importorskip("torch")
    m = region_masks(8, 16, like=torch.zeros(1, device=device), rounding="official")
    assert all(isinstance(v, torch.Tensor) and v.dtype == torch.bool and v.device.type == device for v in m.values())
    np.testing.assert_array_equal(m["poles"].cpu().numpy(), region_masks(8, 16, rounding="official")["poles"])
    bands, _ = latitude_bands(8, 16, 4, like=torch.zeros(1, device=device))
    assert bands.dtype == torch.bool and bands.shape == (4, 8, 16)


def test_region_errors():
    with pytest.raises(ValueError, match="polar_lat_deg must be in"):
        region_masks(8, 16, 90)
    with pytest.raises(ValueError, match="polar_lat_deg must be in"):
        region_masks(8, 16, 0)
    with pytest.raises(TypeError, match="polar_lat_deg must be a real number"):
        region_masks(8, 16, "45")
    with pytest.raises(ValueError, match="rounding must be"):
        region_masks(8, 16, rounding="nearest")
    with pytest.raises(ValueError, match="H must be >= 1"):
        region_masks(0, 16)
    with pytest.raises(TypeError, match="like must be"):
        region_masks(8, 16, like=[0])


@given(st.integers(1, 100), st.integers(1, 12))
def test_latitude_bands_partition(H, n):
    masks, edges = latitude_bands(H, 3, n)
    assert masks.shape == (n, H, 3) and edges.shape == (n + 1,)
    np.testing.assert_array_equal(masks.sum(axis=0), np.ones((H, 3)))
    lat = np.degrees(row_latitudes(H))
    for i in range(n):
        inside = (lat >= edges[i]) & ((lat < edges[i + 1]) | (i == n - 1))
        np.testing.assert_array_equal(masks[i, :, 0], inside)


def test_latitude_bands_explicit_edges():
    masks, edges = latitude_bands(18, 36, edges_deg=[-45, 0, 45])
    lat = np.degrees(row_latitudes(18))
    assert edges.tolist() == [-45.0, 0.0, 45.0]
    np.testing.assert_array_equal(masks[0, :, 0], (lat >= -45) & (lat < 0))
    np.testing.assert_array_equal(masks[1, :, 0], (lat >= 0) & (lat <= 45))
    assert masks.sum() < 18 * 36  # polar rows belong to no band


def test_band_means():
    masks, _ = latitude_bands(8, 16, 4)
    lat = np.degrees(row_latitudes(8))
    err = np.broadcast_to(np.abs(lat)[:, None], (3, 8, 16))  # three identical images
    means = band_means(err, masks)
    np.testing.assert_allclose(means, [(78.75 + 56.25) / 2, (33.75 + 11.25) / 2, (33.75 + 11.25) / 2,
                                       (78.75 + 56.25) / 2])
    area = pixel_area(8, 16)
    wm = band_means(err, masks, weights=area)
    rows = area[:, 0]
    ref = [(rows[6] * 56.25 + rows[7] * 78.75) / (rows[6] + rows[7])]
    np.testing.assert_allclose(wm[0], ref[0])
    assert wm[0] < means[0]  # area weighting favours the lower-latitude row
    masks_e, _ = latitude_bands(8, 16, edges_deg=[-90, -89.9, 90])
    assert np.isnan(band_means(err, masks_e)[0])


def test_band_errors():
    with pytest.raises(ValueError, match="exactly one of"):
        latitude_bands(8, 16)
    with pytest.raises(ValueError, match="exactly one of"):
        latitude_bands(8, 16, 2, edges_deg=[0, 1])
    with pytest.raises(ValueError, match="n_bands must be >= 1"):
        latitude_bands(8, 16, 0)
    with pytest.raises(TypeError, match="n_bands must be an int"):
        latitude_bands(8, 16, 2.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        latitude_bands(8, 16, edges_deg=[0, 0, 10])
    with pytest.raises(ValueError, match="at least 2 edges"):
        latitude_bands(8, 16, edges_deg=[0])
    masks, _ = latitude_bands(8, 16, 2)
    with pytest.raises(ValueError, match="masks must be"):
        band_means(np.zeros((4, 4)), masks)
    with pytest.raises(TypeError, match="error must be a numpy array"):
        band_means([[0.0]], masks)
