"""Cube padding (MPF-net): the cross is the cubemap, the padding is the cube unfolded, flows leave faces."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spherekit import strategies as sks
from spherekit.coords import pixel_grid
from spherekit.projections import ERP, Cubemap, resample, resample_flow
from spherekit.projections.cubemap import FACE_ROTATIONS
from spherekit.projections.cubepad import CROSS_CELLS, CubePadding, unfold

EPS = np.finfo(np.float64).eps


def _angle(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def test_the_cross_shows_the_cubemap_faces_pixel_for_pixel():
    S = 6
    pad, cube = CubePadding(S).pixel_rays(), Cubemap(S).pixel_rays()  # cube: horizon F R B L U D
    for (i, j), k in CROSS_CELLS.items():
        np.testing.assert_allclose(pad[i * S:(i + 1) * S, j * S:(j + 1) * S], cube[:, k * S:(k + 1) * S],
                                   atol=8 * EPS)


def test_the_cross_is_the_front_face_unfolded():
    """F's frame unfolded right, left, up, down gives the frames Cubemap's rotations define."""
    front = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])
    frames = np.einsum("kij,aj->kai", FACE_ROTATIONS, front)
    assert np.array_equal(unfold(frames[0], "right"), frames[1])
    assert np.array_equal(unfold(frames[0], "left"), frames[3])
    assert np.array_equal(unfold(frames[3], "left"), frames[2])
    assert np.array_equal(unfold(frames[0], "up"), frames[4])
    assert np.array_equal(unfold(frames[0], "down"), frames[5])
    for edge, back in (("right", "left"), ("left", "right"), ("up", "down"), ("down", "up")):
        assert np.array_equal(unfold(unfold(frames[0], edge), back), frames[0])


@pytest.mark.parametrize("S", [4, 7])
def test_the_canvas_is_continuous_across_every_cell_edge_of_the_cross(S):
    """Neighbouring pixels across the edges of every cross cell look along rays one pixel apart."""
    rays = CubePadding(S).pixel_rays()
    px = np.pi / 2 / S  # a face pixel at the face centre; smaller towards its edges
    for (i, j) in CROSS_CELLS:
        r0, c0 = i * S, j * S
        pairs = [(rays[r0:r0 + S, c0 + S - 1], rays[r0:r0 + S, (c0 + S) % (4 * S)]),   # right edge (wraps)
                 (rays[r0:r0 + S, c0], rays[r0:r0 + S, c0 - 1]),                     # left edge
                 (rays[r0, c0:c0 + S], rays[r0 - 1, c0:c0 + S])]                     # top edge
        if i < 3:
            pairs.append((rays[r0 + S - 1, c0:c0 + S], rays[r0 + S, c0:c0 + S]))    # bottom edge
        for a, b in pairs:
            assert _angle(a, b).max() < 1.01 * px


def test_padding_cells_are_rotated_copies_of_faces():
    S = 5
    rays = CubePadding(S).pixel_rays()
    cube = Cubemap(S).pixel_rays()
    face = {k: cube[:, k * S:(k + 1) * S] for k in range(6)}
    cell = {(i, j): rays[i * S:(i + 1) * S, j * S:(j + 1) * S] for i in range(4) for j in range(4)}
    # above U: the back face upside down; above B: U turned by 180 degrees; left of B'': L turned by 180
    np.testing.assert_allclose(cell[(0, 2)], np.rot90(face[2], 2), atol=8 * EPS)
    np.testing.assert_allclose(cell[(1, 0)], np.rot90(face[4], 2), atol=8 * EPS)
    np.testing.assert_allclose(cell[(0, 1)], np.rot90(face[3], 2), atol=8 * EPS)
    np.testing.assert_allclose(cell[(3, 0)], np.rot90(face[5], 2), atol=8 * EPS)
    # the split cell left of U: its upper-right triangle continues U (it is L), its lower-left continues L (it is U)
    iu = np.triu_indices(S, 1)
    il = np.tril_indices(S, -1)
    np.testing.assert_allclose(cell[(1, 1)][iu], np.rot90(face[3], -1)[iu], atol=8 * EPS)
    np.testing.assert_allclose(cell[(1, 1)][il], np.rot90(face[4], 1)[il], atol=8 * EPS)


@settings(max_examples=60, deadline=None)
@given(d=sks.unit_vectors(), S=st.integers(2, 40))
def test_ray_pixel_round_trip(d, S):
    p = CubePadding(S)
    x, y, ok = p.ray_to_pixel(d)
    assert bool(ok)
    assert -0.5 <= float(x) <= 4 * S - 0.5 and 0 <= float(y) <= 4 * S - 1  # never the last half row: D -> B
    back = p.pixel_to_ray(x, y)
    assert _angle(back, d) < 64 * EPS


def test_the_image_on_the_canvas_matches_the_cubemap_and_torch_keeps_autograd():
    torch = pytest.importorskip("torch")
    S, H, W = 8, 16, 32
    img = np.random.default_rng(0).random((3, H, W))
    pad = resample(img, ERP(H, W), CubePadding(S))
    cube = resample(img, ERP(H, W), Cubemap(S))
    for (i, j), k in CROSS_CELLS.items():
        np.testing.assert_allclose(pad[:, i * S:(i + 1) * S, j * S:(j + 1) * S], cube[:, :, k * S:(k + 1) * S],
                                   atol=1e-12)
    t = torch.tensor(img, requires_grad=True)
    resample(t, ERP(H, W), CubePadding(S)).sum().backward()
    assert t.grad is not None and float(t.grad.abs().sum()) > 0


@settings(max_examples=10, deadline=None)
@given(R=sks.small_rotations(8.0))
def test_a_rotation_flow_on_the_canvas_comes_back_as_the_erp_rotation_flow(R):
    """The canvas flow of a camera rotation (endpoints where the canvas shows them, across faces), brought to
    ERP, is the ERP flow of the rotation."""
    S, H, W = 12, 24, 48
    p = CubePadding(S)
    x, y = pixel_grid(*p.size)
    e = p.pixel_to_ray(x, y) @ R.T
    ex, ey = _nearest_position(p, x, y, e)
    got, valid = resample_flow(np.stack([ex - x, ey - y]), p, ERP(H, W))
    xe, ye = pixel_grid(H, W)
    qx, qy, _ = ERP(H, W).ray_to_pixel(ERP(H, W).pixel_to_ray(xe, ye) @ R.T)
    want = np.stack([(qx - xe + W / 2) % W - W / 2, qy - ye])
    assert valid.all()
    # bilinear interpolation of the canvas ray fields: h^2/8 |D''| with the canvas pixel h = pi/(2S) rad and the
    # displacement D = (R - I) d varying like the gnomonic rays (|D''| <= 16 theta; 7.5 theta seen), in ERP
    # columns of W/(2 pi) per radian at up to 45 degrees latitude (1/cos)
    theta = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    tol = 2 * theta * (np.pi / (2 * S)) ** 2 * W / (2 * np.pi) / np.cos(np.pi / 4) + 1e-9
    band = np.abs(ye - (H - 1) / 2) < H / 4
    assert np.abs(got - want)[:, band].max() <= tol


def _nearest_position(p, x, y, e):
    """Where the canvas shows ray `e`, nearest `(x, y)`: every cell's plane tried, kept where the canvas agrees."""
    from spherekit.projections.cubepad import _FRAMES

    S = p.S
    best = np.full(x.shape, np.inf)
    bx, by = np.zeros_like(x), np.zeros_like(y)
    for cell in range(16):
        i, j = divmod(cell, 4)
        for c, r, d in _FRAMES[cell]:
            cz = e @ c
            with np.errstate(divide="ignore", invalid="ignore"):
                u, v = (e @ r) / cz, (e @ d) / cz
            qx, qy = j * S + (u + 1) * S / 2 - 0.5, i * S + (v + 1) * S / 2 - 0.5
            ok = (cz > 0) & (np.abs(u) <= 1) & (np.abs(v) <= 1)
            qx, qy = np.where(ok, qx, 0.0), np.where(ok, qy, 0.0)
            ok &= _angle(p.pixel_to_ray(qx, qy), e) < 1e-9
            dist = np.where(ok, np.hypot(qx - x, qy - y), np.inf)
            take = dist < best
            best, bx, by = np.where(take, dist, best), np.where(take, qx, bx), np.where(take, qy, by)
    assert np.isfinite(best).all()
    return bx, by


def test_bad_input():
    with pytest.raises(ValueError, match="face_size"):
        CubePadding(1)
    with pytest.raises(TypeError, match="face_size"):
        CubePadding(4.5)
    with pytest.raises(TypeError, match="erp_flow_to_tiles"):
        resample_flow(np.zeros((2, 4, 24)), Cubemap(4), ERP(8, 16))
    with pytest.raises(ValueError, match="flow"):
        resample_flow(np.zeros((2, 15, 16)), CubePadding(4), ERP(8, 16))
    with pytest.raises(ValueError, match="edge"):
        unfold(np.eye(3), "diagonal")
