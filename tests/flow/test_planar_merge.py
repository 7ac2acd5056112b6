"""Merging the flows of planar views on the sphere: oracle accuracy, seams, coverage, rules, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings

import spherekit as sk
from spherekit import strategies as sks
from spherekit.flowfields import rotation_flow
from spherekit.projections import ERP, FACE_ROTATIONS, Cubemap, Perspective, TangentImages, tiles_flow_to_erp, view_rotation
from spherekit.projections.merge import MERGE_PLANS, merge_plan, merge_view_flows, view_tiles
from tests.flow.planar_oracle import endpoint_angle, second_differences, view_rotation_flows

H, W = 32, 64
PIXEL = math.pi / H  # the angle of one ERP pixel (rad)
#: endpoint error of the merged oracle flows, in ERP pixels (measured ≤ 1.9e-3 for these sizes)
TOLERANCE = 4e-3

PROJECTIONS = {
    "tangent-level0": TangentImages(16),
    "tangent-level0-wide": TangentImages(16, fov_deg=95),
    "tangent-level1": TangentImages(8, level=1, fov_deg=52),
    "cubemap": Cubemap(16),
    "cube-views": [Perspective(16, 110, R=R) for R in FACE_ROTATIONS],
}


def merged(projection, flows, merge="hann", confidence=None, H=H, W=W):
    return merge_view_flows(flows, merge_plan(projection, H, W, merge=merge, dtype=flows.dtype), confidence)


@pytest.mark.parametrize("name", sorted(PROJECTIONS))
@settings(max_examples=10)
@given(Q=sks.small_rotations(5.0))
def test_oracle_views_merge_to_the_rotation_flow(name, Q) -> None:
    """Exact planar flows of a camera rotation in every view merge into its ERP flow, seam and poles included."""
    projection = PROJECTIONS[name]
    flows = view_rotation_flows(projection, [Q] * view_tiles(projection).num_tiles)
    exact = rotation_flow(Q, H, W)
    for merge in ("hann", "uniform", "nearest"):
        flow, valid = merged(projection, flows, merge)
        assert valid.shape == (H, W) and valid.all()
        err = endpoint_angle(flow, exact) / PIXEL
        assert err.max() < TOLERANCE, (merge, float(err.max()))
        # pixel flows too: rows in pixels, columns scaled by the endpoint's circle of latitude (a column
        # there spans cos(latitude) of a pixel angle)
        circle = np.sqrt(np.maximum(0.0, 1.0 - sk.endpoint_rays(exact)[2] ** 2))
        assert np.abs(flow[1] - exact[1]).max() < TOLERANCE
        assert (np.abs(flow[0] - exact[0]) * circle).max() < TOLERANCE
        # no jump: the merged flow's second differences exceed the exact flow's by the interpolation error at most
        assert second_differences(flow).max() <= second_differences(exact).max() + 4 * TOLERANCE * PIXEL
    if not isinstance(projection, list):
        # as accurate as the library's one-tile-per-pixel conversion of the same flows
        reference = endpoint_angle(tiles_flow_to_erp(flows, view_tiles(projection), H, W)[0], exact)
        assert endpoint_angle(merged(projection, flows)[0], exact).max() <= 1.5 * reference.max() + 1e-12


def test_merge_is_second_order_accurate() -> None:
    """Doubling the resolution of views and ERP divides the oracle error by about four."""
    Q = sk.rotations.axis_angle_to_matrix(np.radians(4.0) * np.array([0.48, 0.6, 0.64]))
    errors = []
    for k in (1, 2, 4):
        projection = TangentImages(8 * k, fov_deg=95)
        flows = view_rotation_flows(projection, [Q] * 20)
        flow, _ = merged(projection, flows, H=16 * k, W=32 * k)
        errors.append(endpoint_angle(flow, rotation_flow(Q, 16 * k, 32 * k)).max())
    assert errors[1] < errors[0] / 3 and errors[2] < errors[1] / 3, errors


def disagreeing_flows(projection, seed=0, spread_deg=0.6):
    """Every view sees a slightly different rotation: their flows disagree where they overlap."""
    rng = np.random.default_rng(seed)
    Q = sk.rotations.axis_angle_to_matrix(np.radians(3.0) * np.array([0.3, 0.5, 0.8]))
    n = view_tiles(projection).num_tiles
    return view_rotation_flows(projection, [Q @ sk.rotations.axis_angle_to_matrix(
        rng.normal(size=3) * np.radians(spread_deg)) for _ in range(n)])


def disagreement(projection, flows, H, W):
    """The largest angle between the endpoint rays two views give one ERP pixel (rad)."""
    from spherekit.projections import perspective_flow_to_erp

    cams = view_tiles(projection).cameras()
    per_view = [perspective_flow_to_erp(f, cam, H, W) for f, cam in zip(flows, cams, strict=True)]
    worst = 0.0
    for i, (fi, vi) in enumerate(per_view):
        for fj, vj in per_view[i + 1:]:
            both = vi & vj
            if both.any():
                worst = max(worst, float(endpoint_angle(fi, fj)[both].max()))
    return worst


@pytest.mark.parametrize("name", ["tangent-level0-wide", "tangent-level1", "cube-views"])
def test_hann_merge_has_no_seams_where_views_disagree(name) -> None:
    """Where the views' flows disagree by `a`, the Hann merge stays smooth (second differences well below
    `a`), while a per-pixel choice of one view jumps by about `a` at the view borders."""
    projection = PROJECTIONS[name]
    Hs, Ws = 64, 128
    flows = disagreeing_flows(projection)
    a = disagreement(projection, flows, Hs, Ws)
    jumps = {m: second_differences(merged(projection, flows, m, H=Hs, W=Ws)[0]).max() / a
             for m in ("hann", "uniform", "nearest")}
    assert jumps["hann"] < 0.2, jumps
    assert jumps["nearest"] > 0.5 and jumps["uniform"] > 1.5 * jumps["hann"], jumps


def test_valid_mask_is_where_some_view_sees_the_pixel() -> None:
    views = [Perspective(16, 60, R=view_rotation(0, 0)), Perspective(16, 60, R=view_rotation(100, 30))]
    Q = sk.rotations.axis_angle_to_matrix(np.radians(3.0) * np.array([0.0, 0.6, 0.8]))
    flow, valid = merged(views, view_rotation_flows(views, [Q, Q]))
    rays = ERP(H, W).pixel_rays()
    seen = views[0].ray_to_pixel(rays)[2] | views[1].ray_to_pixel(rays)[2]
    assert 0 < seen.sum() < H * W / 2
    np.testing.assert_array_equal(valid, seen)
    assert np.all(flow[:, ~valid] == 0)
    # the last half pixel of a view's border that no other view continues is clamped (first order, as in
    # perspective_flow_to_erp); inside, the merge is as accurate as elsewhere
    err = endpoint_angle(flow, rotation_flow(Q, H, W)) / PIXEL
    assert err[valid].max() < 0.05
    inner = np.zeros_like(valid)
    for view in views:
        x, y, v = view.ray_to_pixel(rays)
        inner |= v & (np.minimum(np.minimum(x, y), np.minimum(15 - x, 15 - y)) >= 0)
    assert inner.sum() > 0.8 * seen.sum() and err[inner].max() < TOLERANCE


def test_torch_merge_equals_numpy_and_is_differentiable() -> None:
    torch = pytest.importorskip("torch")
    projection = PROJECTIONS["tangent-level0-wide"]
    flows = disagreeing_flows(projection)
    ref, ref_valid = merged(projection, flows)
    t = torch.from_numpy(flows).requires_grad_(True)
    flow, valid = merged(projection, t)
    assert isinstance(flow, torch.Tensor) and flow.dtype == torch.float64
    np.testing.assert_allclose(flow.detach().numpy(), ref, atol=1e-9)
    np.testing.assert_array_equal(valid.numpy(), ref_valid)
    flow[0].sum().backward()
    assert t.grad is not None and torch.isfinite(t.grad).all() and t.grad[:, 0].abs().sum() > 0
    f32, _ = merged(projection, torch.from_numpy(flows).float())
    assert f32.dtype == torch.float32 and (f32.double() - torch.from_numpy(ref)).abs().max() < 1e-3


def test_batches_of_flows_merge_one_by_one() -> None:
    projection = PROJECTIONS["tangent-level0"]
    stack = np.stack([disagreeing_flows(projection, seed) for seed in (1, 2)])
    flow, valid = merged(projection, stack)
    assert flow.shape == (2, 2, H, W) and valid.shape == (2, H, W)
    for b in range(2):
        np.testing.assert_allclose(flow[b], merged(projection, stack[b])[0], atol=1e-12)


def test_confidence_weights_the_views() -> None:
    projection = PROJECTIONS["tangent-level0-wide"]
    flows = disagreeing_flows(projection)
    ref, _ = merged(projection, flows)
    ones = np.ones((20, 16, 16))
    np.testing.assert_allclose(merged(projection, flows, confidence=3.0 * ones)[0], ref, atol=1e-12)
    flow, valid = merged(projection, flows, confidence=0.0 * ones)
    assert not valid.any() and np.all(flow == 0)
    # a view with zero confidence drops out: where another view sees a pixel, the merge is theirs;
    # a negative confidence is no weight at all, and is refused
    conf = ones.copy()
    conf[0] = -1.0
    with pytest.raises(ValueError, match="confidence must be finite and >= 0"):
        merged(projection, flows, confidence=conf)
    conf[0] = 0.0
    flow, valid = merged(projection, flows, confidence=conf)
    others = view_tiles([Perspective(16, K=c.K, R=c.R) for c in view_tiles(projection).cameras()[1:]])
    without, seen = merged(others, flows[1:])
    np.testing.assert_array_equal(valid, seen)
    assert (endpoint_angle(flow, without)[seen] / PIXEL).max() < 1e-3


def test_nan_flows_give_nan_where_their_view_counts() -> None:
    projection = PROJECTIONS["tangent-level0-wide"]
    flows = disagreeing_flows(projection)
    flows[3, :, 8, 8] = np.nan
    flow, valid = merged(projection, flows)
    bad = np.isnan(flow).any(axis=0)
    centre = view_tiles(projection).centers[3]
    x, y, _ = ERP(H, W).ray_to_pixel(centre)
    assert bad[int(round(float(y))), int(round(float(x))) % W] and valid.all()
    assert 0 < bad.sum() < 16


def test_plans_are_cached_per_geometry() -> None:
    a = merge_plan(Cubemap(8), 16, 32)
    assert merge_plan(Cubemap(8), 16, 32) is a
    assert merge_plan(Cubemap(8), 16, 32, merge="uniform") is not a
    assert merge_plan(Cubemap(8), 16, 32, dtype=np.float64) is not a
    assert a.slots >= 1 and a.covered.all() and not a.weights.flags.writeable
    sk.clear_caches()
    assert len(MERGE_PLANS) == 0


def test_view_tiles_from_perspective_views() -> None:
    views = [Perspective(16, 80, R=view_rotation(yaw, 10)) for yaw in (0, 90, 180)]
    tiles = view_tiles(views)
    assert tiles.num_tiles == 3 and tiles.size == (16, 48)
    for cam, view in zip(tiles.cameras(), views, strict=True):
        assert cam == view
    assert view_tiles(views[0]).num_tiles == 1
    cube = Cubemap(8)
    assert view_tiles(cube) is cube


@pytest.mark.parametrize(("projection", "error", "match"), [
    (None, TypeError, "projection must be a TangentImages"),
    ([], TypeError, "non-empty sequence of Perspective"),
    ("cubemap", TypeError, "got str"),
    ([Perspective(16, 90), ERP(8, 16)], TypeError, r"a list of \['ERP', 'Perspective'\]"),
    ([Perspective(16, 90), Perspective(8, 90)], ValueError, "one square size"),
    ([Perspective((16, 24), 90)], ValueError, "one square size"),
    ([Perspective(16, 90), Perspective(16, 60)], ValueError, "centred intrinsic matrix"),
    ([Perspective(16, K=[[8, 0, 7], [0, 8, 7.5], [0, 0, 1]])], ValueError, "centred intrinsic matrix"),
])
def test_view_tiles_errors(projection, error, match) -> None:
    with pytest.raises(error, match=match):
        view_tiles(projection)


def test_merge_errors() -> None:
    plan = merge_plan(Cubemap(8), 16, 32)
    with pytest.raises(ValueError, match=r"flows must have shape \(\.\.\., 6, 2, 8, 8\)"):
        merge_view_flows(np.zeros((5, 2, 8, 8)), plan)
    with pytest.raises(ValueError, match=r"confidence must have shape \(6, 8, 8\)"):
        merge_view_flows(np.zeros((6, 2, 8, 8)), plan, confidence=np.ones((6, 1, 8, 8)))
    with pytest.raises(TypeError, match="flows"):
        merge_view_flows([[0.0]], plan)
    with pytest.raises(ValueError, match="merge must be one of"):
        merge_plan(Cubemap(8), 16, 32, merge="mean")
    with pytest.raises(ValueError, match="H"):
        merge_plan(Cubemap(8), 0, 32)
