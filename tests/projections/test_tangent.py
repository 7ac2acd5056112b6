"""Gnomonic tangent images: icosahedron / Fibonacci tangent points, coverage, overlap, round trips."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import spherekit as sk
from spherekit import strategies as sks
from spherekit.projections.tangent import (
    TangentImages,
    coverage_fov_deg,
    fibonacci_centers,
    icosahedron_centers,
    tangent_rotation,
)


def test_icosahedron_centers():
    c = icosahedron_centers()
    assert c.shape == (20, 3)
    np.testing.assert_allclose(np.linalg.norm(c, axis=-1), 1, atol=1e-15)
    np.testing.assert_allclose(c.sum(axis=0), 0, atol=1e-12)          # symmetric
    G = c @ c.T - np.eye(20) * 2
    nearest = np.degrees(np.arccos(G.max(axis=1)))
    np.testing.assert_allclose(nearest, nearest[0], atol=1e-9)          # all faces alike: regular
    assert nearest[0] == pytest.approx(41.81, abs=0.01)                 # angle between adjacent face centres
    lat = np.degrees(np.arcsin(c[:, 2]))
    np.testing.assert_allclose(np.sort(np.abs(lat)), np.repeat([10.81, 52.62], 10), atol=0.01)
    c1 = icosahedron_centers(1)
    assert c1.shape == (80, 3) and len(np.unique(c1.round(9), axis=0)) == 80


@given(sks.unit_vectors())
def test_tangent_rotation_east_north(c):
    R = tangent_rotation(c)
    sk.check_rotation(R)
    np.testing.assert_allclose(R[:, 0], c, atol=1e-12)
    assert abs(R[2, 1]) < 1e-12                    # east is horizontal
    assert R[2, 2] >= -1e-12                       # north points up (or is horizontal at the poles)
    if math.hypot(c[0], c[1]) > 1e-6:
        lon = math.atan2(c[1], c[0])
        np.testing.assert_allclose(R[:, 1], [-math.sin(lon), math.cos(lon), 0], atol=1e-9)


@pytest.mark.parametrize("tiles", [TangentImages(8), TangentImages(6, level=1), TangentImages(6, "fibonacci", n=30)])
def test_default_fov_covers_the_sphere(tiles):
    rays = sk.erp_rays(48, 96).reshape(-1, 3)
    rays = np.concatenate([rays, fibonacci_centers(5000)])
    x, y, valid = tiles.ray_to_pixel(rays)
    assert bool(valid.all())
    np.testing.assert_allclose(tiles.pixel_to_ray(x, y), rays, atol=1e-10)


def test_fov_controls_overlap():
    small = TangentImages(8, fov_deg=60.0)
    _, _, valid = small.ray_to_pixel(fibonacci_centers(4000))
    assert not bool(valid.all())                               # gaps below the coverage field of view

    def overlap(t):   # fraction of rays seen by 2+ tiles
        r = fibonacci_centers(4000)
        seen = np.zeros(len(r), int)
        for cam in t.cameras():
            seen += cam.ray_to_pixel(r)[2]
        return float(np.mean(seen >= 2))

    fov0 = coverage_fov_deg(icosahedron_centers())
    assert 74.8 < fov0 < 80
    a, b = overlap(TangentImages(8, fov_deg=fov0)), overlap(TangentImages(8, fov_deg=fov0 + 20))
    assert 0.0 < a < b


@given(st.integers(0, 19), st.floats(-0.5, 7.5), st.floats(-0.5, 7.5))
def test_pixel_ray_pixel_ray(t, u, v):
    tiles = TangentImages(8)
    x, y = np.array(8.0 * t + u), np.array(v)
    d = tiles.pixel_to_ray(x, y)
    np.testing.assert_allclose(d, tiles.cameras()[t].pixel_to_ray(np.array(u), np.array(v)), atol=1e-12)
    px, py, valid = tiles.ray_to_pixel(d)      # possibly another (overlapping) tile, same ray
    assert bool(valid)
    np.testing.assert_allclose(tiles.pixel_to_ray(px, py), d, atol=1e-10)


def test_resample_round_trip_and_tiles():
    poly = sks.SphericalPolynomial(np.array([0.2]), np.array([[0.4, -0.3, 0.6]]),
                                   np.array([[[0.2, 0.1, 0.0], [0.1, -0.2, 0.3], [0.0, 0.3, 0.1]]]))
    tiles = TangentImages(24)
    erp = sk.ERP(64, 128)
    t_img = sk.resample(poly.image(64, 128), erp, tiles)
    exact = poly(tiles.pixel_rays())
    assert np.abs(t_img - exact).max() < 2e-3
    back = sk.resample(exact, tiles, erp)
    assert np.abs(back - poly.image(64, 128)).max() < 3e-3
    stack = tiles.to_tiles(t_img)
    assert stack.shape == (20, 1, 24, 24)
    np.testing.assert_array_equal(tiles.from_tiles(stack), t_img)
    assert bool(tiles.valid_mask().all())


def test_errors():
    with pytest.raises(ValueError, match="level must be an int in"):
        icosahedron_centers(-1)
    with pytest.raises(TypeError, match="needs n"):
        TangentImages(8, "fibonacci")
    with pytest.raises(ValueError, match="centers must be 'icosahedron'"):
        TangentImages(8, "cube")
    with pytest.raises(ValueError, match=r"centers must be a finite \(N, 3\) array"):
        TangentImages(8, np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"fov_deg must be a number of degrees in \(0, 180\)"):
        TangentImages(8, fov_deg=200)
    with pytest.raises(ValueError, match="90° or more from every centre"):
        coverage_fov_deg(np.array([[1.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="center must be a finite non-zero vector"):
        tangent_rotation([0.0, 0.0, 0.0])


@pytest.mark.parametrize("tiles", [TangentImages(8), TangentImages(5, "fibonacci", n=40, fov_deg=60.0)])
@given(d=sks.unit_vectors())
def test_ray_pixel_ray_round_trip_and_valid_mask(tiles, d):
    x, y, valid = tiles.ray_to_pixel(d)
    order = np.argsort(-(tiles.centers @ d))[:4]
    seen = [bool(tiles.cameras()[t].ray_to_pixel(d)[2]) for t in order]
    assert bool(valid) == any(seen)          # valid ⇔ one of the nearest tiles images the ray
    if valid:
        np.testing.assert_allclose(tiles.pixel_to_ray(x, y), d, atol=1e-10)
        t = order[seen.index(True)]           # the nearest tile that images it
        assert int((x + 0.5) // tiles.S) == t or abs((float(x) + 0.5) % tiles.S) < 1e-6   # its cell (or its edge)


def test_small_fov_tiles_use_the_next_nearest_tile():
    """Below the coverage field of view, a tile pixel whose nearest centre is another tile that does not
    see it is still imaged (by its own tile): resampling fills every tile pixel."""
    tiles = TangentImages(8, "fibonacci", n=40, fov_deg=45.0)
    rays = tiles.pixel_rays()
    _, _, valid = tiles.ray_to_pixel(rays)
    assert bool(valid.all())
    nearest = np.argmax(rays @ tiles.centers.T, axis=-1)
    own = np.arange(tiles.size[1])[None, :] // 8
    assert np.any(nearest != own)            # the situation the fallback handles does occur
    out = sk.resample(np.ones((1, 32, 64)), sk.ERP(32, 64), tiles)
    assert bool(np.all(out == 1.0))
