"""Every registered model through every entry point: `estimate_flow`, `evaluate`, `train` and their `--model` CLIs."""

from __future__ import annotations

import importlib
import json
import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytestmark = pytest.mark.usefixtures("small_planar_views")  # tanimg-raft and cubemap-raft on few small views

from spherekit.data import SyntheticPanoramaDataset
from spherekit.flow import (
    estimate_flow,
    get_model,
    list_models,
    load_checkpoint,
    model_spec,
)
from spherekit.flow.training import evaluation as evaluate_mod
from spherekit.flow.training import loop as train_mod
from spherekit.flow.training.loop import TrainConfig

cli_train = importlib.import_module("spherekit.cli.train")
cli_evaluate = importlib.import_module("spherekit.cli.evaluate")
cli_flow = importlib.import_module("spherekit.cli.flow")

#: the registered models with weights (the weight-free ones: tests/flow/test_flow_dis.py)
LEARNED = [name for name in list_models() if model_spec(name).learned]
DATA = ["--dataset", "synthetic", "--size", "64", "--device", "cpu"]


@pytest.fixture(scope="module")
def sample() -> dict:
    return SyntheticPanoramaDataset(1, size=(64, 128), image_scale=255.0, supersample=1, texture_size=32)[0]


@pytest.mark.parametrize("name", LEARNED)
def test_python_entry_points(name: str, sample: dict) -> None:
    torch.manual_seed(0)
    model = get_model(name)
    im1, im2 = sample["image1"], sample["image2"]
    flow = estimate_flow(model, im1[:, :60, :124], im2[:, :60, :124], iters=1)  # any size: resized and back
    assert flow.shape == (2, 60, 124) and torch.isfinite(flow).all()
    if model_spec(name).dual_view:
        flow_a, flow_b = estimate_flow(model, im1, im2, iters=1, orthogonal=True)
        assert flow_a.shape == flow_b.shape == (2, 64, 128)
    result = evaluate_mod.evaluate(model, [sample], iters=1, protocol="prior")
    assert math.isfinite(result["all"]["epe"]) and math.isfinite(result["poles"]["sepe"])
    before = {k: v.clone() for k, v in model.state_dict().items()}
    steps: list[float] = []
    train_mod.train(model, [sample], TrainConfig(steps=1, iters=1, lr=1e-4, freeze_bn=False),
          callback=lambda step, m: steps.append(m["loss"]))
    assert len(steps) == 1 and math.isfinite(steps[0]) and steps[0] > 0
    assert any(not torch.equal(before[k], v) for k, v in model.state_dict().items() if v.is_floating_point())


@pytest.mark.parametrize("name", LEARNED)
def test_command_lines(tmp_path, name: str) -> None:
    ckpt = tmp_path / "ck"
    assert cli_train.main([*DATA, "--model", name, "--steps", "1", "--iters", "1", "--batch-size", "1",
                           "--num-workers", "0", "--threads", "1", "--synthetic-length", "2", "--no-freeze-bn",
                           "--save-dir", str(ckpt)]) == 0
    final = ckpt / "final.pth"
    assert len(load_checkpoint(get_model(name), final).loaded) == len(get_model(name).state_dict())
    out = tmp_path / "metrics.json"
    assert cli_evaluate.main([*DATA, "--model", name, "--checkpoint", str(final), "--synthetic-length", "1",
                              "--iters", "1", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert math.isfinite(report["primitive"]["values"]["all"]["epe"])
    pil = pytest.importorskip("PIL.Image")
    img = np.random.default_rng(0).integers(0, 255, (64, 128, 3), dtype=np.uint8)
    pil.fromarray(img).save(tmp_path / "a.png")
    pil.fromarray(np.roll(img, 2, axis=1)).save(tmp_path / "b.png")
    flo = tmp_path / "f.flo"
    assert cli_flow.main([str(tmp_path / "a.png"), str(tmp_path / "b.png"), str(flo), "--model", name,
                           "--checkpoint", str(final), "--iters", "1", "--device", "cpu"]) == 0
    from spherekit.io import read_flow

    written = read_flow(flo)
    assert written.shape == (2, 64, 128) and np.isfinite(written).all()


def test_importing_an_entry_point_submodule_keeps_the_public_functions() -> None:
    """Regression: importing an entry-point module first once made `from spherekit.flow import evaluate` return the
    module; no module shares its function's name now, and the command modules live in `spherekit.cli`."""
    import subprocess
    import sys

    code = ("import importlib, inspect\n"
            "mods = [importlib.import_module(m) for m in ('spherekit.cli.evaluate', 'spherekit.cli.train',\n"
            "        'spherekit.flow.training.evaluation', 'spherekit.flow.training.loop')]\n"
            "from spherekit.flow import TrainConfig, evaluate, train\n"
            "import spherekit.flow as f\n"
            "assert inspect.isfunction(evaluate) and inspect.isfunction(train) and inspect.isclass(TrainConfig)\n"
            "assert f.evaluate is mods[2].evaluate and f.train is mods[3].train\n"
            "assert mods[1].train is train and mods[0].evaluate is evaluate\n")
    r = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
