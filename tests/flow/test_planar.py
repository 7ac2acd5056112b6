"""`planar_on_sphere`, the planar-model adapters and the registered planar-on-sphere models."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import spherekit as sk  # noqa: E402
from spherekit.flow import (  # noqa: E402
    RAFT,
    CubemapRAFT,
    FlowModelAdapter,
    TanImgRAFT,
    TorchvisionRAFTAdapter,
    as_planar_model,
    estimate_flow,
    get_model,
    list_models,
    load_checkpoint,
    model_spec,
    planar_on_sphere,
    render_views,
    torchvision_raft,
)
from spherekit.flowfields import rotation_flow  # noqa: E402
from spherekit.projections import Cubemap, Perspective, TangentImages, view_rotation  # noqa: E402
from tests.flow.planar_oracle import RotationOracle, endpoint_angle  # noqa: E402

DOCS = Path(__file__).resolve().parents[2] / "docs"
H, W = 32, 64


def rotations(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [sk.rotations.axis_angle_to_matrix(rng.normal(size=3) * np.radians(2.0)) for _ in range(n)]


def images(B: int = 1, H: int = H, W: int = W, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    a = torch.rand(B, 3, H, W, generator=g, dtype=torch.float64) * 255
    return a, a.roll(1, -1)


class ConvModel(torch.nn.Module):
    """A deterministic planar model whose flow depends on each pair's content (float64)."""

    def __init__(self) -> None:
        super().__init__()
        torch.manual_seed(0)
        self.conv = torch.nn.Conv2d(6, 2, 3, padding=1).double()
        self.calls: list[int] = []

    def forward(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        self.calls.append(int(a.shape[0]))
        return self.conv(torch.cat([a, b], 1) / 255.0)


# ---------------------------------------------------------------------------------------- planar_on_sphere
@pytest.mark.parametrize("projection", [TangentImages(16, fov_deg=95), Cubemap(16)], ids=["tangent", "cubemap"])
@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_oracle_model_gives_the_rotation_flow_of_every_image(projection, backend) -> None:
    Qs = rotations(2)
    a, b = images(2)
    if backend == "numpy":
        a, b = a.numpy(), b.numpy()
    oracle = RotationOracle(projection, Qs)
    flow, valid = planar_on_sphere(oracle, a, b, projection)
    assert type(flow) is type(a) and tuple(flow.shape) == (2, 2, H, W) and tuple(valid.shape) == (2, H, W)
    assert oracle.calls == [2 * projection.num_tiles]
    f = np.asarray(flow)
    for i, Q in enumerate(Qs):
        assert bool(np.asarray(valid[i]).all())
        assert (endpoint_angle(f[i], rotation_flow(Q, H, W)) / (math.pi / H)).max() < 4e-3


def test_batching_over_views_equals_one_view_at_a_time() -> None:
    projection = TangentImages(16, fov_deg=95)
    a, b = images(2)
    model = ConvModel()
    with torch.no_grad():
        flow, valid = planar_on_sphere(model, a, b, projection)
        assert model.calls == [40]
        for max_batch in (1, 7):
            model.calls.clear()
            other, other_valid = planar_on_sphere(model, a, b, projection, max_batch=max_batch)
            assert sum(model.calls) == 40 and max(model.calls) == max_batch
            torch.testing.assert_close(other, flow, atol=1e-10, rtol=0)
            assert torch.equal(other_valid, valid)
        # and images one at a time
        model.calls.clear()
        for i in range(2):
            single, _ = planar_on_sphere(model, a[i:i + 1], b[i:i + 1], projection)
            torch.testing.assert_close(single[0], flow[i], atol=1e-10, rtol=0)


def test_views_are_rendered_from_the_panorama() -> None:
    projection = [Perspective(16, 70, R=view_rotation(yaw, 20)) for yaw in (0, 45)]
    a, _ = images(2)
    faces = render_views(a, projection)
    assert tuple(faces.shape) == (2, 2, 3, 16, 16)
    for t, view in enumerate(projection):
        torch.testing.assert_close(faces[:, t], sk.resample(a, sk.ERP(H, W), view))


def test_a_planar_model_sees_float_views_and_its_confidence_weights_them() -> None:
    projection = TangentImages(16, fov_deg=95)
    a = (np.random.default_rng(0).random((1, 3, H, W)) * 255).astype(np.uint8)
    seen = []
    flows = RotationOracle(projection, rotations(1)).flows

    def with_confidence(x, y):
        seen.append(x.dtype)
        return flows.astype(x.dtype), np.ones(x.shape[:1] + x.shape[2:], x.dtype)

    flow, valid = planar_on_sphere(with_confidence, a, a, projection)
    ref, _ = planar_on_sphere(lambda x, y: flows.astype(x.dtype), a, a, projection)
    assert seen == [np.float32] and valid.all()
    np.testing.assert_allclose(flow, ref, atol=1e-4)

    def no_confidence(x, y):
        return flows.astype(x.dtype), np.zeros(x.shape[:1] + x.shape[2:], x.dtype)

    flow, valid = planar_on_sphere(no_confidence, a, a, projection)
    assert not valid.any() and not flow.any()


def test_planar_on_sphere_is_differentiable_in_the_model() -> None:
    model = ConvModel()
    a, b = images(1)
    flow, valid = planar_on_sphere(model, a, b, Cubemap(16))
    flow.abs().mean().backward()
    assert model.conv.weight.grad is not None and model.conv.weight.grad.abs().sum() > 0


def test_planar_on_sphere_errors() -> None:
    a, b = images(1)
    cube = Cubemap(16)
    zeros = lambda x, y: torch.zeros(x.shape[0], 2, 16, 16, dtype=x.dtype)  # noqa: E731
    with pytest.raises(TypeError, match="wrap networks that return lists"):
        planar_on_sphere(lambda x, y: [zeros(x, y)], a, b, cube)
    with pytest.raises(TypeError, match="floating Tensor flow"):
        planar_on_sphere(lambda x, y: zeros(x, y).numpy(), a, b, cube)
    with pytest.raises(ValueError, match=r"flow of shape \(6, 2, 16, 16\) for 6 view pairs of 16x16 px, got shape "
                                         r"\(6, 2, 2, 2\)"):
        planar_on_sphere(lambda x, y: torch.zeros(6, 2, 2, 2, dtype=x.dtype), a, b, cube)
    with pytest.raises(ValueError, match=r"confidence must be an array of shape \(6, 16, 16\)"):
        planar_on_sphere(lambda x, y: (zeros(x, y), torch.ones(6, 1, 16, 16)), a, b, cube)
    with pytest.raises(ValueError, match="image1 must have shape"):
        planar_on_sphere(zeros, a[0], b[0], cube)
    with pytest.raises(ValueError, match="one type and shape"):
        planar_on_sphere(zeros, a, b[..., :32], cube)
    with pytest.raises(ValueError, match="one type and shape"):
        planar_on_sphere(zeros, a, b.numpy(), cube)
    with pytest.raises(TypeError, match="image1"):
        planar_on_sphere(zeros, "a", b, cube)
    with pytest.raises(ValueError, match="max_batch must be None or a positive int"):
        planar_on_sphere(zeros, a, b, cube, max_batch=0)
    with pytest.raises(ValueError, match="merge must be one of"):
        planar_on_sphere(zeros, a, b, cube, merge="max")
    with pytest.raises(TypeError, match="projection must be"):
        planar_on_sphere(zeros, a, b, "cube")
    with pytest.raises(TypeError, match="must be a planar flow model"):
        planar_on_sphere(42, a, b, cube)
    # a view size the model does not take fails before any view is rendered or the model runs
    model = ConvModel()
    model.check_size = FlowModelAdapter(RAFT(geometry="official")).check_size
    with pytest.raises(ValueError, match=r"at least 128 px, got 16x16"):
        planar_on_sphere(model, a, b, cube)
    assert not model.calls


# ---------------------------------------------------------------------------------------- adapters
def test_flow_model_adapter_returns_the_final_flow() -> None:
    torch.manual_seed(0)
    model = RAFT(geometry="official").eval()
    adapter = as_planar_model(model, iters=2)
    assert isinstance(adapter, FlowModelAdapter) and adapter.iters == 2
    a = torch.rand(2, 3, 128, 128) * 255
    with torch.no_grad():
        flow = adapter(a, a.roll(1, -1))
        _, up = model(a, a.roll(1, -1), iters=2, test_mode=True)
    assert torch.equal(flow, up)
    adapter.check_size(128, 136)
    for h, w in ((120, 128), (128, 132)):
        with pytest.raises(ValueError, match="multiples of 8 and at least 128 px"):
            adapter.check_size(h, w)


def test_flow_model_adapter_errors() -> None:
    with pytest.raises(TypeError, match="FlowModel"):
        FlowModelAdapter(torch.nn.Conv2d(6, 2, 3))
    with pytest.raises(ValueError, match="dual-view"):
        FlowModelAdapter(get_model("prior-raft"))
    with pytest.raises(ValueError, match="planar geometry"):
        FlowModelAdapter(get_model("raft"))
    with pytest.raises(ValueError, match="iters must be a positive int"):
        FlowModelAdapter(RAFT(geometry="official"), iters=0)


class TorchvisionStandIn(torch.nn.Module):
    """Has torchvision RAFT's call: `(image1, image2, num_flow_updates)` → list of flows, images in [-1, 1]."""

    def __init__(self) -> None:
        super().__init__()
        self.ranges: list[tuple[float, float]] = []

    def forward(self, image1, image2, num_flow_updates=12):
        self.ranges.append((float(image1.min()), float(image1.max())))
        d = (image2 - image1)[:, :2]
        return [d * (k + 1) for k in range(num_flow_updates)]


def test_torchvision_adapter_scales_the_images_and_returns_the_last_flow() -> None:
    module = TorchvisionStandIn()
    adapter = TorchvisionRAFTAdapter(module, num_flow_updates=3)
    a = torch.zeros(2, 3, 8, 16)
    b = torch.full((2, 3, 8, 16), 255.0)
    flow = adapter(a, b)
    assert module.ranges == [(-1.0, -1.0)] and torch.equal(flow, torch.full((2, 2, 8, 16), 6.0))
    adapter.check_size(8, 16)
    with pytest.raises(ValueError, match="multiples of 8, got 12x16"):
        adapter.check_size(12, 16)
    assert TorchvisionRAFTAdapter(module, image_scale=1.0)(a, b + 1 - 255).max() == 24.0
    for bad in (dict(num_flow_updates=0), dict(image_scale=0.0), dict(image_scale=True)):
        with pytest.raises(ValueError):
            TorchvisionRAFTAdapter(module, **bad)
    with pytest.raises(TypeError, match="callable"):
        TorchvisionRAFTAdapter(3)


def test_torchvision_modules_are_recognised_and_run_on_the_sphere() -> None:
    class RAFTLookAlike(TorchvisionStandIn):
        pass

    RAFTLookAlike.__module__ = "torchvision.models.optical_flow.raft"
    module = RAFTLookAlike()
    adapter = as_planar_model(module, iters=4)
    assert isinstance(adapter, TorchvisionRAFTAdapter) and adapter.num_flow_updates == 4
    a, b = images(1)
    flow, valid = planar_on_sphere(module, a, b, Cubemap(16), iters=2)
    assert tuple(flow.shape) == (1, 2, H, W) and valid.all() and module.ranges


def test_torchvision_raft_needs_torchvision(monkeypatch) -> None:
    with pytest.raises(ValueError, match="variant must be one of"):
        torchvision_raft("huge")
    monkeypatch.setitem(sys.modules, "torchvision", None)
    monkeypatch.setitem(sys.modules, "torchvision.models", None)
    with pytest.raises(ImportError, match="needs torchvision"):
        torchvision_raft("small")


def test_torchvision_raft_runs_when_installed(tmp_path) -> None:
    pytest.importorskip("torchvision")
    adapter = torchvision_raft("small", weights=None, num_flow_updates=2)
    a = torch.rand(1, 3, 128, 128) * 255
    with torch.no_grad():
        assert tuple(adapter(a, a).shape) == (1, 2, 128, 128)
    with pytest.raises(FileNotFoundError, match="weights file not found"):
        torchvision_raft("small", weights=str(tmp_path / "missing.pth"))
    torch.save(adapter.module.state_dict(), tmp_path / "small.pth")
    again = torchvision_raft("small", weights=tmp_path / "small.pth")
    assert all(torch.equal(p, q) for p, q in zip(again.module.state_dict().values(),
                                                  adapter.module.state_dict().values(), strict=True))


# ---------------------------------------------------------------------------------------- registered models
def small_cubemap_raft(**options) -> CubemapRAFT:
    torch.manual_seed(0)
    return get_model("cubemap-raft", projection=Cubemap(128), **options)


def test_registered_models_and_their_defaults() -> None:
    assert {"tanimg-raft", "cubemap-raft"} <= set(list_models())
    for name, cls in (("tanimg-raft", TanImgRAFT), ("cubemap-raft", CubemapRAFT)):
        spec = model_spec(name)
        assert spec.cls is cls and not spec.dual_view and {"projection", "merge", "dropout"} <= set(spec.options)
    tan = get_model("tanimg-raft")
    assert tan.views == TangentImages(128, level=1, fov_deg=52.0) and tan.merge == "hann"
    assert tan.geometry.name == "spherical" and tan.planar.geometry.name == "official" and type(tan.planar) is RAFT
    assert get_model("cubemap-raft").views == Cubemap(256)
    assert tan.low_views.S == 16 and tan.low_views.focal == tan.views.focal / 8


def test_registered_model_errors() -> None:
    with pytest.raises(ValueError, match="only geometry='spherical'"):
        get_model("tanimg-raft", geometry="official")
    model = small_cubemap_raft()
    with pytest.raises(ValueError, match="only geometry='spherical'"):
        model.set_geometry("official")
    model.set_geometry("spherical")
    with pytest.raises(ValueError, match="at least 128 px, got 64x64"):
        get_model("tanimg-raft", projection=TangentImages(64))
    with pytest.raises(ValueError, match="merge must be one of"):
        get_model("cubemap-raft", merge="mean")
    im = torch.rand(1, 3, 64, 128) * 255
    with pytest.raises(ValueError, match="takes no init_flow"):
        model.forward_all(im, im, 1, torch.zeros(1, 2, 8, 16))
    with pytest.raises(ValueError, match="multiple of 8"):
        model.forward_all(im[..., :60, :], im[..., :60, :], 1)


def test_registered_model_runs_like_the_pipeline() -> None:
    model = small_cubemap_raft().eval()
    a = torch.rand(1, 3, 64, 128) * 255
    b = a.roll(2, -1)
    with torch.no_grad():
        low, up = model(a, b, iters=2, test_mode=True)
        flow, valid = planar_on_sphere(model.planar, a, b, model.views, iters=2)
    assert tuple(low.shape) == (1, 2, 8, 16) and tuple(up.shape) == (1, 2, 64, 128)
    torch.testing.assert_close(up, flow, atol=1e-4, rtol=0)
    assert valid.all() and torch.isfinite(low).all()
    with torch.no_grad():
        out = estimate_flow(model, a[0, :, :60, :120], b[0, :, :60, :120], iters=1)
    assert tuple(out.shape) == (2, 60, 120) and torch.isfinite(out).all()


def test_registered_model_evaluates_and_trains_through_the_merge() -> None:
    from spherekit.data import render_pair
    from spherekit.flow import TrainConfig, evaluate, train

    views = [Perspective(128, 90, R=view_rotation(yaw, 0)) for yaw in (0, 120, 240)]  # a band: no poles
    model = get_model("cubemap-raft", projection=views)
    pair = render_pair(64, 128, rotation=sk.rotation_z(0.05), texture_size=32)
    sample = {k: torch.from_numpy(np.asarray(pair[k], np.float32)) for k in ("image1", "image2", "flow")}
    metrics = evaluate(model, [sample], iters=1, image_scale=255.0, protocol="prior")
    assert math.isfinite(metrics.values["all"]["epe"])
    # the loss counts only the pixels some view sees
    outputs = model(sample["image1"][None] * 255, sample["image2"][None] * 255, iters=1)
    gt = sample["flow"][None]
    loss, _ = model.loss(outputs, gt)
    cover = model.coverage(64, 128)
    assert 0 < cover.sum() < 64 * 128
    changed = gt.clone()
    changed[:, :, ~cover] = 300.0
    assert torch.equal(model.loss(outputs, changed)[0], loss)
    before = {k: v.clone() for k, v in model.planar.state_dict().items()}
    train(model, [sample], TrainConfig(steps=1, iters=1, image_scale=255.0, lr=1e-3))
    changed_keys = [k for k, v in model.planar.state_dict().items() if not torch.equal(v, before[k])]
    assert any(k.startswith("update_block.") for k in changed_keys) and any(k.startswith("fnet.") for k in changed_keys)


def test_checkpoints_of_the_planar_network_load() -> None:
    model = small_cubemap_raft()
    torch.manual_seed(1)
    raft = RAFT(geometry="official")
    report = load_checkpoint(model, {"module." + k: v for k, v in raft.state_dict().items()})
    assert len(report.copied) == len(raft.state_dict()) and not report.missing and not report.unexpected
    for k, v in raft.state_dict().items():
        assert torch.equal(model.planar.state_dict()[k], v)
    other = small_cubemap_raft()
    report = load_checkpoint(other, model.state_dict())
    assert len(report.loaded) == len(model.state_dict()) and not report.missing
    with pytest.raises(KeyError, match="does not match"):
        load_checkpoint(other, {"fnet.conv1.weight": raft.state_dict()["fnet.conv1.weight"]})


def test_mixed_precision_reaches_the_planar_network() -> None:
    model = small_cubemap_raft(mixed_precision=True)
    assert model.mixed_precision and model.planar.mixed_precision
    model.mixed_precision = False
    assert not model.planar.mixed_precision


def test_flow_command_takes_the_model(tmp_path) -> None:
    from spherekit.cli import flow as infer

    pil = pytest.importorskip("PIL.Image")
    img = np.random.default_rng(0).integers(0, 255, (32, 64, 3), dtype=np.uint8)
    pil.fromarray(img).save(tmp_path / "a.png")
    pil.fromarray(np.roll(img, 1, axis=1)).save(tmp_path / "b.png")
    assert infer.main([str(tmp_path / "a.png"), str(tmp_path / "b.png"), str(tmp_path / "f.flo"), "--model",
                       "cubemap-raft", "--iters", "1", "--device", "cpu"]) == 0
    assert sk.read_flow(tmp_path / "f.flo").shape == (2, 32, 64)


# ---------------------------------------------------------------------------------------- the docs page
def test_docs_page_python_blocks_run(tmp_path) -> None:
    blocks = re.findall(r"```python\n(.*?)```", (DOCS / "planar-on-sphere.md").read_text(), re.S)
    assert blocks
    r = subprocess.run([sys.executable, "-c", "\n\n".join(blocks)], cwd=tmp_path, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]


@pytest.mark.parametrize("backend", ["numpy", "torch"])
@pytest.mark.parametrize("bad", [-0.5, math.nan, math.inf])
def test_negative_or_nonfinite_confidences_are_rejected(backend, bad) -> None:
    """Regression: one of four overlapping views at confidence -0.5 made flows 0.9 px wrong while marked valid."""
    projection = TangentImages(16, fov_deg=95)
    a = (np.random.default_rng(0).random((1, 3, H, W)) * 255).astype(np.float32)
    flows = RotationOracle(projection, rotations(1)).flows
    conf = np.ones((flows.shape[0], 16, 16), np.float32)
    conf[2, 5:9, 5:9] = bad
    wrap = torch.from_numpy if backend == "torch" else np.asarray
    with pytest.raises(ValueError, match=r"confidence must be finite and >= 0 .*got 16 value\(s\)"):
        planar_on_sphere(lambda x, y: (wrap(flows), wrap(conf)), wrap(a), wrap(a), projection)


@pytest.mark.parametrize("low", ["float16", "bfloat16"])
def test_low_precision_model_outputs_are_merged_in_float32(low) -> None:
    """Regression: a model returning float16/bfloat16 (mixed precision) failed inside torch."""
    projection = TangentImages(16, fov_deg=95)
    a = torch.rand(1, 3, H, W) * 255
    flows = torch.from_numpy(RotationOracle(projection, rotations(1)).flows)
    dtype = getattr(torch, low)
    conf = torch.rand(flows.shape[0], 16, 16, generator=torch.Generator().manual_seed(1))
    flow, valid = planar_on_sphere(lambda x, y: (flows.to(dtype), conf.to(dtype)), a, a, projection)
    # the same values, already raised to float32 by the model: the merge must be the same computation
    ref, ref_valid = planar_on_sphere(lambda x, y: (flows.to(dtype).float(), conf.to(dtype).float()), a, a, projection)
    assert flow.dtype == torch.float32
    assert torch.equal(flow, ref) and torch.equal(valid, ref_valid) and valid.any()
    numpy_flow, _ = planar_on_sphere(lambda x, y: flows.numpy().astype(np.float16), a.numpy(), a.numpy(), projection)
    numpy_ref, _ = planar_on_sphere(lambda x, y: flows.numpy().astype(np.float16).astype(np.float32), a.numpy(),
                                    a.numpy(), projection)
    assert numpy_flow.dtype == np.float32 and np.array_equal(numpy_flow, numpy_ref)


def test_an_empty_batch_is_a_clear_error() -> None:
    """Regression: a batch of 0 raised 'range() arg 3 must not be zero' from inside the view loop."""
    empty = np.zeros((0, 3, H, W), np.float32)
    with pytest.raises(ValueError, match="at least one image pair, got a batch of 0"):
        planar_on_sphere(lambda x, y: x[:, :2], empty, empty, Cubemap(16))


@pytest.mark.parametrize("projection", [Cubemap(8), TangentImages(16, fov_deg=95)], ids=["cubemap", "tangent"])
@pytest.mark.parametrize("dtype", [np.float16, np.float32])
def test_numpy_flows_come_back_in_float32_for_every_projection(projection, dtype) -> None:
    """Regression: numpy flows merged from cube faces came back float64 (the camera's float64 intrinsics)."""
    a = np.random.default_rng(0).random((1, 3, 16, 32), dtype=np.float32) * 255
    flow, valid = planar_on_sphere(lambda x, y: np.zeros((x.shape[0], 2, *x.shape[-2:]), dtype), a, a, projection)
    assert flow.dtype == np.float32 and valid.dtype == bool and not flow.any()
