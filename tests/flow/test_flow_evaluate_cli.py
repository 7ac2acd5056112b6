"""``spherekit evaluate`` and the library `evaluate`: synthetic dataset, per-image CSV, per-image metrics that pool."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from spherekit.cli.evaluate import main
from spherekit.errors import InputError
from spherekit.flow import PriorRAFT
from spherekit.flow.training.evaluation import build_dataset, evaluate


def test_main_synthetic_writes_per_image_csv(tmp_path) -> None:
    torch.manual_seed(0)
    torch.save(PriorRAFT().state_dict(), tmp_path / "ckpt.pth")
    out_csv, out_json = tmp_path / "per_image.csv", tmp_path / "metrics.json"
    args = ["--checkpoint", str(tmp_path / "ckpt.pth"), "--dataset", "synthetic", "--size", "64",
            "--synthetic-length", "2", "--iters", "1", "--device", "cpu", "--csv", str(out_csv),
            "--json", str(out_json)]
    assert main(args) == 0
    rows = list(csv.DictReader(out_csv.open()))
    assert [r["image"] for r in rows[::4]] == ["0", "1"]
    assert [r["region"] for r in rows[:4]] == ["all", "equator", "poles", "center"]
    assert {"epe_px", "sepe_mrad"} <= set(rows[0])
    assert all(math.isfinite(float(r["epe_px"])) for r in rows)
    summary = json.loads(out_json.read_text())["primitive"]["values"]
    # PriOr protocol: SEPE is the mean of per-image means, EPE pooled over pixels (equal counts here)
    for region in ("all", "equator", "poles"):
        mine = [r for r in rows if r["region"] == region]
        # the CSV holds 6 significant digits (csv_number): each value within half a unit of the 6th, 5e-6 relative
        assert np.mean([float(r["sepe_mrad"]) for r in mine]) == pytest.approx(summary[region]["sepe"], rel=5e-6)
        assert np.mean([float(r["epe_px"]) for r in mine]) == pytest.approx(summary[region]["epe"], rel=5e-6)
    assert main(args) == 2  # the --csv and --json files exist: refused without --force


def test_per_image_list_and_errors(capsys) -> None:
    ds = build_dataset("synthetic", None, "test", None, size=64, length=3, seed=1)
    per: list = []
    torch.manual_seed(0)
    res = evaluate(PriorRAFT(), ds, iters=1, protocol="spherekit", per_image=per, limit=2)
    assert len(per) == 2 and res.counts["all"]["images"] == 2
    assert per[0]["all"]["epe"] != per[1]["all"]["epe"]
    with pytest.raises(ValueError, match="root"):
        build_dataset("mpf", None, "test", None)
    assert main(["--checkpoint", "x.pth", "--dataset", "mpf"]) == 2
    assert "--root is required for --dataset mpf" in capsys.readouterr().err


def test_build_dataset_takes_any_registered_dataset(tmp_path) -> None:
    """`build_dataset` goes through the dataset registry: a registered file dataset gets root/split/scene."""
    from spherekit.data import register_dataset

    seen: dict = {}

    @register_dataset("test-build-files", description="a file dataset of the tests")
    def files(root, split="train", *, image_scale=1.0, scene="default"):
        seen.update(root=root, split=split, image_scale=image_scale, scene=scene)
        return [root]

    assert build_dataset("test-build-files", str(tmp_path), "test", None) == [str(tmp_path)]
    assert seen == {"root": str(tmp_path), "split": "test", "image_scale": 255.0, "scene": "default"}
    build_dataset("test-build-files", str(tmp_path), "test", "kitchen")
    assert seen["scene"] == "kitchen"
    with pytest.raises(InputError, match="takes no orthogonal option"):
        build_dataset("test-build-files", str(tmp_path), "test", None, orthogonal=True)
    with pytest.raises(InputError, match="registered datasets: .*synthetic"):
        build_dataset("no-such-dataset", None, "test", None)


def test_a_synthetic_dataset_refuses_a_root(tmp_path, capsys) -> None:
    assert main(["--checkpoint", "x.pth", "--dataset", "synthetic", "--root", str(tmp_path)]) == 2
    assert "--dataset synthetic reads no files, so it takes no --root" in capsys.readouterr().err
