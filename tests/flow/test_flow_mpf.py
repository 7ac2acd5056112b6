"""PWC-Net, MPF-net's fusion network and mpf-pwc: the official layouts, the blocks' arithmetic, shapes, gradients."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from spherekit.flow import MPFPWC, PWCNet, get_model, list_models, model_spec  # noqa: E402
from spherekit.flow.blocks.fusion import FusionNet  # noqa: E402
from spherekit.flow.blocks.pwc import local_correlation, warp_features  # noqa: E402
from spherekit.flow.training.loss import PWC_WEIGHTS, multiscale_loss  # noqa: E402
from tests.conftest import fixture_path  # noqa: E402

F32 = torch.finfo(torch.float32).eps


def _manifest(name):
    lines = fixture_path(name).read_text().splitlines()
    return lines[0], [tuple(line.split("\t")) for line in lines[2:] if line.strip()]


@pytest.mark.parametrize("name, build, entries, params", [
    ("pwc_state_dict_manifest.tsv", lambda: PWCNet(geometry="official"), 128, 9_374_340),
    ("mpf_fusion_state_dict_manifest.tsv", FusionNet, 118, 2_462_529),
])
def test_state_dicts_match_the_official_modules(name, build, entries, params):
    comment, rows = _manifest(name)
    model = build()
    sd = model.state_dict()
    assert len(rows) == len(sd) == entries
    for (key, shape, dtype), (k, v) in zip(rows, sd.items(), strict=True):
        assert (k, str(tuple(v.shape)), str(v.dtype).replace("torch.", "")) == (key, shape, dtype)
    assert sum(p.numel() for p in model.parameters()) == params and f"parameters={params}" in comment


def test_mpf_pwc_state_dict_is_the_official_modules_prefixed():
    sd = get_model("mpf-pwc", projections=("cubepad", "erp")).state_dict()
    pwc = [r[0] for r in _manifest("pwc_state_dict_manifest.tsv")[1]]
    fusion = [r[0] for r in _manifest("mpf_fusion_state_dict_manifest.tsv")[1]]
    assert list(sd) == [f"branches.cubepad.{k}" for k in pwc] + [f"branches.erp.{k}" for k in pwc] + \
        [f"fusion.{k}" for k in fusion]


def test_local_correlation_is_the_channel_mean_of_shifted_products():
    g = torch.Generator().manual_seed(0)
    f1, f2 = torch.randn(2, 5, 6, 7, generator=g), torch.randn(2, 5, 6, 7, generator=g)
    md = 2
    out = local_correlation(f1, f2, md)
    circ = local_correlation(f1, f2, md, circular=True)
    assert out.shape == (2, 25, 6, 7)
    for dy in range(-md, md + 1):
        for dx in range(-md, md + 1):
            ch = (dy + md) * (2 * md + 1) + (dx + md)
            for y in range(6):
                for x in range(7):
                    inside = 0 <= y + dy < 6 and 0 <= x + dx < 7
                    want = (f1[:, :, y, x] * f2[:, :, y + dy, x + dx]).mean(1) if inside else torch.zeros(2)
                    torch.testing.assert_close(out[:, ch, y, x], want, rtol=0, atol=8 * F32 * 5)
                    if 0 <= y + dy < 6:
                        wrap = (f1[:, :, y, x] * f2[:, :, y + dy, (x + dx) % 7]).mean(1)
                        torch.testing.assert_close(circ[:, ch, y, x], wrap, rtol=0, atol=8 * F32 * 5)


def test_warp_features_by_whole_pixels_shifts_and_masks():
    x = torch.arange(2 * 3 * 4 * 6, dtype=torch.float32).reshape(2, 3, 4, 6)
    flow = torch.zeros(2, 2, 4, 6)
    flow[:, 0] = 2.0
    out = warp_features(x, flow)
    assert torch.equal(out[..., :4], x[..., 2:]) and torch.equal(out[..., 4:], torch.zeros_like(out[..., 4:]))
    wrapped = warp_features(x, flow, circular=True)
    torch.testing.assert_close(wrapped, x.roll(-2, -1), rtol=0, atol=4 * F32 * float(x.max()))
    flow[:, 1] = -1.0  # rows above the first are outside, also with the seam wrap
    assert torch.equal(warp_features(x, flow, circular=True)[:, :, 0], torch.zeros(2, 3, 6))


@pytest.mark.parametrize("geometry", ["official", "spherical"])
def test_pwc_shapes_and_every_used_parameter_learns(geometry):
    torch.manual_seed(0)
    model = PWCNet(geometry=geometry)
    im1, im2 = torch.rand(1, 3, 64, 128) * 255, torch.rand(1, 3, 64, 128) * 255
    out = model.forward_all(im1, im2)
    assert [tuple(f.shape) for f in out.flows_primitive] == [(1, 2, 64, 128)] * 5
    assert [tuple(f.shape) for f in out.low_primitive] == [(1, 2, 64 >> lv, 128 >> lv) for lv in (6, 5, 4, 3, 2)]
    loss, metrics = model.loss(model(im1, im2), torch.zeros(1, 2, 64, 128))
    loss.backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert missing == ["deconv2.weight", "deconv2.bias"]  # defined and unused, as in the official network
    assert torch.isfinite(loss) and metrics["epe"] > 0


def test_pwc_resizes_to_multiples_of_64_and_rescales_the_flow():
    torch.manual_seed(0)
    model = PWCNet(geometry="official").eval()
    im = torch.rand(1, 3, 72, 136) * 255
    with torch.no_grad():
        low, up = model(im, im, test_mode=True)
    assert up.shape == (1, 2, 72, 136) and low.shape == (1, 2, 18, 34)
    # the flow of the 128 x 192 run, scaled to the input's pixels
    a = torch.nn.functional.interpolate(im / 255, (128, 192), mode="bilinear", align_corners=False)
    with torch.no_grad():
        raw = model.pyramid(a, a)[-1] * 20
    raw = raw * torch.tensor([136 / 192, 72 / 128]).view(1, 2, 1, 1)
    want = torch.nn.functional.interpolate(raw, (72, 136), mode="bilinear", align_corners=False)
    torch.testing.assert_close(up, want, rtol=0, atol=16 * F32 * float(want.abs().max()))


def test_multiscale_loss_weighs_the_levels_coarse_to_fine():
    gt = torch.zeros(1, 2, 8, 16)
    for i, w in enumerate(PWC_WEIGHTS):
        preds = [gt.clone() for _ in PWC_WEIGHTS]
        preds[i][:, 0] = 3.0
        loss, _ = multiscale_loss(preds, gt)
        torch.testing.assert_close(loss, torch.tensor(3.0 * w), rtol=8 * F32, atol=0)
    with pytest.raises(ValueError, match="one prediction per weight"):
        multiscale_loss([gt], gt)


def test_fusion_is_an_affine_combination_of_the_two_flows():
    torch.manual_seed(0)
    net = FusionNet().eval()
    a, b = torch.randn(2, 2, 32, 64) * 3, torch.randn(2, 2, 32, 64) * 3
    im = torch.rand(2, 3, 32, 64) * 255
    with torch.no_grad():
        t = net.weight(a, b, im)
        fused = net(a, b, im)
        same = net(a, a, im)
    assert t.shape == (2, 1, 32, 64)
    torch.testing.assert_close(fused, b + t * (a - b), rtol=0, atol=64 * F32 * 6 * float(t.abs().max() + 1))
    torch.testing.assert_close(same, a, rtol=0, atol=8 * F32 * float(a.abs().max()) * float(t.abs().max() + 1))
    with pytest.raises(ValueError, match="flow_b"):
        net(a, b[..., :32], im)
    with pytest.raises(ValueError, match="multiples of 8"):
        net(a[..., :30, :], b[..., :30, :], im[..., :30, :])


@pytest.mark.parametrize("projections", [("erp", "tricylinder"), ("erp", "cubepad"), ("cubepad", "tricylinder")])
def test_mpf_pwc_shapes_and_gradients_reach_both_branches_and_the_fusion(projections):
    torch.manual_seed(0)
    model = get_model("mpf-pwc", projections=projections)
    im1 = torch.rand(1, 3, 64, 128) * 255
    im2 = im1.roll(3, -1)
    outputs = model(im1, im2)
    assert [tuple(f.shape) for f in outputs] == [(1, 2, 64, 128)] * 3
    loss, _ = model.loss(outputs, torch.zeros(1, 2, 64, 128))
    loss.backward()
    for name in projections:
        grads = [p.grad for n, p in model.branches[name].named_parameters() if not n.startswith("deconv2.")]
        assert all(g is not None and torch.isfinite(g).all() for g in grads) and any(g.abs().sum() > 0 for g in grads)
    assert all(p.grad is not None for p in model.fusion.parameters())


def test_mpf_pwc_registry_and_bad_input():
    assert {"pwc", "mpf-pwc"} <= set(list_models())
    spec = model_spec("mpf-pwc")
    assert spec.cls is MPFPWC and not spec.dual_view and "projections" in spec.options
    assert model_spec("pwc").cls is PWCNet and "max_displacement" in model_spec("pwc").options
    assert get_model("mpf-pwc").projections == ("erp", "tricylinder")
    with pytest.raises(ValueError, match="only geometry='spherical'"):
        get_model("mpf-pwc", geometry="official")
    with pytest.raises(ValueError, match="two of"):
        get_model("mpf-pwc", projections=("erp", "fisheye"))
    with pytest.raises(ValueError, match="two different"):
        get_model("mpf-pwc", projections=("erp", "erp"))
    with pytest.raises(TypeError, match="pair"):
        get_model("mpf-pwc", projections="erp")
    with pytest.raises(ValueError, match="dropout"):
        get_model("pwc", dropout=0.1)
    model = get_model("pwc", geometry="official")
    with pytest.raises(ValueError, match="multiple of 8"):
        model(torch.zeros(1, 3, 60, 128), torch.zeros(1, 3, 60, 128))
    with pytest.raises(ValueError, match="init_flow"):
        model.forward_all(torch.zeros(1, 3, 64, 64), torch.zeros(1, 3, 64, 64), init_flow=torch.zeros(1, 2, 8, 8))
    with pytest.raises(ValueError, match="max_displacement"):
        PWCNet(max_displacement=0)
