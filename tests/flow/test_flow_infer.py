"""estimate_flow at arbitrary sizes and the ``spherekit flow`` entry point."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from spherekit.cli.flow import main
from spherekit.flow import RAFT, PriorRAFT
from spherekit.flow.inference import (
    estimate_flow,
    resize_erp,
    resize_flow,
    valid_size,
)
from spherekit.viz import flow_to_color


def test_valid_size() -> None:
    assert valid_size(100, 200, "spherical") == (104, 200)
    assert valid_size(30, 60, "spherical") == (64, 64)
    assert valid_size(100, 200, "official") == (128, 200)


def test_resize_round_trip_and_flow_scale() -> None:
    yy = torch.arange(40.0).view(1, 1, 40, 1).expand(1, 1, 40, 80)
    up = resize_erp(yy, (80, 160))
    assert up.shape == (1, 1, 80, 160)
    torch.testing.assert_close(up[0, 0, 1:-1, 3], (torch.arange(1.0, 79) + 0.5) / 2 - 0.5)
    flow = torch.ones(1, 2, 40, 80)
    torch.testing.assert_close(resize_flow(flow, (20, 40)), torch.full((1, 2, 20, 40), 0.5))


@pytest.mark.parametrize("cls", [PriorRAFT, RAFT])
def test_estimate_flow_any_size(cls) -> None:
    torch.manual_seed(0)
    model = cls().train()
    im1 = torch.rand(3, 60, 124) * 255
    im2 = im1.roll(1, -1)
    flow = estimate_flow(model, im1, im2, iters=1)
    assert flow.shape == (2, 60, 124) and torch.isfinite(flow).all()
    assert model.training  # restored
    if cls is PriorRAFT:
        a, b = estimate_flow(model, im1[None], im2[None], iters=1, orthogonal=True)
        assert a.shape == b.shape == (1, 2, 60, 124)
    else:
        with pytest.raises(ValueError, match="dual-view model"):
            estimate_flow(model, im1, im2, iters=1, orthogonal=True)


def test_main_writes_flow(tmp_path, capsys) -> None:
    pil = pytest.importorskip("PIL.Image")
    from spherekit.io import read_flow

    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (64, 128, 3), dtype=np.uint8)
    pil.fromarray(img).save(tmp_path / "a.png")
    pil.fromarray(np.roll(img, 2, axis=1)).save(tmp_path / "b.png")
    torch.manual_seed(0)
    torch.save({"module." + k: v for k, v in PriorRAFT().state_dict().items()}, tmp_path / "ckpt.pth")
    args = [str(tmp_path / "a.png"), str(tmp_path / "b.png"), str(tmp_path / "out.flo"),
            "--checkpoint", str(tmp_path / "ckpt.pth"), "--iters", "1", "--device", "cpu",
            "--orthogonal", str(tmp_path / "out_b.flo"), "--png", str(tmp_path / "out.png")]
    assert main(args) == 0
    assert read_flow(tmp_path / "out.flo").shape == (2, 64, 128)
    with pil.open(tmp_path / "out.png") as im:
        assert im.mode == "RGB"
        picture = np.moveaxis(np.asarray(im), -1, 0)
    # the colour coding with the colour wheel and its radius, as `spherekit viz --legend` draws it
    np.testing.assert_array_equal(picture, flow_to_color(read_flow(tmp_path / "out.flo"), legend=True))
    assert "saturated at" in capsys.readouterr().out
    assert read_flow(tmp_path / "out_b.flo").shape == (2, 64, 128)
    capsys.readouterr()
    assert main(args) == 2  # the outputs exist: refused, one line on stderr
    assert "already exists; pass --force to overwrite" in capsys.readouterr().err
    assert main([*args, "--force"]) == 0


def test_pad_erp_to_multiple_wraps_columns_and_crosses_poles() -> None:
    from spherekit.flow.inference import pad_erp_to_multiple

    img = torch.arange(2 * 5 * 6, dtype=torch.float32).reshape(1, 2, 5, 6)
    out, (top, left) = pad_erp_to_multiple(img, 8)
    assert out.shape == (1, 2, 8, 8) and (top, left) == (1, 1)
    torch.testing.assert_close(out[..., top:top + 5, left:left + 6], img)
    torch.testing.assert_close(out[..., top:top + 5, 0], img[..., :, 5])  # column -1 is column W-1
    torch.testing.assert_close(out[..., 0, left:left + 6], img[..., 0, :].roll(-3, dims=-1))  # across the pole


def test_estimate_flow_pad_fit_crops_to_input_size() -> None:
    torch.manual_seed(0)
    model = RAFT(geometry="official")
    im1 = torch.rand(3, 130, 250) * 255
    im2 = im1.roll(2, dims=-1)
    flow = estimate_flow(model, im1, im2, iters=1, fit="pad")
    assert flow.shape == (2, 130, 250) and torch.isfinite(flow).all()
    with pytest.raises(ValueError, match="fit must be one of"):
        estimate_flow(model, im1, im2, iters=1, fit="crop")


def test_flow_command_without_checkpoint_warns(tmp_path, capsys) -> None:
    from PIL import Image

    rng = np.random.default_rng(0)
    for name in ("a.png", "b.png"):
        Image.fromarray(rng.integers(0, 255, (64, 128, 3), dtype=np.uint8)).save(tmp_path / name)
    assert main([str(tmp_path / "a.png"), str(tmp_path / "b.png"), str(tmp_path / "f.flo"), "--model", "raft",
                 "--iters", "1", "--device", "cpu"]) == 0
    assert "random weights" in capsys.readouterr().err
    assert (tmp_path / "f.flo").exists()


@pytest.mark.parametrize("modes", [("RGB", "L"), ("L", "RGBA")])
def test_flow_command_rejects_a_colour_frame_with_a_grey_one(tmp_path, capsys, modes) -> None:
    from PIL import Image

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (64, 128, 3), dtype=np.uint8)
    for name, mode in zip(("a.png", "b.png"), modes, strict=True):
        Image.fromarray(rgb).convert(mode).save(tmp_path / name)
    code = main([str(tmp_path / "a.png"), str(tmp_path / "b.png"), str(tmp_path / "f.flo"), "--model", "raft",
                 "--iters", "1", "--device", "cpu"])
    lines = capsys.readouterr().err.strip().splitlines()
    shapes = {"RGB": "RGB 3x64x128", "RGBA": "RGB 3x64x128", "L": "grey 1x64x128"}
    assert code == 2 and len(lines) == 1, lines
    assert f"IMAGE1 is {shapes[modes[0]]} but IMAGE2 is {shapes[modes[1]]}" in lines[0]
    assert not (tmp_path / "f.flo").exists()


@pytest.mark.parametrize("size, warned", [((30, 76), True), ((32, 64), False)])
def test_flow_command_warns_about_frames_that_are_not_2_to_1(tmp_path, capsys, size, warned) -> None:
    from PIL import Image

    rng = np.random.default_rng(0)
    for name in ("a.png", "b.png"):
        Image.fromarray(rng.integers(0, 255, (*size, 3), dtype=np.uint8)).save(tmp_path / name)
    assert main([str(tmp_path / "a.png"), str(tmp_path / "b.png"), str(tmp_path / "f.flo"), "--model", "raft",
                 "--iters", "1", "--device", "cpu"]) == 0
    err = capsys.readouterr().err
    aspect = [line for line in err.splitlines() if "not 2:1" in line]
    assert len(aspect) == warned, err
    if warned:
        assert aspect[0].startswith("spherekit flow: warning:") and "30x76 (H x W)" in aspect[0]
    from spherekit.io import read_flow

    assert read_flow(tmp_path / "f.flo").shape == (2, *size)  # the flow still runs
