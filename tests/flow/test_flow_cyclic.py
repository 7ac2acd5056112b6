"""Cyclic flow estimation (PanoFlow's CFE): seam-crossing yaw, fusions, batching, gradients, NaN, errors; panoflow-raft."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from spherekit.flow import cyclic_flow, fuse_cyclic, get_model  # noqa: E402
from spherekit.flow.cyclic import FUSIONS, half_turn  # noqa: E402

RADIUS = 8  # search range of the planar stand-in (columns)


def shift_search(image1: torch.Tensor, image2: torch.Tensor, radius: int = RADIUS, window: int = 2) -> torch.Tensor:
    """A planar stand-in estimator: per pixel, the integer horizontal shift in [-radius, radius] whose
    (2 window + 1)² patch of `image2` best matches `image1` (SSD). Outside the image it sees zeros, like a
    planar network's padding, so a motion across the left/right border cannot be matched."""
    B, _, H, W = image1.shape
    pad2 = torch.nn.functional.pad(image2, (radius, radius))
    costs = []
    box = torch.ones(1, 1, 2 * window + 1, 2 * window + 1, dtype=image1.dtype)
    for d in range(-radius, radius + 1):
        diff = ((image1 - pad2[..., radius + d: radius + d + W]) ** 2).sum(1, keepdim=True)
        costs.append(torch.nn.functional.conv2d(diff, box, padding=window))
    d = torch.stack(costs).argmin(0).to(image1.dtype) - radius   # (B, 1, H, W)
    return torch.cat([d, torch.zeros_like(d)], dim=1)


def yaw_pair(shift: int, B: int = 2, H: int = 12, W: int = 64, seed: int = 0):
    """A random-texture ERP frame and the frame after a yaw moving every point by `shift` columns (a roll:
    an exact ERP yaw), with the exact flow `(B, 2, H, W)`."""
    g = torch.Generator().manual_seed(seed)
    im1 = torch.rand(B, 3, H, W, generator=g, dtype=torch.float64)
    im2 = torch.roll(im1, shift, dims=-1)
    gt = torch.zeros(B, 2, H, W, dtype=torch.float64)
    gt[:, 0] = shift
    return im1, im2, gt


@pytest.mark.parametrize("shift", [5, -5])
def test_seam_crossing_yaw_error_drops(shift: int) -> None:
    im1, im2, gt = yaw_pair(shift)
    plain = (shift_search(im1, im2) - gt).norm(dim=1)
    cfe = (cyclic_flow(shift_search, im1, im2) - gt).norm(dim=1)
    # without CFE pixels whose match lies across the border are wrong, and only those
    W = gt.shape[-1]
    inner = slice(0, W - shift - 2) if shift > 0 else slice(-shift + 2, W)
    assert plain.max() > 0 and plain[..., inner].max() == 0
    # with CFE every pixel is read from the arrangement where it is >= W/4 - 1/2 columns from a border
    # (> |shift| + window): the exact shift has SSD 0 there and wins
    assert cfe.max().item() == 0.0
    assert cfe.mean() < plain.mean()


def test_small_motion_unchanged() -> None:
    # no motion crosses the seam: both arrangements see the same matches, CFE changes nothing
    im1, im2, gt = yaw_pair(0)
    im2 = im1.clone()
    assert torch.equal(cyclic_flow(shift_search, im1, im2), shift_search(im1, im2))


def test_center_fusion_picks_the_central_half() -> None:
    W = 16
    a = torch.zeros(1, 2, 3, W)
    b = torch.arange(W, dtype=torch.float32).expand(1, 2, 3, W)   # turned-frame column index
    out = fuse_cyclic(a, b, "center")[0, 0, 0]
    back = torch.roll(torch.arange(W, dtype=torch.float32), -(W // 2))
    for x in range(W):
        d0 = min(x + 0.5, W - x - 0.5)
        m = (x + W // 2) % W
        d1 = min(m + 0.5, W - m - 0.5)
        assert out[x] == (0.0 if d0 >= d1 else back[x])


def test_min_fusion_is_the_official_rule() -> None:
    g = torch.Generator().manual_seed(1)
    a, b = torch.randn(2, 2, 2, 3, 10, generator=g)
    out = fuse_cyclic(a, b, "min")
    expect = torch.minimum(a, torch.roll(b, -5, dims=-1))
    s = 5
    keep = [c for c in range(10) if c not in (s - 1, s)]
    assert torch.equal(out[..., keep], expect[..., keep])
    assert torch.equal(out[..., s], expect[..., s + 1])
    assert torch.equal(out[..., s - 1], expect[..., s - 2])


@pytest.mark.parametrize("fusion", FUSIONS)
def test_batching_equals_one_by_one(fusion: str) -> None:
    im1, im2, _ = yaw_pair(6, B=3)
    whole = cyclic_flow(shift_search, im1, im2, fusion=fusion)
    for i in range(3):
        assert torch.equal(whole[i:i + 1], cyclic_flow(shift_search, im1[i:i + 1], im2[i:i + 1], fusion=fusion))


def test_one_batch_of_both_arrangements() -> None:
    calls = []

    def est(a, b):
        calls.append(a.shape[0])
        return torch.zeros(a.shape[0], 2, *a.shape[-2:])

    cyclic_flow(est, torch.rand(3, 1, 4, 8), torch.rand(3, 1, 4, 8))
    assert calls == [6]


@pytest.mark.parametrize("fusion", FUSIONS)
def test_differentiable(fusion: str) -> None:
    conv = torch.nn.Conv2d(6, 2, 3, padding=1)
    im1, im2 = torch.rand(2, 3, 8, 16), torch.rand(2, 3, 8, 16)
    out = cyclic_flow(lambda a, b: conv(torch.cat([a, b], 1)), im1, im2, fusion=fusion)
    out.square().sum().backward()
    assert conv.weight.grad is not None and conv.weight.grad.abs().sum() > 0


@pytest.mark.parametrize("fusion", FUSIONS)
def test_nan_in_nan_out(fusion: str) -> None:
    # an estimator local to each pixel: its flow is NaN exactly where the frames are
    def local(a, b):
        return (a - b)[:, :2]

    im1, im2 = torch.rand(1, 3, 4, 16), torch.rand(1, 3, 4, 16)
    im1[0, :, 2, 3] = float("nan")
    out = cyclic_flow(local, im1, im2, fusion=fusion)
    nan = torch.isnan(out[0, 0])
    assert nan[2, 3] and nan.sum() == 1   # column 3 is no border column of the turned arrangement (7, 8)


def test_bad_input() -> None:
    im = torch.rand(1, 3, 8, 16)
    zero = lambda a, b: torch.zeros(a.shape[0], 2, 8, 16)  # noqa: E731
    with pytest.raises(TypeError, match="estimate must be a callable"):
        cyclic_flow(None, im, im)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="image1 must be a torch.Tensor"):
        cyclic_flow(zero, im.numpy(), im)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="same shape"):
        cyclic_flow(zero, im, im[..., :8])
    with pytest.raises(ValueError, match=r"\(B, C, H, W\)"):
        cyclic_flow(zero, im[0], im[0])
    with pytest.raises(ValueError, match="at least 4 columns"):
        cyclic_flow(zero, im[..., :2], im[..., :2])
    with pytest.raises(ValueError, match="fusion must be one of"):
        cyclic_flow(zero, im, im, fusion="mean")
    with pytest.raises(ValueError, match=r"estimate must return flows of shape \(2, 2, 8, 16\)"):
        cyclic_flow(lambda a, b: torch.zeros(1, 2, 8, 16), im, im)
    with pytest.raises(TypeError, match="estimate must return a torch.Tensor"):
        cyclic_flow(lambda a, b: a.numpy(), im, im)
    with pytest.raises(ValueError, match="2 channels"):
        fuse_cyclic(im, im)


def test_half_turn_is_its_own_inverse_for_even_width() -> None:
    x = torch.arange(10.0)
    assert torch.equal(half_turn(half_turn(x)), x)
    assert half_turn(x)[5] == 0


# ---------------------------------------------------------------------------------------- panoflow-raft
def test_panoflow_raft_eval_is_cfe_of_its_raft() -> None:
    torch.manual_seed(0)
    model = get_model("panoflow-raft").eval()
    im1, im2 = torch.rand(1, 3, 64, 128) * 255, torch.rand(1, 3, 64, 128) * 255
    with torch.no_grad():
        fused = model(im1, im2, iters=2, test_mode=True)[1]
        model.cfe = False
        expect = cyclic_flow(lambda a, b: model(a, b, iters=2, test_mode=True)[1], im1, im2)
    # the same two forwards in one batch of 2: equal up to batch-dependent float32 reduction order
    scale = expect.abs().max().item()
    assert (fused - expect).abs().max().item() <= 1e-4 * max(scale, 1.0)


def test_panoflow_raft_train_mode_is_plain_raft() -> None:
    torch.manual_seed(0)
    model = get_model("panoflow-raft").train()
    torch.manual_seed(0)
    raft = get_model("raft").train()
    assert list(model.state_dict()) == list(raft.state_dict())
    raft.load_state_dict(model.state_dict())
    im1, im2 = torch.rand(1, 3, 64, 128) * 255, torch.rand(1, 3, 64, 128) * 255
    assert torch.equal(model(im1, im2, iters=1)[0], raft(im1, im2, iters=1)[0])


def test_panoflow_raft_options() -> None:
    with pytest.raises(TypeError, match="cfe must be True or False"):
        get_model("panoflow-raft", cfe=1)
    with pytest.raises(ValueError, match="fusion must be one of"):
        get_model("panoflow-raft", fusion="mean")
    model = get_model("panoflow-raft").eval()
    with pytest.raises(ValueError, match="multiple of 16"):
        model(torch.rand(1, 3, 64, 136), torch.rand(1, 3, 64, 136), iters=1, test_mode=True)


def test_panoflow_raft_state_dict_matches_manifest() -> None:
    # the manifest of spherekit's panoflow-raft: RAFT's layers (PanoFlow's code replaces the encoders'
    # conv1 by a deformable convolution; see docs/baselines.md), so RAFT checkpoints load into it
    from tests.conftest import fixture_path

    lines = fixture_path("panoflow_raft_state_dict_manifest.tsv").read_text().splitlines()
    rows = [tuple(line.split("\t")) for line in lines[1:] if line.strip()]
    for geometry in ("spherical", "official"):
        sd = get_model("panoflow-raft", geometry=geometry).state_dict()
        ours = [(k, "x".join(map(str, v.shape)), str(v.dtype).replace("torch.", "")) for k, v in sd.items()]
        assert ours == rows
    assert sum(p.numel() for p in get_model("panoflow-raft").parameters()) == 5_257_536
