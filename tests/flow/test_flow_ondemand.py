"""On-demand correlation lookups: the same costs and flows as the all-pairs volumes, without the volumes."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from spherekit.cli.flow import main
from spherekit.flow import get_model, list_models, model_spec
from spherekit.flow.blocks import ondemand
from spherekit.flow.blocks.ondemand import CORR_BUDGET, OnDemandLevel, level_kinds, on_demand_levels
from spherekit.flow.geometry.base import resolve_view
from spherekit.flow.geometry.official import OfficialPriorGeometry, OfficialRAFTGeometry, official_cross_lookup
from spherekit.flow.geometry.spherical import SphericalGeometry
from spherekit.flow.models.base import coords_grid
from spherekit.projections import Cubemap, TangentImages

EPS32 = float(np.finfo(np.float32).eps)
LEVELS, RADIUS = 4, 3


def _features(C: int, h: int, w: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(1, C, h, w, generator=g), torch.randn(1, C, h, w, generator=g)


def _coords(h: int, w: int, seed: int = 1) -> torch.Tensor:
    """End points that move up to 6 px: across the seam, beyond the poles, between pixels."""
    g = torch.Generator().manual_seed(seed)
    return coords_grid(1, h, w, "cpu") + 6.0 * (2.0 * torch.rand(1, 2, h, w, generator=g) - 1.0)


def _cost_tolerance(f1: torch.Tensor, f2: torch.Tensor) -> float:
    """Two float32 summation orders of a C-term dot product, scaled by 1/sqrt(C), of bilinear blends.

    Each order is within `(C - 1) eps sum|f1_c f2_c|` of the exact sum (the blends' weights sum to 1
    and add a few roundings of the same size): twice that, bounded with the largest magnitudes.
    """
    C = f1.shape[1]
    return 2.0 * (C + 4) * EPS32 * C * float(f1.abs().max() * f2.abs().max()) / math.sqrt(C)


@pytest.mark.parametrize("geometry", [SphericalGeometry(), OfficialRAFTGeometry(), OfficialPriorGeometry()])
def test_on_demand_lookup_equals_the_volume(geometry) -> None:
    h, w = (16, 32) if geometry.name == "spherical" else (16, 24)
    f1, f2 = _features(8, h, w)
    coords = _coords(h, w)
    volume = geometry.cost_pyramid(f1, f2, LEVELS)
    lazy = geometry.cost_pyramid(f1, f2, LEVELS, on_demand=[True] * LEVELS)
    assert level_kinds(volume) == ["all-pairs"] * LEVELS and level_kinds(lazy) == ["on-demand"] * LEVELS
    a, b = geometry.lookup(volume, coords, RADIUS), geometry.lookup(lazy, coords, RADIUS)
    assert a.shape == b.shape == (1, LEVELS * (2 * RADIUS + 1) ** 2, h, w)
    torch.testing.assert_close(b, a, rtol=0, atol=_cost_tolerance(f1, f2))
    mixed = geometry.cost_pyramid(f1, f2, LEVELS, on_demand=[True, False, False, False])
    assert level_kinds(mixed) == ["on-demand", "all-pairs", "all-pairs", "all-pairs"]
    torch.testing.assert_close(geometry.lookup(mixed, coords, RADIUS), a, rtol=0, atol=_cost_tolerance(f1, f2))


@pytest.mark.parametrize("view", ["x90", "x45"])
def test_on_demand_cross_view_lookups_equal_the_volumes(view) -> None:
    """DCCL's other-view half: spherical (rotated windows) and official (the misindexed lookup)."""
    h, w = 16, 32
    f1a, f2a = _features(8, h, w, 0)
    f1b, f2b = _features(8, h, w, 2)
    coords = _coords(h, w)
    v = resolve_view(view)
    g = SphericalGeometry()
    for second in (False, True):
        volume = g.cross_pyramids((f1a, f2a, f1b, f2b), (None, None), LEVELS, v)[int(second)]
        lazy = g.cross_pyramids((f1a, f2a, f1b, f2b), (None, None), LEVELS, v, on_demand=[True] * LEVELS)[int(second)]
        torch.testing.assert_close(g.cross_lookup(coords, lazy, RADIUS, v, second),
                                   g.cross_lookup(coords, volume, RADIUS, v, second),
                                   rtol=0, atol=_cost_tolerance(f1a, f2a) + _cost_tolerance(f1b, f2b))
    o = OfficialPriorGeometry()
    grids = o.grids(1, h, w, "cpu", v)
    volume = o.cost_pyramid(f1b, f2b, LEVELS)
    lazy = o.cost_pyramid(f1b, f2b, LEVELS, on_demand=[True] * LEVELS)
    torch.testing.assert_close(official_cross_lookup(coords, lazy, grids.a2b_w2c, grids.b2a, RADIUS),
                               official_cross_lookup(coords, volume, grids.a2b_w2c, grids.b2a, RADIUS),
                               rtol=0, atol=_cost_tolerance(f1b, f2b))


def test_on_demand_lookup_is_computed_in_chunks(monkeypatch) -> None:
    """A chunk smaller than one pixel's window samples still gives the same lookup (one pixel at a time)."""
    f1, f2 = _features(8, 8, 16)
    coords = _coords(8, 16)
    g = SphericalGeometry()
    whole = g.lookup(g.cost_pyramid(f1, f2, 2, on_demand=[True, True]), coords, 2)
    monkeypatch.setattr(ondemand, "CHUNK_BYTES", 1)
    torch.testing.assert_close(g.lookup(g.cost_pyramid(f1, f2, 2, on_demand=[True, True]), coords, 2), whole,
                               rtol=0, atol=0)


def test_nan_end_points_give_nan_in_both_paths() -> None:
    f1, f2 = _features(4, 8, 16)
    coords = coords_grid(1, 8, 16, "cpu")
    coords[0, 0, 2, 3] = float("nan")
    g = SphericalGeometry()
    a = g.lookup(g.cost_pyramid(f1, f2, 2), coords, 1)
    b = g.lookup(g.cost_pyramid(f1, f2, 2, on_demand=[True, True]), coords, 1)
    assert torch.equal(torch.isnan(a), torch.isnan(b)) and bool(torch.isnan(b[0, :, 2, 3]).all())
    torch.testing.assert_close(b.nan_to_num(), a.nan_to_num(), rtol=0, atol=_cost_tolerance(f1, f2))


def test_auto_keeps_the_coarse_levels_that_fit_the_budget() -> None:
    # one 1024 x 512 volume (64 x 128 features): level 0 alone is 64*128*66*130*4 bytes = 270 MB > 256 MiB
    assert on_demand_levels("auto", 1, 64, 128, 4) == [True, False, False, False]
    assert on_demand_levels("auto", 1, 64, 128, 4, volumes=4) == [True, True, False, False]
    assert on_demand_levels("auto", 1, 32, 64, 4, volumes=4) == [False] * 4
    assert on_demand_levels("auto", 1, 32, 64, 4, budget=0) == [True] * 4
    level0 = 32 * 64 * 34 * 66 * 4
    rest = sum(32 * 64 * ((32 >> i) + 2) * ((64 >> i) + 2) * 4 for i in range(1, 4))
    assert on_demand_levels("auto", 1, 32, 64, 4, budget=level0 + rest) == [False] * 4
    assert on_demand_levels("auto", 1, 32, 64, 4, budget=level0 + rest - 1) == [True, False, False, False]
    assert on_demand_levels("all-pairs", 9, 512, 512, 4) == [False] * 4
    assert on_demand_levels("on-demand", 1, 8, 8, 3) == [True] * 3
    assert CORR_BUDGET == 256 * 2**20


@pytest.mark.parametrize("bad, error", [("alt", ValueError), (None, TypeError), (1, TypeError)])
def test_bad_corr_modes_are_refused(bad, error) -> None:
    with pytest.raises(error, match="corr must be one of"):
        on_demand_levels(bad, 1, 8, 8, 4)
    with pytest.raises(error, match="corr must be one of"):
        get_model("raft", corr=bad)


def _small(name: str, geometry: str):
    """A registered model at a small size: planar-on-sphere ones on few, small views."""
    if name == "cubemap-raft":
        return get_model(name, projection=Cubemap(128)), (64, 128)
    if name == "tanimg-raft":
        return get_model(name, projection=TangentImages(128, "fibonacci", n=2, fov_deg=90.0)), (64, 128)
    return get_model(name, geometry=geometry), ((64, 128) if geometry == "spherical" else (128, 128))


#: every model with a choice of cost lookup (the DIS models have none, PWC-Net's cost volume is local)
CASES = [(n, g) for n in list_models() if "corr" in model_spec(n).options for g in ("spherical", "official")
         if g == "spherical" or n not in ("cubemap-raft", "tanimg-raft")]


@pytest.mark.parametrize("name, geometry", CASES)
def test_every_model_gives_the_same_flows_on_demand(name, geometry) -> None:
    """Flows of `corr="on-demand"` within float32 propagation of the all-pairs ones (and well under 1e-4 px).

    The lookups differ by rounding (`_cost_tolerance`); every layer after them sums up to 256 terms,
    so the flows differ by at most about `256 eps |flow|` per iteration: the bound below, 2 iterations.
    """
    torch.manual_seed(0)
    model, (H, W) = _small(name, geometry)
    model.eval()
    assert model.corr == "auto"
    g = torch.Generator().manual_seed(3)
    im1 = torch.rand(1, 3, H, W, generator=g) * 255
    im2 = im1.roll(3, -1)
    outs = {}
    for corr in ("all-pairs", "on-demand"):
        model.corr = corr
        with torch.no_grad():
            out = model.forward_all(im1, im2, iters=2)
        outs[corr] = out.flows_primitive + out.flows_orthogonal
    for a, b in zip(outs["all-pairs"], outs["on-demand"], strict=True):
        tol = 2 * 256 * EPS32 * max(1.0, float(a.abs().max()))
        assert tol < 1e-4 * max(1.0, float(a.abs().max()))
        torch.testing.assert_close(b, a, rtol=0, atol=tol)


def test_the_flow_command_takes_corr(tmp_path, monkeypatch) -> None:
    pil = pytest.importorskip("PIL.Image")
    from spherekit.flow.models import iterative

    seen: list[list[bool]] = []
    real = iterative.on_demand_levels

    def spy(*args, **kwargs):
        seen.append(real(*args, **kwargs))
        return seen[-1]

    monkeypatch.setattr(iterative, "on_demand_levels", spy)
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (64, 128, 3), dtype=np.uint8)
    pil.fromarray(img).save(tmp_path / "a.png")
    pil.fromarray(np.roll(img, 2, axis=1)).save(tmp_path / "b.png")
    args = [str(tmp_path / "a.png"), str(tmp_path / "b.png"), str(tmp_path / "f.flo"), "--model", "raft",
            "--iters", "1", "--device", "cpu", "--force"]
    assert main([*args, "--corr", "on-demand"]) == 0
    assert main(args) == 0
    assert seen == [[True] * 4, [False] * 4]


def test_on_demand_level_holds_no_volume() -> None:
    f1, f2 = _features(8, 16, 32)
    lazy = SphericalGeometry().cost_pyramid(f1, f2, LEVELS, on_demand=[True] * LEVELS)
    assert all(isinstance(lv, OnDemandLevel) for lv in lazy)
    held = sum(lv.target.padded.numel() for lv in lazy)
    assert held < 2 * f2.numel()  # the pooled, padded features: no (h w)^2 volume


@pytest.mark.parametrize("chunk", [None, 1])
def test_on_demand_attention_aggregates_like_the_matrix(monkeypatch, chunk) -> None:
    """GMA's attention as its factors, applied in blocks of rows (one row at a time with chunk=1)."""
    from spherekit.flow.blocks.gma import GMAAttention, MotionAggregator, OnDemandAttention

    if chunk is not None:
        monkeypatch.setattr(ondemand, "CHUNK_BYTES", chunk)
    torch.manual_seed(0)
    att, agg = GMAAttention(dim=16, heads=2, dim_head=8), MotionAggregator(dim=16, heads=2, dim_head=8)
    agg.gamma.data.fill_(1.0)
    ctx, motion = torch.randn(1, 16, 6, 10), torch.randn(1, 16, 6, 10)
    lazy = att(ctx, on_demand=True)
    assert isinstance(lazy, OnDemandAttention)
    # softmax rows sum to 1: each output is a convex blend of v, rounded over h*w terms of the same order
    v_max = float(agg.to_v(motion).detach().abs().max())
    torch.testing.assert_close(agg(lazy, motion), agg(att(ctx), motion), rtol=0,
                               atol=4 * 60 * EPS32 * v_max * 16)


def test_auto_puts_large_attention_on_demand() -> None:
    from spherekit.flow.blocks.ondemand import on_demand_square

    # 1024 x 512: one 8192^2 float32 map is exactly 256 MiB (kept), the two of a dual-view model are not
    assert not on_demand_square("auto", 1, 64 * 128) and on_demand_square("auto", 2, 64 * 128)
    assert not on_demand_square("auto", 2, 32 * 64)
    assert on_demand_square("on-demand", 1, 4) and not on_demand_square("all-pairs", 1, 10**5)
