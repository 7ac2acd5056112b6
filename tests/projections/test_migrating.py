"""docs/migrating.md, checked against the installed peers: its recipes reproduce pyequilib and py360convert.

The claims tested here are the ones the page makes: which rotation matches pyequilib's `rots`
for `z_down` False and True (for `equi2equi` and `equi2pers`), its half-pixel shift, the scalar
field of view of py360convert's `e2p`, the cubemap layouts, and that every python block runs.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import spherekit as sk
from spherekit import strategies as sks

equilib = pytest.importorskip("equilib")
p3 = pytest.importorskip("py360convert")

DOC = Path(__file__).resolve().parents[2] / "docs" / "migrating.md"
POLY = sks.SphericalPolynomial(
    np.array([0.5, 0.4, 0.6]),
    np.array([[0.2, -0.1, 0.3], [0.1, 0.2, -0.2], [-0.1, 0.2, 0.1]]),
    np.array([[[0.1, 0.1, 0.0], [0.1, -0.1, 0.2], [0.0, 0.2, 0.1]]] * 3),
)
H, W = 64, 128
IMG = np.asarray(POLY.image(H, W), dtype=np.float64)        # (3, H, W), smooth, seamless
ROTS = [{"roll": 0.1, "pitch": 0.2, "yaw": 0.3}, {"roll": -0.4, "pitch": 0.3, "yaw": 0.7},
        {"roll": 0.9, "pitch": -0.6, "yaw": -2.0}]


def recipe(rots: dict, z_down: bool) -> np.ndarray:
    """The rotation docs/migrating.md gives for a pyequilib `rots` dict."""
    y, p, r = rots["yaw"], rots["pitch"], rots["roll"]
    return sk.view_rotation(y, p, r, degrees=False) if z_down else sk.view_rotation(-y, -p, r, degrees=False)


def pyequilib_grid(ray_of, R: np.ndarray, h: int, w: int) -> np.ndarray:
    """pyequilib's sampling reproduced: rays of positions (m - 1/2, n - 1/2), read one pixel on, poles clamped."""
    m, n = np.meshgrid(np.arange(w) - 0.5, np.arange(h) - 0.5)
    x, y = sk.ray_to_pixel(ray_of(m, n) @ R.T, H, W)
    return sk.sample_erp(IMG, x + 1, np.clip(y + 1, 0, H - 1))


@pytest.mark.parametrize("z_down", [False, True])
@pytest.mark.parametrize("rots", ROTS)
def test_equi2equi_rotation_recipe(rots, z_down):
    theirs = equilib.equi2equi(IMG, rots=rots, z_down=z_down, mode="bilinear")
    R = recipe(rots, z_down)
    exact = pyequilib_grid(lambda m, n: sk.pixel_to_ray(m, n, H, W), R, H, W)
    np.testing.assert_allclose(exact, theirs, atol=1e-10)
    ours = sk.rotate_erp(IMG, R)
    # the only difference left is pyequilib's half-pixel shift: small on a smooth image
    assert np.abs(ours - theirs).mean() < 0.02
    wrong = np.asarray(sk.euler_to_matrix([rots["yaw"], rots["pitch"], rots["roll"]], "zyx", frame="intrinsic"))
    assert np.abs(sk.rotate_erp(IMG, wrong) - theirs).mean() > 5 * np.abs(ours - theirs).mean()


@pytest.mark.parametrize("z_down", [False, True])
@pytest.mark.parametrize("rots", ROTS[:2])
def test_equi2pers_uses_the_same_rotation(rots, z_down):
    h, w, fov = 24, 32, 80.0
    theirs = equilib.equi2pers(IMG, rots=rots, height=h, width=w, fov_x=fov, z_down=z_down, mode="bilinear")
    R = recipe(rots, z_down)
    cam = sk.Perspective((h, w), fov, R=R)
    np.testing.assert_allclose(pyequilib_grid(cam.pixel_to_ray, np.eye(3), h, w), theirs, atol=1e-10)
    ours = sk.erp_to_perspective(IMG, fov, (h, w), R, antialias=None)
    assert np.abs(ours - theirs).mean() < 0.02


def test_pyequilib_identity_is_a_half_pixel_shift():
    theirs = equilib.equi2equi(IMG, rots={"roll": 0.0, "pitch": 0.0, "yaw": 0.0})
    x, y = sk.pixel_grid(H, W)
    shifted = sk.sample_erp(IMG, x + 0.5, np.clip(y + 0.5, 0, H - 1))   # +0.5 px right and down, poles clamped
    np.testing.assert_allclose(theirs, shifted, atol=1e-10)
    assert np.abs(theirs - IMG).max() > 1e-3
    np.testing.assert_allclose(sk.rotate_erp(IMG, np.eye(3)), IMG, atol=1e-12)
    u8 = (IMG * 255).round().astype(np.uint8)
    np.testing.assert_array_equal(sk.rotate_erp(u8, np.eye(3)), u8)


def test_pyequilib_numpy_wraps_the_seam_and_torch_does_not():
    torch = pytest.importorskip("torch")
    img = np.full((3, 8, 16), 0.5)
    img[:, :, -1], img[:, :, 0] = 0.0, 1.0
    zero = {"roll": 0.0, "pitch": 0.0, "yaw": 0.0}
    assert equilib.equi2equi(img, rots=zero)[0, 3, -1] == pytest.approx(0.5)   # between columns W-1 and 0
    assert equilib.equi2equi(torch.from_numpy(img), rots=zero)[0, 3, -1].item() == pytest.approx(0.0)


def _hwc(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.moveaxis(a, -3, -1)).astype(np.float32)


def test_e2p_scalar_fov_is_both_axes():
    u, v, rot = 30.0, 10.0, 5.0
    theirs = np.moveaxis(p3.e2p(_hwc(IMG), 90, u, v, (48, 64), in_rot_deg=rot), -1, 0)
    R = sk.view_rotation(u, v, rot)
    both = sk.erp_to_perspective(IMG, (90, 90), (48, 64), R)
    horizontal = sk.erp_to_perspective(IMG, 90, (48, 64), R)
    d_both, d_h = np.abs(both - theirs).mean(), np.abs(horizontal - theirs).mean()
    assert d_both < 0.01          # left: the pixel rule (py360convert's edge pixels sit on the fov edges)
    assert d_h > 5 * d_both       # a scalar fov means something else in each library
    square = np.moveaxis(p3.e2p(_hwc(IMG), 90, u, v, (48, 48), in_rot_deg=rot), -1, 0)
    assert np.abs(sk.erp_to_perspective(IMG, 90, 48, R) - square).mean() < 0.01   # square views agree


@pytest.mark.parametrize("layout", ["horizon", "dice", "list", "dict"])
def test_e2c_and_c2e_recipes(layout):
    S = 32
    theirs = p3.e2c(_hwc(IMG), S, cube_format=layout)
    ours = sk.erp_to_cubemap(IMG, S, layout=layout)
    t_arr = {"list": lambda c: np.stack(c), "dict": lambda c: np.stack([c[k] for k in "FRBLUD"])}.get(
        layout, lambda c: c)
    o_arr = {"list": lambda c: np.stack(c), "dict": lambda c: np.stack([c[k] for k in "FRBLUD"])}.get(
        layout, lambda c: c)
    t, o = np.moveaxis(t_arr(theirs), -1, -3), o_arr(ours)
    assert t.shape == o.shape
    assert np.abs(t - o).mean() < 0.01          # same faces, orientation and layout (pixel rules differ)
    back_theirs = np.moveaxis(p3.c2e(theirs if layout in ("list", "dict") else _hwc(o), H, W,
                                     cube_format=layout), -1, 0)
    back = sk.cubemap_to_erp(ours, H, W, layout=layout)
    assert back.shape == back_theirs.shape == IMG.shape
    assert np.abs(back - IMG).mean() < 0.25 * np.abs(back_theirs - IMG).mean()   # spherekit's round trip is closer


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_every_python_block_runs():
    blocks = _python_blocks(DOC.read_text())
    assert len(blocks) >= 3
    ns: dict = {}
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), ns)
    # and they compute what the page says
    np.testing.assert_allclose(ns["exact"], ns["theirs"], atol=1e-10)
    np.testing.assert_allclose(ns["exact_view"], ns["view_theirs"], atol=1e-10)
    wrong = sk.euler_to_matrix([0.3, 0.2, 0.1], "zyx", frame="intrinsic")
    assert np.abs(ns["ours"] - ns["theirs"]).mean() < 0.8 * np.abs(sk.rotate_erp(ns["img"], wrong) - ns["theirs"]).mean()
    assert np.abs(np.moveaxis(ns["wide"], -1, 0) - ns["same"]).mean() < 0.1
    assert ns["faces"].shape == np.moveaxis(ns["ours_faces"], 0, -1).shape
