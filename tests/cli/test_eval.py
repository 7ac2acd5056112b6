"""``spherekit eval``: tables by region in protocol units, per-image CSV, pairing by name, errors."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from spherekit.io import write_flow
from spherekit.metrics import FlowMetricAccumulator

from .helpers import assert_user_error, rotation_flow_field, run_cli

H, W = 16, 32


def _dataset(tmp_path, n=3, ext_pred=".flo", ext_gt=".flo"):
    pred_dir, gt_dir = tmp_path / "pred", tmp_path / "gt"
    rng = np.random.default_rng(0)
    preds, gts = [], []
    for i in range(n):
        gt = rotation_flow_field(H, W, (3.0 * i + 2.0, 1.0, 0.0))
        pred = (gt + rng.normal(0, 0.3 * (i + 1), gt.shape)).astype(np.float32)
        sub = "seq" if i == 2 else ""
        (pred_dir / sub).mkdir(parents=True, exist_ok=True)
        (gt_dir / sub).mkdir(parents=True, exist_ok=True)
        write_flow(pred_dir / sub / f"{i:04d}{ext_pred}", pred)
        write_flow(gt_dir / sub / f"{i:04d}{ext_gt}", gt)
        preds.append(pred)
        gts.append(gt)
    return pred_dir, gt_dir, np.stack(preds), np.stack(gts)


@pytest.mark.parametrize("protocol", ["prior", "mpf", "tanimg"])
def test_table_matches_the_metrics_module(tmp_path, capsys, protocol):
    pred_dir, gt_dir, preds, gts = _dataset(tmp_path)
    code, out, err = run_cli(capsys, "eval", pred_dir, gt_dir, "--protocol", protocol)
    assert code == 0, err
    acc = FlowMetricAccumulator(protocol)
    acc.update(preds, gts)
    ref = acc.compute()
    assert f"sepe ({ref.protocol.unit})" in out and "epe (px)" in out
    lines = out.splitlines()
    for region, values in ref.values.items():
        row = next(line for line in lines if line.startswith(region + " "))
        assert f"{values['epe']:.4f}" in row and f"{values['sepe']:.4f}" in row
    if protocol == "prior":
        assert {"all", "equator", "poles"} <= set(ref.values)


@pytest.mark.parametrize("protocol", ["spherekit", "default"])
def test_every_protocol_of_the_metrics_module(tmp_path, capsys, protocol):
    from spherekit.metrics import PROTOCOLS

    assert protocol in PROTOCOLS
    pred_dir, gt_dir, preds, gts = _dataset(tmp_path)
    code, out, err = run_cli(capsys, "eval", pred_dir, gt_dir, "--protocol", protocol)
    assert code == 0, err
    acc = FlowMetricAccumulator(protocol)
    acc.update(preds, gts)
    row = next(line for line in out.splitlines() if line.startswith("all "))
    assert f"{acc.compute().values['all']['sepe']:.4f}" in row


def test_two_flow_files(tmp_path, capsys):
    pred_dir, gt_dir, preds, gts = _dataset(tmp_path)
    code, out, err = run_cli(capsys, "eval", pred_dir / "0001.flo", gt_dir / "0001.flo", "--protocol", "spherekit",
                             "--csv", tmp_path / "one.csv")
    assert code == 0, err
    acc = FlowMetricAccumulator("spherekit")
    acc.update(preds[1:2], gts[1:2])
    values = acc.compute().values
    row = next(line for line in out.splitlines() if line.startswith("all "))
    assert f"{values['all']['epe']:.4f}" in row and f"{values['all']['sepe']:.4f}" in row
    rows = list(csv.DictReader((tmp_path / "one.csv").open()))
    assert {r["image"] for r in rows} == {"0001"}
    code, _, err = run_cli(capsys, "eval", pred_dir / "0001.flo", gt_dir)
    assert_user_error(code, err, "PRED and GT must be two flow files or two folders", "GT", "is a folder")
    (tmp_path / "notes.txt").write_text("x")
    code, _, err = run_cli(capsys, "eval", tmp_path / "notes.txt", gt_dir / "0001.flo")
    assert_user_error(code, err, "PRED", "notes.txt")


def test_csv_per_image_and_mixed_formats(tmp_path, capsys):
    pred_dir, gt_dir, preds, gts = _dataset(tmp_path, ext_pred=".npy", ext_gt=".pfm")
    csv_path = tmp_path / "rows.csv"
    code, out, err = run_cli(capsys, "eval", pred_dir, gt_dir, "--csv", csv_path)
    assert code == 0, err
    with open(csv_path) as f:
        rows = list(csv.DictReader(f))
    assert {r["image"] for r in rows} == {"0000", "0001", "seq/0002"}
    assert {r["region"] for r in rows} >= {"all", "equator", "poles"}
    for i, name in enumerate(["0000", "0001", "seq/0002"]):
        row = next(r for r in rows if r["image"] == name and r["region"] == "all")
        assert abs(float(row["epe_px"]) - float(np.hypot(*(preds[i] - gts[i])).mean())) < 1e-5
        assert int(row["pixels"]) == H * W
    assert "sepe_mrad" in rows[0]
    # --force protects the CSV
    code, _, err = run_cli(capsys, "eval", pred_dir, gt_dir, "--csv", csv_path)
    assert_user_error(code, err, "already exists", "--force")
    assert run_cli(capsys, "eval", pred_dir, gt_dir, "--csv", csv_path, "--force")[0] == 0


def test_invalid_ground_truth_pixels_are_excluded(tmp_path, capsys):
    from spherekit.io import write_kitti_flow

    gt = rotation_flow_field(H, W)
    valid = np.ones((H, W), bool)
    valid[:4] = False
    pred = gt.copy()
    pred[:, :4] += 50.0  # wrong only where the ground truth is invalid
    (tmp_path / "p").mkdir()
    (tmp_path / "g").mkdir()
    write_flow(tmp_path / "p" / "a.flo", pred)
    write_kitti_flow(tmp_path / "g" / "a.png", gt, valid)
    code, out, err = run_cli(capsys, "eval", tmp_path / "p", tmp_path / "g", "--protocol", "tanimg")
    assert code == 0, err
    row = next(line for line in out.splitlines() if line.startswith("all "))
    assert float(row.split()[1]) < 0.02  # KITTI PNG rounding (1/64 px), not 50 px


def test_sets_that_differ(tmp_path, capsys):
    pred_dir, gt_dir, _, _ = _dataset(tmp_path)
    (pred_dir / "0001.flo").unlink()
    write_flow(pred_dir / "extra.flo", np.zeros((2, H, W), np.float32))
    code, _, err = run_cli(capsys, "eval", pred_dir, gt_dir)
    assert_user_error(code, err, "different flows", "'0001'", "'extra'")


@pytest.mark.parametrize("case, fragment", [
    ("missing", "PRED not found"),
    ("file", "PRED and GT must be two flow files or two folders"),
    ("empty", "no flow files"),
    ("duplicate", "two flows named '0000'"),
    ("size", "0000: the prediction is 8x16"),
    ("corrupt", "0000.flo"),
    ("nan", "non-finite"),
])
def test_errors(tmp_path, capsys, case, fragment):
    pred_dir, gt_dir, _, _ = _dataset(tmp_path, n=2)
    if case == "missing":
        pred_dir = tmp_path / "nowhere"
    elif case == "file":
        pred_dir = pred_dir / "0000.flo"
    elif case == "empty":
        for p in pred_dir.iterdir():
            p.unlink()
    elif case == "duplicate":
        write_flow(pred_dir / "0000.npy", np.zeros((2, H, W), np.float32))
    elif case == "size":
        write_flow(pred_dir / "0000.flo", np.zeros((2, 8, 16), np.float32))
    elif case == "corrupt":
        (pred_dir / "0000.flo").write_bytes(b"PIEH")
    elif case == "nan":
        f = np.zeros((2, H, W), np.float32)
        f[0, 3, 3] = np.nan
        write_flow(pred_dir / "0000.flo", f)
    code, _, err = run_cli(capsys, "eval", pred_dir, gt_dir)
    assert_user_error(code, err, fragment)


def test_unknown_protocol(tmp_path, capsys):
    pred_dir, gt_dir, _, _ = _dataset(tmp_path, n=1)
    code, _, err = run_cli(capsys, "eval", pred_dir, gt_dir, "--protocol", "kitti")
    assert_user_error(code, err, "invalid choice")


def test_regions_default_adds_equator_and_poles(tmp_path, capsys):
    pred_dir, gt_dir, preds, gts = _dataset(tmp_path, n=2)
    code, out, err = run_cli(capsys, "eval", pred_dir, gt_dir, "--protocol", "mpf")
    assert code == 0, err
    rows = [line.split()[0] for line in out.splitlines()[2:]]
    assert rows == ["all", "equator", "poles"]
    code, out, err = run_cli(capsys, "eval", pred_dir, gt_dir, "--protocol", "tanimg", "--regions", "poles,all")
    assert code == 0, err
    assert [line.split()[0] for line in out.splitlines()[2:]] == ["poles", "all"]
    acc = FlowMetricAccumulator("tanimg", regions=("poles",))
    acc.update(preds, gts)
    assert f"{acc.compute()['poles']['sepe']:.4f}" in out.splitlines()[2]


@pytest.mark.parametrize("regions", ["north", "all,all", ","])
def test_bad_regions(tmp_path, capsys, regions):
    pred_dir, gt_dir, _, _ = _dataset(tmp_path, n=1)
    code, _, err = run_cli(capsys, "eval", pred_dir, gt_dir, "--regions", regions)
    assert_user_error(code, err, "--regions must be")
