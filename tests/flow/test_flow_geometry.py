"""The flow networks' geometries: names and views, ERP convolutions, the spherical geometry on the public library."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")
F = torch.nn.functional

import spherekit as sk
from spherekit.flow import (
    GEOMETRIES,
    VIEWS,
    Geometry,
    OfficialPriorGeometry,
    OfficialRAFTGeometry,
    SphericalGeometry,
    resolve_geometry,
    resolve_view,
)
from spherekit.flow.blocks import layers
from spherekit.flow.blocks.layers import ERPConv2d
from spherekit.flow.geometry.official import official_rotation
from spherekit.flow.models.base import coords_grid

FLOW = Path(__file__).resolve().parents[2] / "spherekit" / "flow"


def _rotation_flow(Q: np.ndarray, H: int, W: int) -> torch.Tensor:
    return torch.from_numpy(sk.rotation_flow(Q, H, W))[None]


def _err_px(got: torch.Tensor, want: torch.Tensor) -> torch.Tensor:
    e = got.double() - want.double()
    W = e.shape[-1]
    e[:, 0] = torch.remainder(e[:, 0] + W / 2, W) - W / 2
    return e.abs()


# ---------------------------------------------------------------------------------------------- names and views
def test_geometry_equality_and_hash_follow_one_rule() -> None:
    """Regression: a geometry compared equal to its name while hashing (type, name), so `g == "official"` held
    but `"official" in {g}` did not. Equal means the same type (and name); strings are never equal."""
    a, b, c = OfficialRAFTGeometry(), OfficialRAFTGeometry(), OfficialPriorGeometry()
    assert a == b and hash(a) == hash(b) and len({a, b, SphericalGeometry()}) == 2
    assert a != c and a.name == c.name == "official"
    for name in GEOMETRIES:
        g = resolve_geometry(name)
        assert g != name and name not in {g} and (g == name) == (name in {g})


def test_geometry_names_resolve_in_one_place() -> None:
    assert GEOMETRIES == ("spherical", "official")
    sph = resolve_geometry("spherical", official=OfficialRAFTGeometry)
    assert isinstance(sph, SphericalGeometry) and sph.name == "spherical" and str(sph) == "spherical"
    assert isinstance(resolve_geometry("official", official=OfficialRAFTGeometry), OfficialRAFTGeometry)
    assert isinstance(resolve_geometry("official", official=OfficialPriorGeometry), OfficialPriorGeometry)
    mine = OfficialPriorGeometry()
    assert resolve_geometry(mine, official=OfficialRAFTGeometry) is mine
    assert OfficialRAFTGeometry().name == "official" and OfficialRAFTGeometry() != OfficialPriorGeometry()
    for bad in ("raft", "planar", None, 3):
        with pytest.raises(ValueError, match="geometry must be one of"):
            resolve_geometry(bad, official=OfficialRAFTGeometry)  # type: ignore[arg-type]


def test_named_views_are_the_papers() -> None:
    assert set(VIEWS) == {"x90", "x45", "y90"}
    np.testing.assert_allclose(resolve_view("x90").matrix, sk.R_ORTHO, atol=1e-15)
    np.testing.assert_allclose(resolve_view("x45").matrix, sk.rotation_x(-math.pi / 4), atol=1e-15)
    np.testing.assert_allclose(resolve_view("y90").matrix, sk.rotation_y(-math.pi / 2), atol=1e-15)
    for name, angles in VIEWS.items():
        # the official float32 grids' rotation is the same rotation
        np.testing.assert_allclose(official_rotation(angles).double().numpy(), resolve_view(name).matrix, atol=1e-7)
    R = sk.random_rotation(seed=2)
    v = resolve_view(torch.from_numpy(R))
    assert v.name is None and v.angles is None and np.array_equal(v.matrix, R) and not v.matrix.flags.writeable
    # the view holds its own float64 copy: the caller's matrix stays writable and later edits do not reach it
    Rt = torch.from_numpy(R.astype(np.float32))
    for given_R in (R, Rt, R.tolist()):
        m = resolve_view(given_R).matrix
        assert m.dtype == np.float64 and not m.flags.writeable
    resolve_view(R)
    assert R.flags.writeable
    v32 = resolve_view(Rt)
    Rt[0, 0] = 5.0
    np.testing.assert_allclose(v32.matrix, R, atol=1e-7)
    assert resolve_view(v) is v and resolve_view("x45") == resolve_view("x45") != v
    with pytest.raises(ValueError, match="view must be one of"):
        resolve_view("z90")
    with pytest.raises(ValueError, match="orthonormal"):
        resolve_view(np.ones((3, 3)))
    with pytest.raises(ValueError, match="angle lists"):
        OfficialPriorGeometry().check_view(R)
    with pytest.raises(ValueError, match="no second view"):
        OfficialRAFTGeometry().rotate_images(torch.zeros(1, 3, 8, 16), resolve_view("x90"))


# ---------------------------------------------------------------------------------------------- convolutions
def _circular_reference(conv: ERPConv2d, x: torch.Tensor) -> torch.Tensor:
    ph, pw = conv.padding
    cols = torch.arange(-pw, x.shape[-1] + pw) % x.shape[-1]
    y = F.pad(x.index_select(-1, cols), (0, 0, ph, ph))
    return F.conv2d(y, conv.weight, conv.bias, conv.stride, 0, conv.dilation, conv.groups)


@given(k=st.sampled_from([1, 3, 5, 7]), s=st.sampled_from([1, 2]), dil=st.sampled_from([1, 2]),
       W=st.integers(1, 19), pw=st.integers(0, 3), copy=st.booleans())
@settings(max_examples=60, deadline=None)
def test_erp_conv_circular_equals_wrapped_padding(k: int, s: int, dil: int, W: int, pw: int, copy: bool) -> None:
    """Both ways (a padded copy; recomputing the seam columns from a strip) convolve the circularly padded input."""
    if pw > W or W + 2 * pw < dil * (k - 1) + 1:
        return
    torch.manual_seed(k + 10 * W)
    conv = ERPConv2d(2, 3, (3, k), stride=(1, s), padding=(1, pw), dilation=(1, dil)).double()
    conv.circular = True
    x = torch.randn(2, 2, 5, W, dtype=torch.float64)
    layers.set_circular(conv, True, copy_max_elements=x.numel() if copy else 0)
    torch.testing.assert_close(conv(x), _circular_reference(conv, x), atol=1e-12, rtol=0)


@pytest.mark.parametrize("copy", [True, False])  # a padded copy / the seam strip
def test_erp_conv_circular_is_roll_equivariant_and_differentiable(copy: bool) -> None:
    conv = ERPConv2d(3, 4, 3, padding=1)
    layers.set_circular(conv, True, copy_max_elements=None if copy else 0)
    x = torch.rand(1, 3, 6, 10, requires_grad=True)
    torch.testing.assert_close(conv(x.roll(3, -1)), conv(x).roll(3, -1))
    conv(x).square().sum().backward()
    assert x.grad is not None and conv.weight.grad is not None
    conv.circular = False
    torch.testing.assert_close(conv(x), F.conv2d(x, conv.weight, conv.bias, padding=1))


def test_erp_conv_string_padding_is_plain_but_refused_circular() -> None:
    conv = ERPConv2d(3, 4, 3, padding="same")
    x = torch.rand(1, 3, 6, 10)
    torch.testing.assert_close(conv(x), F.conv2d(x, conv.weight, conv.bias, padding="same"))
    layers.set_circular(conv, True)
    with pytest.raises(ValueError, match="integer padding, got padding='same'"):
        conv(x)
    with pytest.raises(ValueError, match="integer padding"):
        conv.padded_input(x)


# ---------------------------------------------------------------------------------------------- spherical geometry
def test_spherical_views_are_the_librarys_rotated_views() -> None:
    g = SphericalGeometry()
    img = torch.rand(2, 3, 16, 32, generator=torch.Generator().manual_seed(4))
    torch.testing.assert_close(g.rotate_images(img, resolve_view("x90")), sk.orthogonal_view(img))
    R = sk.random_rotation(seed=5)
    # float32 positions built in two ways: ~10 rounded operations each at a scale of at most W = 32 px, times values
    # in [0, 1) that change by at most 1 per px; and ~8 roundings of the bilinear blend of values <= 1
    atol = 2 * 10 * 2.0**-24 * 32 + 8 * 2.0**-24
    torch.testing.assert_close(g.rotate_images(img, resolve_view(R)), sk.rotate_erp(img, R), atol=atol, rtol=0)


@pytest.mark.parametrize("view", ["x90", "x45", "y90"])
@pytest.mark.parametrize("deg", [5.0, 20.0])
def test_flow_conversion_exact_near_poles(view: str, deg: float) -> None:
    H, W = 64, 128
    v = resolve_view(view)
    R = v.matrix
    Q = sk.rotation_x(math.radians(deg)) @ sk.rotation_z(math.radians(3.0))
    fa = _rotation_flow(Q, H, W).float()
    truth = _rotation_flow(R.T @ Q @ R, H, W)
    assert _err_px(SphericalGeometry().flow_to_second(fa, v), truth).max() < 0.05
    assert _err_px(SphericalGeometry().flow_to_first(truth.float(), v), fa).max() < 0.05
    # the official resampling has errors up to W/2 near the target poles
    assert _err_px(OfficialPriorGeometry().flow_to_second(fa, v), truth).max() > 10


def test_spherical_zero_flow_and_ground_truth_mask() -> None:
    g, v = SphericalGeometry(), resolve_view("x90")
    zero = torch.zeros(2, 2, 32, 64)
    assert float(g.flow_to_second(zero, v).abs().max()) == 0.0 and float(g.flow_to_first(zero, v).abs().max()) == 0.0
    valid = torch.ones(2, 32, 64)
    valid[:, :4] = 0  # the primitive north cap is invalid
    fb, vb = g.second_view_ground_truth(zero, valid, v)
    assert float(fb.abs().max()) == 0.0 and vb.shape == (2, 32, 64)
    cap = sk.orthogonal_view(valid[:, None])[:, 0] > 0.999
    assert torch.equal(vb.bool(), cap) and 0.8 < vb.mean() < 0.99


def test_spherical_lookup_reads_the_ERP_consistent_positions() -> None:
    """Level i reads (x + 0.5) w_i / w - 0.5 with the library's sampler, seam and poles included (odd w too)."""
    g = SphericalGeometry()
    for h, w in ((4, 8), (5, 9)):
        fm1 = torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(h), dtype=torch.float64)
        fm2 = torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(w), dtype=torch.float64)
        pyr = g.cost_pyramid(fm1, fm2, 2)
        coords = coords_grid(1, h, w, "cpu").double() + torch.randn(1, 2, h, w, dtype=torch.float64) * 3
        got = g.lookup(pyr, coords, 1)
        cost = (torch.einsum("chw,cuv->hwuv", fm1[0], fm2[0]) / math.sqrt(3)).reshape(h * w, 1, h, w)
        for i, level in enumerate((cost, F.avg_pool2d(cost, 2, 2))):
            hi, wi = level.shape[-2:]
            cx = (coords[0, 0].reshape(-1) + 0.5) * (wi / w) - 0.5
            cy = (coords[0, 1].reshape(-1) + 0.5) * (hi / h) - 0.5
            for a, dx in enumerate((-1, 0, 1)):
                for b, dy in enumerate((-1, 0, 1)):
                    want = torch.stack([torch.from_numpy(sk.sample_erp(level[n].numpy(), (cx[n] + dx).view(1, 1).numpy(),
                                                                        (cy[n] + dy).view(1, 1).numpy()))[0, 0, 0]
                                        for n in range(h * w)]).view(h, w)
                    torch.testing.assert_close(got[0, 9 * i + 3 * a + b], want.float(), atol=1e-5, rtol=0)


def test_spherical_upsampling_is_seam_equivariant_and_pole_aware() -> None:
    g = SphericalGeometry()
    gen = torch.Generator().manual_seed(6)
    flow = torch.randn(1, 2, 8, 16, generator=gen)
    mask = torch.randn(1, 576, 8, 16, generator=gen)
    up = g.upsample(flow, mask)
    # each output is a convex combination of 9 neighbours of 8 * flow: ~4 roundings per softmax weight, 9 products
    # and 8 sums, each off by at most 2**-24 of the largest output (the same numbers, maybe in another SIMD order)
    atol = (9 * 4 + 9 + 8) * 2.0**-24 * float(up.abs().max())
    torch.testing.assert_close(g.upsample(flow.roll(3, -1), mask.roll(3, -1)), up.roll(24, -1), atol=atol, rtol=0)
    const = torch.ones(1, 2, 8, 16)
    const[:, 1] = 0  # an eastward flow: across a pole east reverses, so the top row's neighbours there read -8
    out = g.upsample(const, torch.zeros(1, 576, 8, 16))  # uniform mask: the mean of the 3x3 neighbours
    torch.testing.assert_close(out[:, 0, 8:-8], torch.full((1, 48, 128), 8.0))
    torch.testing.assert_close(out[:, 0, :8], torch.full((1, 8, 128), 8.0 / 3))


def test_spherical_warp_is_the_librarys_warp() -> None:
    g = SphericalGeometry()
    gen = torch.Generator().manual_seed(7)
    fmap = torch.rand(2, 5, 8, 16, generator=gen)
    flow = torch.randn(2, 2, 8, 16, generator=gen) * 4
    got = g.warp(g.warp_source(fmap), coords_grid(2, 8, 16, "cpu") + flow)
    # float32 positions (pixel + flow, |flow| <= 4 * 4 px: at most 32 px) rounded in two ways, two roundings at that
    # scale, times values in [0, 1) that change by at most 1 per px; and ~10 roundings of the bilinear blend
    atol = (2 * 32 + 10) * 2.0**-24
    torch.testing.assert_close(got, sk.warp_erp(fmap, flow), atol=atol, rtol=0)


# ---------------------------------------------------------------------------------------------- the rule
_SPHERE_OPS = {"grid_sample", "atan2", "asin", "acos", "remainder", "index_select", "gather"}
_ALLOWED = {
    "geometry/official.py": _SPHERE_OPS,
    "blocks/layers.py": {"index_select"},
    # PWC-Net's own masked warp and cost volume, as its official code defines them (zero beyond the map);
    # its seam-wrapping variant copies columns like layers.py's circular padding
    "blocks/pwc.py": {"grid_sample", "index_select", "remainder"},
    # samples a copy padded by spherekit's pad_erp (the seam and pole rule) at sphere_kernel_positions
    "blocks/sphere_conv.py": {"grid_sample"},
}


def test_no_sampler_rotation_or_flow_conversion_is_defined_inside_spherekit_flow() -> None:
    """Outside the official reproduction, spherekit.flow calls no sampling or angle primitive of its own."""
    offenders = []
    paths = sorted(FLOW.rglob("*.py"))
    assert {p.relative_to(FLOW).as_posix() for p in paths} >= set(_ALLOWED)
    for path in paths:
        allowed = _ALLOWED.get(path.relative_to(FLOW).as_posix(), set())
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                    and node.func.attr in _SPHERE_OPS - allowed:
                offenders.append(f"{path.relative_to(FLOW).as_posix()}:{node.lineno} {node.func.attr}")
    assert offenders == []


def test_the_largest_activations_are_never_copied() -> None:
    from spherekit.flow import PriorRAFT

    model = PriorRAFT()
    for enc in (model.fnet, model.cnet):
        assert all(m.copy_max_elements == 0 for m in enc.layer1.modules() if isinstance(m, ERPConv2d))
        assert enc.layer2[0].conv1.copy_max_elements == layers.CIRCULAR_COPY_MAX_ELEMENTS
    assert all(m.copy_max_elements == layers.CIRCULAR_COPY_MAX_ELEMENTS
               for m in model.update_block.modules() if isinstance(m, ERPConv2d))
    assert all(m.circular for m in model.modules() if isinstance(m, ERPConv2d))
    model.set_geometry("official")
    assert not any(m.circular for m in model.modules() if isinstance(m, ERPConv2d))
    assert all(m.copy_max_elements == 0 for m in model.fnet.layer1.modules() if isinstance(m, ERPConv2d))


def test_every_geometry_implements_the_interface() -> None:
    for cls in (SphericalGeometry, OfficialRAFTGeometry, OfficialPriorGeometry):
        g = cls()
        assert isinstance(g, Geometry) and g.name in GEOMETRIES and isinstance(g.circular, bool)
        assert g.min_size in (64, 128)
