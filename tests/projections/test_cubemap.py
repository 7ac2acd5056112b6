"""Cubemaps: face order/orientation, layouts, ray ⇄ pixel, seamless sampling across face edges."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import spherekit as sk
from spherekit import strategies as sks
from spherekit._tiles import PAD
from spherekit.projections.cubemap import (
    CUBE_FACES,
    CUBE_LAYOUTS,
    FACE_ROTATIONS,
    Cubemap,
    faces_from_layout,
    faces_to_layout,
)
from spherekit.projections.perspective import Perspective
from spherekit.sampling import GridSampler, SamplingGrid

from ..conftest import devices

POLY = sks.SphericalPolynomial(
    np.array([0.3, -0.1]),
    np.array([[0.5, -0.2, 0.7], [0.1, 0.4, -0.3]]),
    np.array([[[0.3, 0.2, 0.0], [0.2, -0.1, 0.4], [0.0, 0.4, 0.2]],
              [[-0.2, 0.1, 0.3], [0.1, 0.3, 0.0], [0.3, 0.0, 0.1]]]),
)


def test_face_order_and_orientation():
    """The documented table: viewing direction, image right, image up of every face."""
    table = {"F": ([1, 0, 0], [0, 1, 0], [0, 0, 1]), "R": ([0, 1, 0], [-1, 0, 0], [0, 0, 1]),
             "B": ([-1, 0, 0], [0, -1, 0], [0, 0, 1]), "L": ([0, -1, 0], [1, 0, 0], [0, 0, 1]),
             "U": ([0, 0, 1], [0, 1, 0], [-1, 0, 0]), "D": ([0, 0, -1], [0, 1, 0], [1, 0, 0])}
    assert CUBE_FACES == ("F", "R", "B", "L", "U", "D")
    cube = Cubemap(5)
    for k, key in enumerate(CUBE_FACES):
        fwd, right, up = map(np.array, table[key])
        np.testing.assert_array_equal(FACE_ROTATIONS[k], np.stack([fwd, right, up], axis=1))
        cx = 5 * k + 2.0
        c = cube.pixel_to_ray(np.array(cx), np.array(2.0))
        np.testing.assert_allclose(c, fwd, atol=1e-15)
        r = cube.pixel_to_ray(np.array(cx + 1), np.array(2.0)) - c
        u = cube.pixel_to_ray(np.array(cx), np.array(1.0)) - c
        assert r @ right > 0 and abs(r @ up) < 1e-15 and u @ up > 0 and abs(u @ right) < 1e-15


def test_faces_are_90_degree_perspective_views():
    cube = Cubemap(6)
    tiles = cube.to_tiles(np.moveaxis(cube.pixel_rays(), -1, 0))  # (6, 3, 6, 6)
    for k, R in enumerate(FACE_ROTATIONS):
        np.testing.assert_allclose(np.moveaxis(tiles[k], 0, -1), Perspective(6, 90, R=R).pixel_rays(), atol=1e-15)
    assert [c.fov_deg for c in cube.cameras()] == [pytest.approx((90.0, 90.0))] * 6


@pytest.mark.parametrize("layout", ["horizon", "dice"])
@given(d=sks.unit_vectors(), S=st.integers(1, 12))
def test_ray_pixel_ray_round_trip(layout, d, S):
    cube = Cubemap(S, layout)
    x, y, valid = cube.ray_to_pixel(d)
    assert bool(valid)                       # every ray is on a face
    np.testing.assert_allclose(cube.pixel_to_ray(x, y), d, atol=1e-12)
    # the face is the one with the largest component along its viewing direction
    t = int(np.argmax(FACE_ROTATIONS[:, :, 0] @ d))
    H, W = cube.size
    assert -0.5 <= x <= W - 0.5 and -0.5 <= y <= H - 0.5
    tt, _, _, inside = cube._cells_of(np.array(x), np.array(y))
    assert bool(inside) and (int(tt) == t or abs(np.sort(np.abs(d))[-1] - np.sort(np.abs(d))[-2]) < 1e-9)


@pytest.mark.parametrize("layout", ["horizon", "dice"])
def test_pixel_ray_pixel_and_valid_mask(layout):
    cube = Cubemap(7, layout)
    x, y = sk.pixel_grid(*cube.size)
    rays = cube.pixel_rays()
    norm = np.linalg.norm(rays, axis=-1)
    mask = cube.valid_mask()
    np.testing.assert_array_equal(mask, norm > 0.5)       # blank dice cells have zero rays
    assert int(mask.sum()) == 6 * 49
    px, py, valid = cube.ray_to_pixel(rays)
    np.testing.assert_array_equal(valid, mask)            # ray_to_pixel validity = valid_mask
    np.testing.assert_allclose(px[mask], x[mask], atol=1e-10)
    np.testing.assert_allclose(py[mask], y[mask], atol=1e-10)


def test_layouts_round_trip_and_py360_arrangement():
    rng = np.random.default_rng(0)
    faces = rng.random((2, 6, 3, 4, 4))
    for layout in CUBE_LAYOUTS:
        np.testing.assert_array_equal(faces_from_layout(faces_to_layout(faces, layout), layout), faces)
    strip = faces_to_layout(faces, "horizon")
    assert strip.shape == (2, 3, 4, 24)
    np.testing.assert_array_equal(strip[..., 8:12], faces[:, 2])   # B third from the left
    dice = faces_to_layout(faces, "dice")
    assert dice.shape == (2, 3, 12, 16)
    cells = {"U": (0, 1), "L": (1, 0), "F": (1, 1), "R": (1, 2), "B": (1, 3), "D": (2, 1)}
    for k, key in enumerate(CUBE_FACES):
        r, c = cells[key]
        np.testing.assert_array_equal(dice[..., 4 * r:4 * r + 4, 4 * c:4 * c + 4], faces[:, k])
    assert np.count_nonzero(dice[..., 0:4, 0:4]) == 0
    d = faces_to_layout(faces, "dict")
    assert list(d) == list(CUBE_FACES) and d["U"].shape == (2, 3, 4, 4)


def test_dice_edges_touch_their_neighbours():
    """In the cross, the rays on both sides of a shared edge are adjacent: U/F, F/D, L/F, F/R, R/B."""
    S = 8
    cube = Cubemap(S, "dice")
    step = np.radians(90.0 / S) * 1.05
    pairs = [((S + 3.0, S - 0.5 - 1e-9), (S + 3.0, S - 0.5 + 1e-9)),         # U | F
             ((S + 3.0, 2 * S - 0.5 - 1e-9), (S + 3.0, 2 * S - 0.5 + 1e-9)),  # F | D
             ((S - 0.5 - 1e-9, S + 3.0), (S - 0.5 + 1e-9, S + 3.0)),          # L | F
             ((2 * S - 0.5 - 1e-9, S + 3.0), (2 * S - 0.5 + 1e-9, S + 3.0)),  # F | R
             ((3 * S - 0.5 - 1e-9, S + 3.0), (3 * S - 0.5 + 1e-9, S + 3.0))]  # R | B
    for a, b in pairs:
        ra = cube.pixel_to_ray(np.array(a[0]), np.array(a[1]))
        rb = cube.pixel_to_ray(np.array(b[0]), np.array(b[1]))
        assert np.arccos(np.clip(ra @ rb, -1, 1)) < 1e-6 < step


def _edge_distance(cube, rays):
    t, lx, ly, _ = cube._locate(rays)
    S = cube.S
    return np.minimum(np.minimum(lx + 0.5, S - 0.5 - lx), np.minimum(ly + 0.5, S - 0.5 - ly))


@pytest.mark.parametrize("layout", ["horizon", "dice"])
def test_no_seams_along_face_edges(layout):
    """Sampling a cubemap near an edge reads the adjacent face: the error there is no larger than inside."""
    S = 16
    cube = Cubemap(S, layout)
    faces_img = POLY(cube.pixel_rays())                        # exact values at the face pixel centres
    erp = sk.ERP(96, 192)
    out = sk.resample(faces_img, cube, erp)
    err = np.abs(out - POLY.image(96, 192)).max(axis=0)
    edge = _edge_distance(cube, erp.pixel_rays()) < 1.0
    assert edge.sum() > 1000
    e_edge, e_inner = err[edge].max(), err[~edge].max()
    assert e_edge <= 1.2 * e_inner and e_inner < 1e-2, (e_edge, e_inner)
    # the same positions sampled as one flat image (neighbours not from the adjacent face) show the seam
    x, y, _ = cube.ray_to_pixel(erp.pixel_rays())
    flat = SamplingGrid(x, y, cube.size, boundary="planar")(faces_img)
    assert np.abs(flat - POLY.image(96, 192)).max(axis=0)[edge].max() > 20 * e_edge


@given(sks.unit_vectors())
def test_sampling_is_continuous_across_an_edge(d):
    """Two rays a hair apart on either side of a face edge sample nearly the same value."""
    S = 12
    cube = Cubemap(S)
    img = POLY(cube.pixel_rays())
    # push d onto the nearest cube edge between its two largest components
    a = np.abs(d)
    i, j = np.argsort(a)[-1], np.argsort(a)[-2]
    e = d.copy()
    e[j] = np.sign(d[j]) * a[i] if d[j] != 0 else a[i]
    rays = []
    for s in (1 + 1e-7, 1 - 1e-7):
        r = e.copy()
        r[j] *= s
        rays.append(r / np.linalg.norm(r))
    rays = np.array(rays)
    x, y, valid = cube.ray_to_pixel(rays)
    assert bool(valid.all())
    v = cube.sampling_grid(x[None], y[None])(img)[:, 0]
    assert np.abs(v[:, 0] - v[:, 1]).max() < 1e-2   # O(h²) (interpolation error); a seam would be O(h) ≈ 0.1


@pytest.mark.parametrize("mode", ["nearest", "bilinear", "bicubic"])
def test_tiled_grid_kernels_agree_and_integers_round(mode):
    cube = Cubemap(6, "dice")
    rng = np.random.default_rng(1)
    img = rng.random((2, 3, 18, 24)).astype(np.float32)
    R = sk.random_rotation(seed=5)
    grid, valid = sk.projection_grid(cube, sk.ERP(12, 24), R)
    ref = grid(img, mode, kernel="numpy")
    # kernels that blend in another order: up to 16 taps (16 products, 15 sums, ~20 roundings in the weights),
    # sum |w| <= 1.5625 (Keys' cubic, 1.25 per axis) on values in [0, 1); and positions folded onto the 24 px wide
    # dice in another way (two roundings at 24 px, times at most 1.5625 per px)
    atol = (51 + 2 * 24) * 2.0**-24 * 1.5625
    np.testing.assert_allclose(grid(img, mode), ref, atol=atol, rtol=0)
    torch = pytest.importorskip("torch")
    np.testing.assert_allclose(grid(torch.from_numpy(img), mode, kernel="torch").numpy(), ref, atol=atol, rtol=0)
    u8 = (img * 255).round().astype(np.uint8)
    out8 = grid(u8, mode)
    assert out8.dtype == np.uint8
    ref8 = np.clip(grid(u8.astype(np.float32), mode), 0, 255)      # bicubic overshoot saturates
    err = np.abs(out8.astype(float) - ref8)
    # integer atlases keep the image's dtype: their padding (from the neighbouring face) is rounded too
    assert err.max() <= 1.0 + 1e-3
    X, Y = grid.atlas_grid.x, grid.atlas_grid.y
    lx, ly = X - PAD, (Y - PAD) % (6 + 2 * PAD)
    reach = 1 if mode == "bicubic" else 0        # neighbours that stay inside the face read no padding
    inner = (lx >= reach) & (lx <= 6 - 2 - reach) & (ly >= reach) & (ly <= 6 - 2 - reach)
    assert inner.sum() > 20
    assert err[..., inner].max() <= 0.5 + 1e-3


@pytest.mark.parametrize("device", devices())
def test_torch_device_and_autograd(device):
    torch = pytest.importorskip("torch")
    cube = Cubemap(5)
    img = torch.rand(2, 3, 5, 30, dtype=torch.float64, device=device, requires_grad=True)
    R = torch.tensor(sk.random_rotation(seed=2), device=device, requires_grad=True)
    out = sk.resample(img, cube, sk.ERP(10, 20), R)
    assert out.device.type == device and out.shape == (2, 3, 10, 20)
    out.square().sum().backward()
    assert img.grad is not None and R.grad is not None and bool(torch.isfinite(R.grad).all())
    np.testing.assert_allclose(out.detach().cpu().numpy(),
                               sk.resample(img.detach().cpu().numpy(), cube, sk.ERP(10, 20), R.detach().cpu().numpy()),
                               atol=1e-10)


def test_equality_and_errors():
    assert Cubemap(4) == Cubemap(4) and Cubemap(4) != Cubemap(4, "dice") and len({Cubemap(4), Cubemap(4)}) == 1
    with pytest.raises(ValueError, match="layout must be 'horizon' or 'dice'"):
        Cubemap(4, "cross")
    with pytest.raises(TypeError, match="face_size must be an int"):
        Cubemap(4.0)
    with pytest.raises(ValueError, match=r"faces must have shape \(\.\.\., 6, C, S, S\)"):
        faces_to_layout(np.zeros((5, 3, 4, 4)), "dice")
    with pytest.raises(ValueError, match="layout must be one of"):
        faces_to_layout(np.zeros((6, 3, 4, 4)), "cross")
    with pytest.raises(ValueError, match="for layout 'dice'"):
        faces_from_layout(np.zeros((3, 8, 12)), "dice")
    with pytest.raises(ValueError, match="dict with keys"):
        faces_from_layout({"F": np.zeros((1, 2, 2))}, "dict")
    with pytest.raises(ValueError, match="list of 6 faces"):
        faces_from_layout([np.zeros((1, 2, 2))] * 5, "list")
    with pytest.raises(ValueError, match="every face must be square"):
        faces_from_layout([np.zeros((1, 2, 2))] * 5 + [np.zeros((1, 3, 3))], "list")
    with pytest.raises(ValueError, match=r"image must have size \(H, W\) = \(4, 24\)"):
        Cubemap(4).sampling_grid(np.zeros((2, 2)), np.zeros((2, 2)))(np.zeros((1, 4, 20)))


def test_messages_name_the_argument_and_the_callers_layout():
    """Regressions: `erp_to_cubemap(img, 0)` named `tile_size`; `faces_from_layout(..., channel_axis=-1)`
    printed the channels-first shape of what the caller passed channels last."""
    img = np.zeros((3, 8, 16))
    for bad, exc in ((0, ValueError), (-2, ValueError), (2.5, TypeError), ("4", TypeError)):
        with pytest.raises(exc, match=rf"face_size must be .*got .*{bad!r}" if exc is TypeError else
                           rf"face_size must be >= 1, got {bad}"):
            sk.erp_to_cubemap(img, bad)
    with pytest.raises(ValueError, match=r"cube must have shape \(\.\.\., 1·S, 6·S, C\) for layout 'horizon', got "
                                         r"shape \(4, 25, 3\)"):
        faces_from_layout(np.zeros((4, 25, 3)), "horizon", channel_axis=-1)
    with pytest.raises(ValueError, match=r"cube must have shape \(\.\.\., 3·S, 4·S\) for layout 'dice', got "
                                         r"shape \(12, 15\)"):
        faces_from_layout(np.zeros((12, 15)), "dice", channel_axis=None)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., S, S, C\); face 'D' has shape \(4, 5, 3\), face 'F' "
                                         r"\(4, 4, 3\)"):
        faces_from_layout([np.zeros((4, 4, 3))] * 5 + [np.zeros((4, 5, 3))], "list", channel_axis=-1)
    with pytest.raises(ValueError, match=r"cube must have shape \(\.\.\., 6, S, S, C\), got shape \(6, 4, 5, 3\)"):
        faces_from_layout(np.zeros((6, 4, 5, 3)), "stack", channel_axis=-1)


def test_face_lists_mixing_array_types_or_dtypes_are_refused_early():
    """Regression: numpy faces with one torch face gave torch's "can't assign a numpy.ndarray to a
    torch.DoubleTensor" (or, numpy first, a result)."""
    torch = pytest.importorskip("torch")
    faces = [np.zeros((3, 4, 4)) for _ in range(6)]
    for mixed in (faces[:5] + [torch.zeros(3, 4, 4, dtype=torch.float64)],
                  [torch.zeros(3, 4, 4, dtype=torch.float64)] + faces[1:]):
        with pytest.raises(TypeError, match=r"the faces of cube must be all numpy arrays or all torch tensors, "
                                            r"got \[.*'Tensor'.*\]"):
            sk.cubemap_to_erp(mixed, 8, 16, layout="list")
        with pytest.raises(TypeError, match="all numpy arrays or all torch tensors"):
            faces_from_layout(dict(zip(CUBE_FACES, mixed, strict=True)), "dict")
        with pytest.raises(TypeError, match=r"tiles must be all numpy arrays or all torch tensors"):
            Cubemap(4).from_tiles(mixed)
    with pytest.raises(TypeError, match=r"must have one dtype, got \['float64', .*'float32'\]"):
        faces_from_layout(faces[:5] + [np.zeros((3, 4, 4), np.float32)], "list")


def test_batched_rotations_and_grid_interface():
    """One rotation per sample (B, 3, 3), cubemap as source and as destination; the grid is a GridSampler."""
    cube = Cubemap(6, "dice")
    Rs = sk.random_rotation(3, seed=7)
    img = np.random.default_rng(3).random((3, 2, 18, 24))
    grid, valid = sk.projection_grid(cube, sk.ERP(8, 16), Rs)
    assert isinstance(grid, GridSampler) and grid.batch_shape == (3,) and grid.out_size == (8, 16)
    assert valid.shape == (3, 8, 16) and bool(valid.all())
    out = sk.resample(img, cube, sk.ERP(8, 16), Rs)
    for b in range(3):
        np.testing.assert_allclose(out[b], sk.resample(img[b], cube, sk.ERP(8, 16), Rs[b]), atol=1e-12)
    erp = np.random.default_rng(4).random((3, 2, 16, 32))
    to_cube = sk.resample(erp, sk.ERP(16, 32), cube, Rs)
    assert to_cube.shape == (3, 2, 18, 24)
    assert np.count_nonzero(to_cube[..., 0:6, 0:6]) == 0            # blank dice cells stay zero
    np.testing.assert_allclose(to_cube[1], sk.resample(erp[1], sk.ERP(16, 32), cube, Rs[1]), atol=1e-12)


def test_gradcheck_tiled_sampling():
    torch = pytest.importorskip("torch")
    cube = Cubemap(3)
    img = torch.rand(1, 3, 18, dtype=torch.float64, requires_grad=True)
    R = torch.tensor(sk.random_rotation(seed=9))
    assert torch.autograd.gradcheck(lambda a: sk.resample(a, cube, sk.ERP(4, 8), R, mode="bilinear"), (img,))


@pytest.mark.parametrize("layout", ["horizon", "dice"])
@pytest.mark.parametrize("mode", ["nearest", "bilinear", "bicubic"])
def test_cubemap_to_itself_is_identity(layout, mode):
    cube = Cubemap(5, layout)
    img = np.random.default_rng(6).random((2, 3) + cube.size).astype(np.float32)
    img = img * cube.valid_mask()                              # blank dice cells hold 0
    out = sk.resample(img, cube, cube, mode=mode)
    assert out.dtype == np.float32
    # float32 positions: ~10 rounded operations (pixel -> ray -> pixel) at a scale of at most 20 px (the dice's
    # width), times values in [0, 1) that change by at most 1.5625 per px (bicubic), plus ~51 roundings of the blend
    atol = (10 * 20 + 51) * 2.0**-24 * 1.5625
    np.testing.assert_allclose(out, img, atol=atol, rtol=0)
    # a quarter turn about z maps the side faces onto each other: F ← R, R ← B, ... (exact pixel moves)
    turned = sk.resample(img, cube, cube, sk.rotation_z(np.pi / 2), mode=mode)
    faces, turned_faces = cube.to_tiles(img), cube.to_tiles(turned)
    for k in range(4):
        np.testing.assert_allclose(turned_faces[..., k, :, :, :], faces[..., (k + 1) % 4, :, :, :], atol=atol, rtol=0)


# ---------------------------------------------------------------- TiledSamplingGrid honours the GridSampler contract
def _tiled_case():
    cube = Cubemap(4, "dice")
    grid = sk.projection_grid(cube, sk.ERP(8, 16), sk.random_rotation(seed=2))[0]
    img = np.random.default_rng(5).random((2, 3) + cube.size)
    return cube, grid, img


@pytest.mark.parametrize("mode", ["nearest", "bilinear", "bicubic"])
def test_tiled_grid_out_is_written_in_place_with_the_same_result(mode):
    _, grid, img = _tiled_case()
    want = grid(img, mode)
    buf = np.full_like(want, np.nan)
    assert grid(img, mode, out=buf) is buf
    np.testing.assert_array_equal(buf, want)
    last = np.full(want.shape[:-3] + want.shape[-2:] + want.shape[-3:-2], np.nan)
    assert grid(np.moveaxis(img, -3, -1), mode, out=last, channel_axis=-1) is last
    np.testing.assert_allclose(np.moveaxis(last, -1, -3), want, rtol=0, atol=1e-12)


def test_tiled_grid_out_checks_match_sampling_grid():
    cube, grid, img = _tiled_case()
    plain = SamplingGrid(np.zeros((8, 16)), np.zeros((8, 16)), cube.size, boundary="planar")
    shape = grid(img).shape
    bad_shape = np.empty(shape[:-1] + (shape[-1] - 1,))
    bad_dtype = np.empty(shape, np.float32)
    frozen = np.empty(shape)
    frozen.setflags(write=False)
    for g in (grid, plain):
        with pytest.raises(ValueError, match=r"out must have shape \(2, 3, 8, 16\), got \(2, 3, 8, 15\)"):
            g(img, out=bad_shape)
        with pytest.raises(TypeError, match="out must have the image's dtype float64, got float32"):
            g(img, out=bad_dtype)
        with pytest.raises(ValueError, match="out must be writable, got a read-only array"):
            g(img, out=frozen)
        with pytest.raises(TypeError, match="out must be a numpy array or a torch tensor, got list"):
            g(img, out=[[0.0]])


def test_tiled_grid_keeps_its_channel_axis_layouts():
    _, grid, img = _tiled_case()
    want = grid(img)
    np.testing.assert_allclose(grid(np.moveaxis(img, -3, -1), channel_axis=-1), np.moveaxis(want, -3, -1), atol=1e-12)
    np.testing.assert_allclose(grid(img[:, 0], channel_axis=None), want[:, 0], atol=1e-12)
    assert isinstance(grid, GridSampler) and not isinstance(grid, SamplingGrid)
    assert grid.src_size == (12, 16) and grid.boundary == "tiles"
