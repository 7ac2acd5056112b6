"""benchmarks/ablations.py: the plan, resumable jobs, refusals, the report's tables (a tiny run)."""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "ablations.py"


@pytest.fixture(scope="module")
def ablations():
    name = "benchmarks_ablations"
    spec = importlib.util.spec_from_file_location(name, SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses resolve their annotations through sys.modules
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        del sys.modules[name]


TINY = ["--models", "raft", "prior-raft", "--tables", "1", "3", "4", "--seeds", "0", "--steps", "2",
        "--save-every", "1", "--train-iters", "1", "--eval-iters", "1", "2", "--eval-pairs", "1",
        "--timing-repeats", "1", "--texture-size", "32"]


def test_plan_covers_the_tables(ablations) -> None:
    plan = ablations.build_plan(["raft", "prior-raft", "gma", "prior-gma"], 64, [0, 1], ablations.TABLES)
    ids = [j.id for j in plan]
    assert len(ids) == len(set(ids))
    assert ids[:4] == ["raft-spherical-64x128-s0", "prior-raft-spherical-x90-64x128-s0",
                       "gma-spherical-64x128-s0", "prior-gma-spherical-x90-64x128-s0"]
    assert {"prior-raft-spherical-x45-64x128-s0", "prior-raft-spherical-y90-64x128-s0"} <= set(ids)
    assert not any(i.startswith("prior-raft-spherical-x45") and i.endswith("s1") for i in ids)  # views: one seed
    t5 = [j for j in plan if j.height == 128]  # the official geometry needs 128 rows
    assert [(j.geometry, j.seed) for j in t5] == [("official", 0), ("spherical", 0), ("official", 1), ("spherical", 1)]
    assert ids[-4:] == [j.id for j in t5]
    assert [j.id for j in ablations.build_plan(["raft"], 128, [0], ["5"])] == [
        "prior-raft-official-x90-128x256-s0", "prior-raft-spherical-x90-128x256-s0"]
    with pytest.raises(ValueError, match="unknown model 'no-such-model'"):
        ablations.build_plan(["no-such-model"], 64, [0], ["1"])
    assert ablations.default_models()[:3] == ["cubemap-raft", "gma", "prior-gma"]  # planar model, then its PriOr version


def test_tiny_run_resumes_skips_refuses_and_reports(tmp_path, ablations, capsys) -> None:
    res = tmp_path / "res"
    args = ["--results", str(res), *TINY]
    assert ablations.main([*args, "--stop-after", "1", "--no-timing"]) == 0
    jobs = ["raft-spherical-64x128-s0", "prior-raft-spherical-x90-64x128-s0", "prior-raft-spherical-x45-64x128-s0",
            "prior-raft-spherical-y90-64x128-s0"]
    for job in jobs:
        assert (res / job / "state.pth").exists() and not (res / job / "metrics.json").exists()
    capsys.readouterr()
    assert ablations.main([*args, "--plan"]) == 0
    assert capsys.readouterr().out.split() == [w for j in jobs for w in (j, "step", "1")]
    assert ablations.main(args) == 0  # resumes every job at step 2, evaluates, times
    for job in jobs:
        d = res / job
        rows = list(csv.DictReader((d / "train.csv").open()))
        assert [int(r["step"]) for r in rows] == [1, 2]
        result = json.loads((d / "metrics.json").read_text())
        assert result["id"] == job and result["train"]["steps"] == 2 and result["protocol"] == "prior"
        assert set(result["eval"]) == {"1", "2"}
        assert set(result["eval"]["1"]) >= {"all", "equator", "poles"}
        assert result["eval"]["2"]["poles"]["sepe"] > 0
        assert (d / "final.pth").exists() and not (d / "state.pth").exists()
        assert not (d / "1.pth").exists() and not (d / "2.pth").exists()  # no per-step snapshots
    timing = json.loads((res / "timing.json").read_text())["times_ms"]
    assert set(timing) == {"raft|spherical|64", "prior-raft|spherical|64"} and set(timing["raft|spherical|64"]) == {"1", "2"}
    stamp = (res / jobs[0] / "metrics.json").stat().st_mtime_ns
    capsys.readouterr()
    assert ablations.main(args) == 0
    assert "raft-spherical-64x128-s0: skipped" in capsys.readouterr().out
    assert (res / jobs[0] / "metrics.json").stat().st_mtime_ns == stamp  # nothing overwritten
    with pytest.raises(ValueError, match="another configuration.*--force"):
        ablations.main([*args, "--steps", "3"])
    assert ablations.main([*args, "--report"]) == 0
    text = capsys.readouterr().out
    assert "## Table 1" in text and "## Table 3" in text and "## Table 4" in text and "## Table 5" not in text
    assert "| prior-raft | 1 |" in text and "| x45 | 1 |" in text
    settings = ablations.Settings(eval_pairs=1, texture_size=32)
    zero = ablations.zero_flow_scores(64, settings)  # no motion predicted on the same held-out pair
    assert zero["all"]["epe"] > 0 and zero["poles"]["sepe"] > 0
    assert f"| zero flow (reference) | — | {zero['equator']['epe']:.2f} | {zero['poles']['epe']:.2f} |" in text
    assert ablations.main([*args, "--steps", "3", "--force", "--jobs", jobs[0], "--stop-after", "1"]) == 0
    assert not (res / jobs[0] / "metrics.json").exists()  # started again
    assert json.loads((res / jobs[0] / "config.json").read_text())["settings"]["steps"] == 3


def _result(model: str, geometry: str, view: str | None, height: int, seed: int, epe: float) -> dict:
    regions = {r: {"epe": epe * k, "sepe": 10 * epe * k} for r, k in (("all", 1.0), ("equator", 0.5), ("poles", 2.0))}
    return {"job": {"model": model, "geometry": geometry, "view": view, "height": height, "seed": seed},
            "settings": {"steps": 5, "batch_size": 1, "lr": 1e-3, "train_iters": 12, "eval_iters": [12, 4],
                         "eval_pairs": 3},
            "eval_seed": 1, "eval": {"12": regions, "4": regions}}


def test_report_means_spreads_and_changes(tmp_path, ablations) -> None:
    runs = [("raft", "spherical", None, 64, 0, 2.0), ("raft", "spherical", None, 64, 1, 3.0),
            ("prior-raft", "spherical", "x90", 64, 0, 2.0), ("prior-raft", "spherical", "x90", 64, 1, 2.0),
            ("prior-raft", "official", "x90", 128, 0, 4.0), ("prior-raft", "spherical", "x90", 128, 0, 3.0)]
    for run in runs:
        d = tmp_path / "-".join(map(str, run))
        d.mkdir()
        (d / "metrics.json").write_text(json.dumps(_result(*run)))
    (tmp_path / "timing.json").write_text(json.dumps({
        "times_ms": {"raft|spherical|64": {"12": 100.0, "4": 40.0}, "prior-raft|official|128": {"12": 900.0}},
        "repeats": 3, "device": "cpu", "threads": 1, "load": "quiet"}))
    text = ablations.report(tmp_path, [ablations.Job("gma", "spherical", None, 64, 0)])
    assert "| raft | 2 | 1.25 ± 0.25 | 5.00 ± 1.00 | 2.50 ± 0.50 | 12.5 ± 2.5 | 50.0 ± 10.0 | 25.0 ± 5.0 |" in text
    assert "| prior-raft | 12 | 2 | 2.00 ± 0.00 | -20 % | 20.0 ± 0.0 | — |" in text
    assert "| raft | 4 | 2 | 2.50 ± 0.50 | — | 25.0 ± 5.0 | 40 |" in text
    assert "| official | 12 | 1 | 2.00 | 8.00 | 4.00 | 20.0 | 80.0 | 40.0 | 900 |" in text
    assert "## Table 1: EPE and SEPE by region (64x128" in text and "(128x256, 12" not in text
    assert "Not finished (1): gma-spherical-64x128-s0" in text


def test_planar_models_get_views_that_fit_small_jobs(ablations) -> None:
    from spherekit.projections import Cubemap, TangentImages

    tan, cube = ablations.planar_projection("tanimg-raft", 64), ablations.planar_projection("cubemap-raft", 64)
    assert isinstance(tan, TangentImages) and (tan.num_tiles, tan.S) == (20, 128)
    assert isinstance(cube, Cubemap) and cube.S == 128
    assert ablations.planar_projection("raft", 64) is None and ablations.planar_projection("prior-raft", 64) is None
    assert ablations.planar_projection("tanimg-raft", ablations.PLANAR_DEFAULT_FROM) is None  # the registered views
    job = ablations.Job("cubemap-raft", "spherical", None, 64, 0)
    model = ablations.build_model(job)
    assert model.views == cube
    config = ablations._config(job, ablations.Settings())
    assert config["projection"] == repr(cube) and "projection" not in ablations._config(
        ablations.Job("raft", "spherical", None, 64, 0), ablations.Settings())
