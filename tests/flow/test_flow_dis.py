"""The weight-free DIS models: registry, shapes, accuracy on a rotation, the seam, NaN, train refusal, missing OpenCV."""

from __future__ import annotations

import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
cv2 = pytest.importorskip("cv2")

import spherekit as sk  # noqa: E402
from spherekit.data import render_pair  # noqa: E402
from spherekit.flow import (  # noqa: E402
    ERPDIS,
    DISPlanarModel,
    TanImgDIS,
    TrainConfig,
    estimate_flow,
    get_model,
    list_models,
    model_spec,
    train,
)
from spherekit.flow.models.dis import dis_grey, tangent_views_for  # noqa: E402
from spherekit.metrics import flow_metrics  # noqa: E402

H, W = 64, 128
#: the largest per-pair ratio of tanimg-dis's EPE to zero flow's, by region, over the 64 held-out pairs of
#: benchmarks/ablations.py at 128 x 256 with rotations of 3-8° (benchmarks/baselines_synthetic.py --size 128
#: --rotation 3 8; docs/baselines.md): the mean ratios are 0.07 / 0.05 / 0.055, the worst pair's these
WORST_RATIO = {"equator": 0.364, "poles": 0.481, "all": 0.408}


def _rendered(H: int, W: int, deg: tuple[float, float, float], translation: tuple[float, float, float]) -> dict:
    Q = np.asarray(sk.euler_to_matrix(np.array(deg), "zyx", frame="intrinsic", degrees=True))
    pair = render_pair(H, W, rotation=Q, translation=np.array(translation), seed=3)
    return {"image1": torch.from_numpy(pair["image1"]).float() * 255,
            "image2": torch.from_numpy(pair["image2"]).float() * 255, "flow": pair["flow"]}


@pytest.fixture(scope="module")
def rotation_pair() -> dict:
    """A rendered 64 x 128 pair of a 6° camera rotation about a tilted axis, exact flow."""
    return _rendered(H, W, (5.0, 3.0, 2.0), (0.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def moving_pair() -> dict:
    """A rendered 128 x 256 pair of a 5.4° rotation about a tilted axis and a 3 cm step (the measured regime)."""
    return _rendered(128, 256, (4.0, 3.0, 2.0), (0.02, 0.02, 0.01))


def test_registered_weight_free_and_spherical_only() -> None:
    assert {"tanimg-dis", "erp-dis"} <= set(list_models())
    for name, cls in (("tanimg-dis", TanImgDIS), ("erp-dis", ERPDIS)):
        spec = model_spec(name)
        assert spec.cls is cls and not spec.learned and not spec.dual_view and "preset" in spec.options
        model = get_model(name)
        assert list(model.parameters()) == [] and model.state_dict() == {}
        with pytest.raises(ValueError, match="only geometry='spherical'"):
            get_model(name, geometry="official")
        with pytest.raises(ValueError, match="preset must be one of"):
            get_model(name, preset="slow")
    assert model_spec("raft").learned


@pytest.mark.parametrize("name", ["tanimg-dis", "erp-dis"])
def test_shapes_and_dtypes(name: str, rotation_pair: dict) -> None:
    model = get_model(name)
    im1, im2 = rotation_pair["image1"], rotation_pair["image2"]
    flow = estimate_flow(model, im1[:, :60, :124], im2[:, :60, :124])      # any size: resized and back
    assert flow.shape == (2, 60, 124) and flow.dtype == torch.float32 and torch.isfinite(flow).all()
    out = model.forward_all(im1[None], im2[None])
    assert [tuple(f.shape) for f in out.flows_primitive] == [(1, 2, H, W)]
    assert [tuple(f.shape) for f in out.low_primitive] == [(1, 2, H // 8, W // 8)]
    low, up = model(im1[None], im2[None], test_mode=True)
    assert torch.equal(up, out.flows_primitive[0]) and torch.equal(low, out.low_primitive[0])
    du = out.flows_primitive[0][:, 0]
    assert bool(((du >= -W / 2) & (du < W / 2)).all())
    with pytest.raises(ValueError, match="init_flow"):
        model.forward_all(im1[None], im2[None], init_flow=torch.zeros(1, 2, H // 8, W // 8))


def test_planar_model_keeps_the_array_type() -> None:
    rng = np.random.default_rng(0)
    a = (rng.random((2, 3, 40, 48)) * 255).astype(np.float32)
    b = np.roll(a, 1, axis=-1)
    dis = DISPlanarModel("fast")
    f = dis(a, b)
    assert isinstance(f, np.ndarray) and f.shape == (2, 2, 40, 48) and f.dtype == np.float32
    ft = dis(torch.from_numpy(a), torch.from_numpy(b))
    assert isinstance(ft, torch.Tensor) and np.array_equal(ft.numpy(), f)   # the same OpenCV run
    grey = dis(a[:, :1], b[:, :1])
    assert grey.shape == (2, 2, 40, 48)
    with pytest.raises(ValueError, match=r"\(n, 1 or 3, h, w\)"):
        dis(a[:, :2], b[:, :2])
    with pytest.raises(TypeError, match="numpy arrays or torch tensors"):
        dis(a.tolist(), b.tolist())


def test_grey_is_opencvs_bt601_rule() -> None:
    """RGB → Y = 0.299 R + 0.587 G + 0.114 B of the clipped, rounded 8-bit channels (OpenCV's fixed point)."""
    rng = np.random.default_rng(1)
    rgb = rng.uniform(-20, 275, (1, 3, 16, 16)).astype(np.float32)
    u8 = np.round(np.clip(rgb, 0, 255))
    y = 0.299 * u8[0, 0] + 0.587 * u8[0, 1] + 0.114 * u8[0, 2]
    grey = dis_grey(rgb)[0].astype(np.float64)
    # OpenCV's 14-bit coefficients are off by < 2^-15 each: 3 · 255 · 2^-15 < 0.024 grey levels before rounding
    assert np.abs(grey - y).max() <= 0.5 + 0.024
    assert dis_grey(rgb[:, :1])[0].tolist() == u8[0, 0].astype(np.uint8).tolist()


def test_tanimg_dis_beats_zero_flow_on_a_rotation(moving_pair: dict) -> None:
    flow = estimate_flow(get_model("tanimg-dis"), moving_pair["image1"], moving_pair["image2"]).numpy()
    gt = moving_pair["flow"]
    ours, zero = flow_metrics(flow, gt, protocol="prior"), flow_metrics(np.zeros_like(gt), gt, protocol="prior")
    for region, worst in WORST_RATIO.items():
        assert ours[region]["epe"] < worst * zero[region]["epe"], (region, ours[region]["epe"], zero[region]["epe"])


def test_erp_dis_wraps_around_the_seam() -> None:
    """A pure yaw turn moves every column by 6 px: with the wrap the seam columns see it, without it they guess.

    Measured (OpenCV 5.1, medium): seam columns' mean error 0.0013 px wrapped, 0.087 px with `margin=0`.
    """
    rng = np.random.default_rng(2)
    im1 = torch.from_numpy(np.asarray(sk.resample(rng.random((3, 32, 64)), sk.ERP(32, 64), sk.ERP(H, W)),
                                      dtype=np.float32) * 255)
    im2 = im1.roll(6, -1)
    wrapped = estimate_flow(get_model("erp-dis"), im1, im2)
    cut = estimate_flow(get_model("erp-dis", margin=0), im1, im2)
    seam = np.r_[0:4, W - 4:W]
    err = lambda f: float((f[0, 8:-8][:, seam] - 6).abs().mean())  # noqa: E731
    assert err(wrapped) < err(cut) / 10


@pytest.mark.parametrize("name", ["tanimg-dis", "erp-dis"])
def test_nan_in_nan_out(name: str, rotation_pair: dict) -> None:
    im1, im2 = rotation_pair["image1"].clone(), rotation_pair["image2"]
    im1[1, 20, 40] = float("nan")
    flow = get_model(name).forward_all(im1[None], im2[None]).flows_primitive[0][0]
    bad = torch.isnan(flow).any(0)
    assert bool(bad[20, 40]) and torch.isnan(flow[:, 20, 40]).all()
    far = torch.ones_like(bad)
    far[14:27, 34:47] = False
    assert not bad[far].any()  # only around the NaN pixel (erp-dis: exactly it; tanimg-dis: its interpolation)
    if name == "erp-dis":
        assert int(bad.sum()) == 1


def test_tangent_views_follow_the_panorama() -> None:
    assert tangent_views_for(512).S == 150 and tangent_views_for(2048).S == 600 and tangent_views_for(64).S == 32
    assert tangent_views_for(512).num_tiles == 80


def test_train_refuses_weight_free_models(rotation_pair: dict) -> None:
    sample = {"image1": rotation_pair["image1"] / 255, "image2": rotation_pair["image2"] / 255,
              "flow": torch.from_numpy(rotation_pair["flow"])}
    with pytest.raises(ValueError, match="weight-free method .*nothing to train"):
        train(get_model("erp-dis"), [sample], TrainConfig(steps=1, iters=1))


@pytest.mark.parametrize("build", [lambda: get_model("tanimg-dis"), lambda: get_model("erp-dis"), DISPlanarModel])
def test_missing_opencv_names_the_extra(monkeypatch, build) -> None:
    monkeypatch.setitem(sys.modules, "cv2", None)  # `import cv2` raises ImportError, as when it is not installed
    with pytest.raises(ImportError) as info:
        build()
    assert 'pip install "spherekit[dis]"' in str(info.value) and "\n" not in str(info.value)
