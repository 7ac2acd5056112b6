"""GMA: official manifest and forward parity, the attention and aggregator, seam equivariance, checkpoints, errors."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")
F = torch.nn.functional

from spherekit.flow import GMA, RAFT, SKFlow, estimate_flow, load_checkpoint  # noqa: E402
from spherekit.flow.blocks.gma import GMAAttention, GMAUpdateBlock, MotionAggregator  # noqa: E402
from spherekit.flow.blocks.layers import ERPConv2d  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def ref(official_reference):
    return official_reference("gma")


def test_state_dict_matches_manifest(ref) -> None:
    model = GMA()
    assert ref.manifest_mismatches(model) == []
    assert len(model.state_dict()) == 185
    assert sum(p.numel() for p in model.parameters()) == 5_879_873
    assert list(GMA(geometry="official").state_dict()) == list(model.state_dict())
    raft_keys = list(RAFT().state_dict())
    assert [k for k in model.state_dict() if not k.startswith(("att.", "update_block.aggregator."))] == raft_keys


def test_seeded_construction_draws_the_official_initial_weights(ref) -> None:
    torch.manual_seed(0)  # as the fixture's official model was built
    sd = GMA().state_dict()
    for k, v in ref.state_dict.items():
        got = sd[k].half().float() if v.is_floating_point() else sd[k]
        assert torch.equal(got, v), k


def test_official_forward_parity(ref) -> None:
    errs = ref.parity_errors(GMA(geometry="official"))
    assert len(errs) == 6  # 4 iterations, test-mode low and up
    assert max(errs.values()) < 1e-4, errs  # measured 0.0 px on CPU


def _sdpa_reference(att: GMAAttention, agg: MotionAggregator, ctx: torch.Tensor, motion: torch.Tensor) -> torch.Tensor:
    """`motion + gamma * project(softmax(q k^T / sqrt(d)) v)` through torch's own attention."""
    B, _, h, w = ctx.shape
    heads, d = att.heads, att.dim_head

    def split(t: torch.Tensor) -> torch.Tensor:  # (B, heads*d, h, w) -> (B, heads, hw, d)
        return t.reshape(B, heads, d, h * w).transpose(-1, -2)

    q, k = att.to_qk(ctx).chunk(2, dim=1)
    out = F.scaled_dot_product_attention(split(q), split(k), split(agg.to_v(motion)))
    out = out.transpose(-1, -2).reshape(B, heads * d, h, w)
    if agg.project is not None:
        out = agg.project(out)
    return motion + agg.gamma * out


@pytest.mark.parametrize(("heads", "dim_head"), [(1, 128), (2, 16)])
def test_attention_and_aggregator_match_scaled_dot_product_attention(heads: int, dim_head: int) -> None:
    torch.manual_seed(4)
    att = GMAAttention(dim=128, heads=heads, dim_head=dim_head)
    agg = MotionAggregator(dim=128, heads=heads, dim_head=dim_head)
    assert (agg.project is None) == (heads * dim_head == 128)
    with torch.no_grad():
        agg.gamma.fill_(0.7)
        ctx, motion = torch.randn(2, 128, 5, 7), torch.randn(2, 128, 5, 7)
        attn = att(ctx)
        assert attn.shape == (2, heads, 35, 35)
        torch.testing.assert_close(attn.sum(-1), torch.ones(2, heads, 35))
        torch.testing.assert_close(agg(attn, motion), _sdpa_reference(att, agg, ctx, motion), atol=1e-5, rtol=1e-5)
        agg.gamma.zero_()
        assert torch.equal(agg(attn, motion), motion)  # gamma = 0 (the initialisation): identity


@settings(max_examples=10, deadline=None)
@given(shift=st.integers(-9, 9), rows=st.integers(1, 4))
def test_aggregation_commutes_with_a_seam_roll(shift: int, rows: int) -> None:
    """Content-only attention is positionless: rolling the maps along the seam rolls the result."""
    torch.manual_seed(5)
    att, agg = GMAAttention(), MotionAggregator()
    with torch.no_grad():
        agg.gamma.fill_(1.0)
        ctx, motion = torch.randn(1, 128, rows, 9), torch.randn(1, 128, rows, 9)
        out = agg(att(ctx), motion)
        out_rolled = agg(att(ctx.roll(shift, -1)), motion.roll(shift, -1))
    torch.testing.assert_close(out_rolled, out.roll(shift, -1), atol=1e-5, rtol=1e-5)


def test_part_argument_errors() -> None:
    with pytest.raises(ValueError, match=r"attention must have shape \(1, 1, 12, 12\).*got \(1, 1, 6, 6\)"):
        MotionAggregator()(torch.zeros(1, 1, 6, 6), torch.zeros(1, 128, 3, 4))
    with pytest.raises(ValueError, match="heads must be a positive int, got 0"):
        GMAAttention(heads=0)
    with pytest.raises(ValueError, match="dim_head must be a positive int, got 2.5"):
        MotionAggregator(dim_head=2.5)  # type: ignore[arg-type]


def test_update_block_signature_and_shapes() -> None:
    torch.manual_seed(6)
    block = GMAUpdateBlock()
    h, w = 4, 6
    net, inp, flow = torch.randn(1, 128, h, w), torch.relu(torch.randn(1, 128, h, w)), torch.randn(1, 2, h, w)
    corr = torch.randn(1, 324, h, w)
    attn = GMAAttention()(inp)
    with torch.no_grad():
        net2, mask, delta = block(net, inp, corr, flow, attn)
    assert net2.shape == (1, 128, h, w) and mask.shape == (1, 576, h, w) and delta.shape == (1, 2, h, w)
    assert block.gru.convz1.in_channels == 128 + 3 * 128  # hidden + [context, motion, aggregated motion]


def test_every_padded_convolution_can_wrap() -> None:
    model = GMA()
    padded = [n for n, m in model.named_modules() if isinstance(m, torch.nn.Conv2d) and max(m.padding) > 0]
    assert padded and all(isinstance(model.get_submodule(n), ERPConv2d) and model.get_submodule(n).circular
                          for n in padded)
    model.set_geometry("official")
    assert not any(model.get_submodule(n).circular for n in padded)


def test_spherical_gma_commutes_with_a_half_turn_yaw(half_turn_errors) -> None:
    """Rolling both panoramas by W/2 rolls the spherical-mode flow (attention on); not the official one."""
    err = half_turn_errors(GMA)
    assert err["spherical"] < 1e-4 and err["official"] > 0.1, err  # measured 7.7e-6 / 1.5 px


def test_outputs_test_mode_and_init_flow(pair) -> None:
    torch.manual_seed(3)
    model = GMA().eval()
    im1, im2 = pair(2, 64, 128)
    init = torch.full((2, 2, 8, 16), 0.5)
    with torch.no_grad():
        preds = model(im1, im2, iters=2)
        low, up = model(im1, im2, iters=2, test_mode=True)
        low_init, _ = model(im1, im2, iters=1, init_flow=init, test_mode=True)
        low_1, _ = model(im1, im2, iters=1, test_mode=True)
    assert len(preds) == 2 and all(p.shape == (2, 2, 64, 128) and torch.isfinite(p).all() for p in preds)
    assert low.shape == (2, 2, 8, 16) and low.dtype == torch.float32
    torch.testing.assert_close(up, preds[-1])
    assert not torch.allclose(low_init, low_1)
    assert estimate_flow(model, im1[0], im2[0], iters=1).shape == (2, 64, 128)


def test_nan_in_nan_out(pair) -> None:
    im1, im2 = pair(1, 64, 128)
    im1[0, 0, 10, 20] = float("nan")
    with torch.no_grad():
        low, up = GMA().eval()(im1, im2, iters=1, test_mode=True)
    assert torch.isnan(low).any() and torch.isnan(up).any()


@pytest.mark.parametrize(
    ("args", "exc", "pattern"),
    [
        ((torch.zeros(3, 64, 64), torch.zeros(3, 64, 64)), ValueError, r"image1 must have shape \(B, 3, H, W\)"),
        ((torch.zeros(1, 3, 64, 64), torch.zeros(1, 3, 64, 128)), ValueError, "same shape"),
        ((torch.zeros(1, 3, 64, 64, dtype=torch.uint8),) * 2, TypeError, "image1 must be a floating"),
        ((torch.zeros(1, 3, 64, 64), "x"), TypeError, "image2 must be a torch.Tensor"),
        ((torch.zeros(1, 3, 68, 128),) * 2, ValueError, "multiple of 8"),
        ((torch.zeros(1, 3, 56, 128),) * 2, ValueError, "at least 64x64"),
    ],
)
def test_bad_images(args, exc, pattern) -> None:
    with pytest.raises(exc, match=pattern):
        GMA()(*args, iters=1)


def test_bad_iters_init_flow_size_and_geometry() -> None:
    im = torch.zeros(1, 3, 64, 128)
    for iters in (0, 1.0, True):
        with pytest.raises(ValueError, match=f"iters must be a positive int, got {iters!r}"):
            GMA()(im, im, iters=iters)
    with pytest.raises(ValueError, match=r"init_flow must have shape \(1, 2, 8, 16\), got \(1, 2, 64, 128\)"):
        GMA()(im, im, iters=1, init_flow=torch.zeros(1, 2, 64, 128))
    with pytest.raises(TypeError, match="init_flow must be a floating torch.Tensor"):
        GMA()(im, im, iters=1, init_flow=[[0.0]])
    with pytest.raises(ValueError, match="at least 128x128 for geometry='official'"):
        GMA(geometry="official")(im, im, iters=1)
    with pytest.raises(ValueError, match="geometry must be one of"):
        GMA(geometry="planar")


def test_gradients_reach_every_trainable_parameter(parameters_without_gradient) -> None:
    frozen = {n for n, p in GMA().named_parameters() if not p.requires_grad}
    assert frozen == {"att.pos_emb.rel_height.weight", "att.pos_emb.rel_width.weight"}  # unused, official layout
    assert parameters_without_gradient(GMA) == []


@pytest.mark.parametrize("wrap", ["module", "compiled", "state_dict"])
def test_checkpoint_round_trip(tmp_path, wrap: str) -> None:
    torch.manual_seed(7)
    src = GMA()
    sd = src.state_dict()
    obj = {"module." + k: v for k, v in sd.items()} if wrap == "module" else (
        {"module._orig_mod." + k: v for k, v in sd.items()} if wrap == "compiled" else {"state_dict": sd, "epoch": 1})
    path = tmp_path / "gma-things.pth"
    torch.save(obj, path)
    torch.manual_seed(8)
    dst = GMA(geometry="official")
    report = load_checkpoint(dst, path)
    assert report.source == "planar" and len(report.loaded) == 185
    assert not (report.missing or report.unexpected or report.copied or report.mismatched)
    assert all(torch.equal(v, dst.state_dict()[k]) for k, v in sd.items())


def test_checkpoint_mismatches_are_named() -> None:
    gma_sd, raft_sd = GMA().state_dict(), RAFT().state_dict()
    with pytest.raises(ValueError, match=r"6 key\(s\).*update_block.gru.convz1.weight.*\(128, 384, 1, 5\)"):
        load_checkpoint(GMA(), raft_sd)  # RAFT's GRU has no aggregated-motion input
    report = load_checkpoint(GMA(), raft_sd, strict=False)
    assert report.source == "planar" and len(report.mismatched) == 6
    assert set(report.missing) == {k for k in gma_sd if k.startswith(("att.", "update_block.aggregator."))}
    report = load_checkpoint(RAFT(), gma_sd, strict=False)
    assert report.source == "planar" and set(report.mismatched) == {f"update_block.gru.conv{g}{i}.weight"
                                                                 for g in "zrq" for i in (1, 2)}
    del gma_sd["update_block.aggregator.gamma"]
    with pytest.raises(KeyError, match=r"missing \['update_block.aggregator.gamma'\] \(1\), unexpected \[\] \(0\)"):
        load_checkpoint(GMA(), gma_sd)
    bad = dict(gma_sd)
    bad["att.to_qk.weight"] = torch.zeros(3, 128, 1, 1)
    with pytest.raises(ValueError, match=r"att.to_qk.weight.*\(3, 128, 1, 1\).*\(256, 128, 1, 1\)"):
        load_checkpoint(GMA(), bad)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("cls", [GMA, SKFlow])
@pytest.mark.parametrize("geometry", ["spherical", "official"])
def test_cuda_mixed_precision(pair, cls, geometry: str) -> None:
    torch.manual_seed(0)
    ref = cls(geometry=geometry).cuda().eval()
    amp = cls(geometry=geometry, mixed_precision=True).cuda().eval()
    amp.load_state_dict(ref.state_dict())
    with torch.no_grad():
        amp.update_block.aggregator.gamma.fill_(0.5)
        ref.update_block.aggregator.gamma.fill_(0.5)
        im1, im2 = (t.cuda() for t in pair(1, 128, 256))
        f16 = amp(im1, im2, iters=3, test_mode=True)[1]
        f32 = ref(im1, im2, iters=3, test_mode=True)[1]
    assert f16.dtype == torch.float32 and torch.isfinite(f16).all()
    assert (f16 - f32).abs().max() < 0.5


def test_docs_page_python_blocks_run(capsys) -> None:
    """Every python block of docs/gma-skflow.md runs, and prints what its comments say."""
    text = (REPO / "docs" / "gma-skflow.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks
    for block in blocks:
        exec(compile(block, "docs/gma-skflow.md", "exec"), {})
        printed = capsys.readouterr().out.split("\n")
        expected = [c.strip() for c in re.findall(r"^print\(.*\)[ \t]+#(.*)$", block, re.M)]
        assert [p.strip() for p in printed if p.strip()] == expected
