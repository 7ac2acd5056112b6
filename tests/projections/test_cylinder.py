"""Cylindrical bands and MPF-net's tri-cylinder: the geometry, the round trips, flows back to ERP."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spherekit import strategies as sks
from spherekit.coords import pixel_grid
from spherekit.projections import ERP, resample, resample_flow
from spherekit.projections.cylinder import TRI_CYLINDER_AXES, Cylinder, TriCylinder

EPS = np.finfo(np.float64).eps


def _angle(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def test_the_axes_are_rotations_about_z_x_y():
    for k, axis in enumerate(([0, 0, 1], [1, 0, 0], [0, 1, 0])):
        M = TRI_CYLINDER_AXES[k]
        assert np.allclose(M @ M.T, np.eye(3)) and np.isclose(np.linalg.det(M), 1.0)
        assert np.array_equal(M @ np.array(axis, float), [0, 0, 1])  # the band's local z is its axis


def test_columns_are_erp_longitudes_and_rows_mercator_latitudes():
    h, W = 16, 32
    c = Cylinder(h, W)
    x, y = pixel_grid(h, W)
    rays = c.pixel_to_ray(x, y)
    erp = ERP(8, W).pixel_to_ray(x, np.full_like(y, 3.5))  # ERP's equator row (between rows 3 and 4)
    lon_c, lon_e = np.arctan2(rays[..., 1], rays[..., 0]), np.arctan2(erp[..., 1], erp[..., 0])
    np.testing.assert_allclose(lon_c, lon_e, atol=8 * EPS)
    lat = np.arcsin(rays[..., 2])
    # Mercator: asinh(tan lat) is linear in the row, +-45 degrees at the outer pixel edges
    merc = np.arcsinh(np.tan(lat[:, 0]))
    np.testing.assert_allclose(np.diff(merc), -math.asinh(1.0) / (h / 2), rtol=1e-12)
    np.testing.assert_allclose(c.pixel_to_ray(np.array(0.0), np.array(-0.5))[2], math.sin(math.pi / 4), atol=8 * EPS)


@settings(max_examples=80, deadline=None)
@given(d=sks.unit_vectors(), h=st.integers(8, 64), W=st.integers(2, 128))
def test_tri_cylinder_round_trip_and_the_band_rule(d, h, W):
    t = TriCylinder(h, W)
    x, y, ok = t.ray_to_pixel(d)
    k = int(t.band_of(d))
    assert bool(ok) and -0.5 <= float(x) < W - 0.5
    assert int(float(y) // h) == k
    # the assigned band sees the ray within 35.27 degrees of its centre circle: never near the band's edge
    local = TRI_CYLINDER_AXES[k] @ d
    assert abs(local[2]) <= 1 / math.sqrt(3) + 1e-12
    yl = float(y) - k * h
    edge = (h / 2) * (1 - math.asinh(math.tan(math.asin(1 / math.sqrt(3)))) / math.asinh(1.0))
    assert edge - 0.5 - 1e-9 <= yl <= h - 0.5 - edge + 1e-9
    assert _angle(t.pixel_to_ray(x, y), d) < 64 * EPS


@settings(max_examples=40, deadline=None)
@given(d=sks.unit_vectors(), R=sks.rotations())
def test_cylinder_round_trip_about_any_axis(d, R):
    c = Cylinder(20, 40, R)
    x, y, ok = c.ray_to_pixel(d)
    assert _angle(c.pixel_to_ray(x, y), d) < 64 * EPS
    lat = math.degrees(math.asin(np.clip((R @ d)[2], -1, 1)))
    if abs(lat) < 40:
        assert bool(ok)


def test_images_on_the_stack_and_autograd():
    torch = pytest.importorskip("torch")
    H, W = 16, 32
    img = np.random.default_rng(1).random((3, H, W))
    t = TriCylinder(8, W)
    stack = resample(img, ERP(H, W), t)
    band0 = resample(img, ERP(H, W), t.bands[0])
    np.testing.assert_allclose(stack[:, :8], band0, atol=1e-12)
    x = torch.tensor(img, requires_grad=True)
    resample(x, ERP(H, W), t).sum().backward()
    assert float(x.grad.abs().sum()) > 0


@settings(max_examples=10, deadline=None)
@given(R=sks.small_rotations(8.0))
def test_a_rotation_flow_on_the_stack_comes_back_as_the_erp_rotation_flow(R):
    h, H, W = 24, 24, 48
    t = TriCylinder(h, W)
    x, y = pixel_grid(*t.size)
    band = np.floor(y / h)
    yl = y - band * h
    e = t.band_ray(band, x, yl) @ R.T
    ex, ey = np.zeros_like(x), np.zeros_like(y)
    for k, b in enumerate(t.bands):
        bx, by, _ = b.ray_to_pixel(e)
        sel = band == k
        ex[sel], ey[sel] = bx[sel], by[sel]
    du = (ex - x + W / 2) % W - W / 2  # the endpoint on the start's own cylinder, nearest around the axis
    got, valid = resample_flow(np.stack([du, ey - yl]), t, ERP(H, W))
    xe, ye = pixel_grid(H, W)
    qx, qy, _ = ERP(H, W).ray_to_pixel(ERP(H, W).pixel_to_ray(xe, ye) @ R.T)
    want = np.stack([(qx - xe + W / 2) % W - W / 2, qy - ye])
    assert valid.all()
    # bilinear interpolation of the ray fields: h^2/8 (|D_xx| + |D_yy|), the band's pixel h at most 2 pi / W rad
    # (the Mercator rows are finer), D = (R - I) d with |D''| <= theta per rad^2, in ERP columns at <= 45 deg
    theta = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    tol = 2 * theta * (2 * np.pi / W) ** 2 / 8 * W / (2 * np.pi) / np.cos(np.pi / 4) + 1e-9
    band_rows = np.abs(ye - (H - 1) / 2) < H / 4
    assert np.abs(got - want)[:, band_rows].max() <= tol


def test_bad_input():
    with pytest.raises(ValueError, match="band_height"):
        TriCylinder(4, 32)
    with pytest.raises(ValueError, match="max_lat_deg"):
        TriCylinder(8, 32, max_lat_deg=30.0)
    with pytest.raises(ValueError, match="max_lat_deg"):
        Cylinder(8, 32, max_lat_deg=90.0)
    with pytest.raises(ValueError, match="rotation"):
        Cylinder(8, 32, np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(TypeError, match="Projection"):
        resample_flow(np.zeros((2, 24, 32)), "tricylinder", ERP(16, 32))
    with pytest.raises(ValueError, match="flow"):
        resample_flow(np.zeros((2, 23, 32)), TriCylinder(8, 32), ERP(16, 32))
