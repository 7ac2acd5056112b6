"""PriOr-Flow's ablations (the paper's Tables 1-5) on synthetic panoramas with exact ground truth.

Run (see docs/ablations.md for the regime, the criteria and the full commands):

    python benchmarks/ablations.py --results RESULTS --plan        # the jobs and their state
    python benchmarks/ablations.py --results RESULTS --measure 3   # seconds per step -> the plan's cost
    python benchmarks/ablations.py --results RESULTS               # run every pending job (a worker)
    python benchmarks/ablations.py --results RESULTS --report      # the tables (Markdown) from the JSONs

Every job trains a registered model (or a paper variant of one: `VARIANTS`) from scratch
on the same `spherekit.data.SyntheticPanoramaDataset` stream (a new rendered scene per
step, exact flow; camera rotation about a uniformly random axis and a small translation,
`--rotation`, `--translation`), with the same budget, schedule (one-cycle, warm-up and
linear annealing to zero within `--steps`) and iteration count, and is scored on the same
held-out pairs with the PriOr-Flow protocol (`protocol="prior"`: EPE in px pooled over
pixels, SEPE in mrad as the mean of per-image means, Equator / Poles split at 45°), by
the paper's two regions and by five latitude bands, keeping every image's errors for
paired tests. The tables (`--tables`):

* `1` (paper Table 1): RAFT / Ortho + DCCL (`prior-raft`, `oddc=False`) / PriOr-RAFT, by region;
* `5` (paper Table 5): RAFT and PriOr-RAFT at 3, 4, 8, 12 and 16 iterations (the Table 1 weights);
* `2` (paper Table 2): ODDC's confidence, none / distortion map / warp & group-wise;
* `matched`: RAFT trained for as long (wall time) as PriOr-RAFT, to ask "is it just compute?";
* `4` (paper Table 4): PriOr-RAFT with the second views x90 / x45 / y90;
* `3` (paper Table 3): RAFT, GMA, SKFlow and their PriOr versions at 4 and 12 iterations;
* `geometry`, `models` (spherekit's own): PriOr-RAFT in the official vs spherical geometry;
  the planar-on-sphere models.

Each job writes `RESULTS/<job>/`: `config.json` (what it runs), `train.csv` (every step),
`state.pth` (training state, refreshed every `--save-every` steps, removed at the end),
`final.pth` (the trained weights) and `metrics.json` (the result, with per-image errors).
A job with a `metrics.json` is skipped, an interrupted one resumes from `state.pth` on the
same data, a running one is skipped by other workers (an `flock` on `RESULTS/<job>/lock`),
and a changed configuration is refused: `--force` starts the selected jobs again.
`--rescore` scores finished jobs again from their `final.pth`.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import os
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import load_note, set_threads

#: the tables in running order: the paper's Tables 1 and 5 first (shared weights), then 2, the
#: time-matched RAFT, 4 and 3, then spherekit's own comparisons
TABLES = ("1", "5", "2", "matched", "4", "3", "geometry", "models")
#: seed of the held-out pairs (the training stream of seed `s` uses `TRAIN_SEED + s`)
EVAL_SEED = 54321
TRAIN_SEED = 1000
#: latitude bands (degrees, |latitude|) of the per-band errors
BANDS = ((0, 30), (30, 45), (45, 60), (60, 75), (75, 90))
REGIONS = ("equator", "poles", "all")
RESULT = "metrics.json"
#: the paper variants of a registered model: constructor options (`""`: the registered default)
VARIANTS: dict[str, dict[str, Any]] = {
    "": {},
    "ortho-dccl": {"oddc": False},
    "conf-none": {"confidence": "none"},
    "conf-distortion": {"confidence": "distortion"},
    "x45": {"view": "x45"},
    "y90": {"view": "y90"},
    "time-matched": {},
}
#: iteration counts of Table 5 and Table 3 (each job is also scored at `--train-iters`)
TABLE5_ITERS = (3, 4, 8, 12, 16)
TABLE3_ITERS = (4, 12)
TABLE3_MODELS = ("raft", "prior-raft", "gma", "prior-gma", "skflow", "prior-skflow")


# ---------------------------------------------------------------------------------------- the jobs
@dataclass(frozen=True)
class Job:
    """One training run: a registered model and variant, a geometry, an ERP height, a seed."""

    model: str
    variant: str = ""
    geometry: str = "spherical"
    height: int = 64
    seed: int = 0

    @property
    def width(self) -> int:
        return 2 * self.height

    @property
    def id(self) -> str:
        variant = f"-{self.variant}" if self.variant else ""
        return f"{self.model}{variant}-{self.geometry}-{self.height}x{self.width}-s{self.seed}"

    @property
    def options(self) -> dict[str, Any]:
        return dict(VARIANTS[self.variant])

    def eval_iters(self, train_iters: int) -> tuple[int, ...]:
        """The iteration counts this job is scored at (its tables' and `train_iters`)."""
        its = {train_iters}
        if self.variant == "" and self.geometry == "spherical":
            if self.model in ("raft", "prior-raft"):
                its |= set(TABLE5_ITERS)
            if self.model in TABLE3_MODELS:
                its |= set(TABLE3_ITERS)
        return tuple(sorted(its))


@dataclass(frozen=True)
class Settings:
    """What every job of a run shares (recorded in `config.json`; a job resumes only with the same).

    The regime of docs/ablations.md, fixed before the runs: 1,200 steps of batch 1 at 64x128,
    AdamW with RAFT's from-scratch recipe (peak lr 4e-4, weight decay 1e-4), 5 % warm-up and
    linear annealing to zero at the last step, 4 iterations in training and scoring, rotations
    of 10-25 degrees about a random axis and translations up to 5 cm, 64 held-out pairs.
    """

    steps: int = 1200
    lr: float = 4e-4
    weight_decay: float = 1e-4
    batch_size: int = 1
    train_iters: int = 4
    eval_pairs: int = 64
    texture_size: int = 64
    supersample: int = 1
    save_every: int = 100
    rotation: tuple[float, float] = (10.0, 25.0)
    translation: tuple[float, float] = (0.0, 0.05)
    scene: str = "mixed"


def _registered(name: str) -> Any:
    from spherekit.flow import model_spec

    return model_spec(name)  # ValueError naming the registered models


def build_plan(tables: Sequence[str], seeds: Sequence[int], height: int) -> list[Job]:
    """The jobs of `tables`, in running order (each table's seeds before the next table), no duplicates."""
    from spherekit.flow import list_models

    jobs: list[Job] = []
    for t in TABLES:
        if t not in tables:
            continue
        for s in seeds:
            if t in ("1", "5"):
                jobs += [Job("raft", "", "spherical", height, s), Job("prior-raft", "", "spherical", height, s)]
                if t == "1":
                    jobs.append(Job("prior-raft", "ortho-dccl", "spherical", height, s))
            elif t == "2":
                jobs += [Job("prior-raft", v, "spherical", height, s) for v in ("conf-none", "conf-distortion")]
                jobs.append(Job("prior-raft", "", "spherical", height, s))
            elif t == "matched":
                jobs.append(Job("raft", "time-matched", "spherical", height, s))
            elif t == "4":
                jobs += [Job("prior-raft", v, "spherical", height, s) for v in ("", "x45", "y90")]
            elif t == "3":
                jobs += [Job(m, "", "spherical", height, s) for m in TABLE3_MODELS]
            elif t == "geometry":
                h5 = max(height, 128)
                jobs += [Job("prior-raft", "", g, h5, s) for g in ("official", "spherical")]
            elif t == "models":
                jobs += [Job(m, "", "spherical", height, s) for m in sorted(list_models())]
    for j in jobs:
        _registered(j.model)
    return list(dict.fromkeys(jobs))


# ---------------------------------------------------------------------------------------- files
def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj, indent=2))
    os.replace(tmp, path)


@contextlib.contextmanager
def claim(lock: Path) -> Iterator[bool]:
    """Hold the file `lock` (an exclusive `flock`, released when the process ends); yields whether it was free."""
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a+") as f:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: one worker at a time
            yield True
            return
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        f.truncate(0)
        f.write(f"{os.getpid()}\n")
        f.flush()
        try:
            yield True
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def job_state(results: Path, job: Job) -> str:
    """`"done"`, `"step K"` (resumable), or `"pending"`."""
    d = results / job.id
    if (d / RESULT).exists():
        return "done"
    if (d / "state.pth").exists():
        import torch

        return f"step {int(torch.load(d / 'state.pth', map_location='cpu', weights_only=True)['step'])}"
    return "pending"


# ---------------------------------------------------------------------------------------- data and models
def dataset(height: int, length: int | None, seed: int, settings: Settings) -> Any:
    """The synthetic panoramas of every job: images in 0..255, exact flow in both views."""
    from spherekit.data import SyntheticPanoramaDataset

    return SyntheticPanoramaDataset(length, size=(height, 2 * height), seed=seed, image_scale=255.0,
                                    supersample=settings.supersample, texture_size=settings.texture_size,
                                    rotation=settings.rotation, translation=settings.translation,
                                    scene=settings.scene)


#: below this ERP height, planar-on-sphere models use the smallest views their planar RAFT accepts
PLANAR_DEFAULT_FROM = 256


def planar_projection(model: str, height: int) -> Any:
    """The views of a planar-on-sphere model (`tanimg-raft`, `cubemap-raft`) in a job of ERP height `height`.

    From `PLANAR_DEFAULT_FROM` on, the model's registered default (`None`). Below it the defaults
    (80 tangent images or 6 faces of 128-256 px) would cost tens of times the panorama's pixels, so the
    jobs use the smallest views the planar RAFT accepts (128 px): the 20 level-0 tangent images, or
    cube faces of 128 px.
    """
    from spherekit.flow import PlanarOnSphereModel
    from spherekit.projections import Cubemap, TangentImages

    cls = _registered(model).cls
    if not issubclass(cls, PlanarOnSphereModel) or height >= PLANAR_DEFAULT_FROM:
        return None
    default = cls.default_projection()
    return Cubemap(128) if isinstance(default, Cubemap) else TangentImages(128, level=0)


def build_model(job: Job) -> Any:
    """The job's model, its weights drawn after `torch.manual_seed(job.seed)`."""
    import torch

    from spherekit.flow import get_model

    torch.manual_seed(job.seed)
    options = job.options
    projection = planar_projection(job.model, job.height)
    if projection is not None:
        options["projection"] = projection
    return get_model(job.model, geometry=job.geometry, **options)


def _settings_dict(settings: Settings) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(settings).items()}


def _config(job: Job, settings: Settings, steps: int) -> dict[str, Any]:
    return {"job": asdict(job), "options": job.options, "steps": steps, "settings": _settings_dict(settings),
            "eval_iters": list(job.eval_iters(settings.train_iters)),
            "train_seed": TRAIN_SEED + job.seed, "eval_seed": EVAL_SEED,
            **({"projection": repr(p)} if (p := planar_projection(job.model, job.height)) is not None else {})}


def _csv_rows(path: Path, upto: int) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [r for r in csv.DictReader(f) if int(r["step"]) <= upto]


def job_steps(job: Job, settings: Settings, results: Path) -> int | None:
    """The job's training steps: `settings.steps`, or for the time-matched RAFT as many steps as fit in
    PriOr-RAFT's training time (`None` until both the PriOr-RAFT and RAFT jobs of its seed have finished)."""
    if job.variant != "time-matched":
        return settings.steps
    prior = results / Job("prior-raft", "", job.geometry, job.height, job.seed).id / RESULT
    raft = results / Job("raft", "", job.geometry, job.height, job.seed).id / RESULT
    if not (prior.exists() and raft.exists()):
        return None
    seconds = json.loads(prior.read_text())["train"]["seconds"]
    per_step = json.loads(raft.read_text())["train"]["seconds_per_step"]
    return max(settings.steps, round(seconds / per_step))


def _band_masks(height: int) -> dict[str, Any]:
    """Row masks `(H,)` of the paper's regions and the latitude bands (`"0-30"`, ...)."""
    import numpy as np

    import spherekit as sk
    from spherekit.metrics import get_protocol

    lat = np.abs(np.degrees(np.asarray(sk.row_latitudes(height, dtype=np.float64))))
    out: dict[str, Any] = {}
    masks = sk.region_masks(height, 2 * height, rounding=get_protocol("prior").rounding)
    for r in REGIONS:
        out[r] = np.asarray(masks[r])
    for lo, hi in (*BANDS, (0, 45), (60, 90)):
        out[f"{lo}-{hi}"] = np.broadcast_to(((lat >= lo) & (lat < hi if hi < 90 else lat <= hi))[:, None],
                                            (height, 2 * height))
    return out


def score_predictions(preds: Sequence[Any], samples: Sequence[dict]) -> dict[str, Any]:
    """The PriOr-Flow protocol metrics of `(2, H, W)` predictions against `samples`, and every image's errors.

    Returns `{"regions": region -> {"epe", "sepe"}, "per_image": metric -> area -> [one value per image]}`
    with areas the regions and the latitude bands; EPE in px, SEPE in mrad (the protocol's endpoints).
    Without valid masks every image has the same pixels, so the pooled EPE and the mean of
    per-image means coincide; the per-image values therefore reproduce the protocol's numbers.
    """
    import numpy as np
    import torch

    import spherekit.metrics as skm

    acc = skm.FlowMetricAccumulator("prior")
    endpoint = acc.protocol.endpoint
    H = samples[0]["flow"].shape[-2]
    masks = _band_masks(H)
    per: dict[str, dict[str, list[float]]] = {"epe": {k: [] for k in masks}, "sepe": {k: [] for k in masks}}
    for pred, sample in zip(preds, samples, strict=True):
        p = torch.as_tensor(pred).float().cpu()
        gt = sample["flow"].float()
        acc.update(p[None], gt[None])
        e = np.asarray(skm.epe(p.numpy(), gt.numpy()), dtype=np.float64)
        s = 1e3 * np.asarray(skm.sepe(p.numpy(), gt.numpy(), endpoint=endpoint), dtype=np.float64)
        for k, m in masks.items():
            per["epe"][k].append(float(e[m].mean()))
            per["sepe"][k].append(float(s[m].mean()))
    r = acc.compute()
    return {"regions": {reg: {"epe": float(r[reg]["epe"]), "sepe": float(r[reg]["sepe"])} for reg in REGIONS},
            "per_image": per}


def held_out(height: int, settings: Settings) -> list[dict]:
    data = dataset(height, settings.eval_pairs, EVAL_SEED, settings)
    return [data[i] for i in range(len(data))]


def score(model: Any, samples: Sequence[dict], iters: int) -> dict[str, Any]:
    """`score_predictions` of `model`'s flows (test mode, `iters` iterations) on `samples`."""
    import torch

    from spherekit.flow.inference import estimate_flow

    model.eval()
    with torch.no_grad():
        preds = [estimate_flow(model, s["image1"][None].float(), s["image2"][None].float(), iters=iters)[0]
                 for s in samples]
    return score_predictions(preds, samples)


def zero_flow_scores(height: int, settings: Settings) -> dict[str, Any]:
    """The scores of predicting no motion on the held-out pairs of a `height`-row job (the reference row).

    A model that has learned anything scores below it; at its scores or above, the
    differences between models say nothing about their design.
    """
    import torch

    samples = held_out(height, settings)
    return score_predictions([torch.zeros_like(s["flow"]) for s in samples], samples)


# ---------------------------------------------------------------------------------------- running
class _Stop(Exception):
    """The training steps of this call are done (`--stop-after`)."""


class _Batches:
    """`loader`'s batches, once; with `stop`, asking for one more raises `_Stop`.

    `train()` asks for the next batch only after it has finished (and saved) the step before,
    so a job stopped this way keeps the state of its last step when that step is a save step.
    """

    def __init__(self, loader: Any, stop: bool) -> None:
        self.loader, self.stop = loader, stop

    def __iter__(self) -> Iterator[Any]:
        yield from self.loader
        if self.stop:
            raise _Stop


def _score_job(job: Job, model: Any, settings: Settings, config: dict[str, Any], rows: list[dict[str, str]],
               device: str) -> dict[str, Any]:
    import torch

    samples = held_out(job.height, settings)
    scores = {str(it): score(model, samples, it) for it in config["eval_iters"]}
    losses = [float(r["loss"]) for r in rows]
    seconds = float(rows[-1]["seconds"]) if rows else math.nan
    tail = losses[-min(100, len(losses)):]
    return {
        **config, "id": job.id,
        "parameters": sum(p.numel() for p in model.parameters()),
        "train": {"steps": len(rows), "seconds": seconds, "seconds_per_step": seconds / max(1, len(rows)),
                  "loss_first": losses[0] if losses else math.nan,
                  "loss_last100": sum(tail) / max(1, len(tail))},
        "protocol": "prior",
        "eval": {it: v["regions"] for it, v in scores.items()},
        "per_image": {it: v["per_image"] for it, v in scores.items()},
        "environment": {"device": device, "threads": torch.get_num_threads(), "torch": torch.__version__,
                        "load": load_note(), "finished": time.strftime("%Y-%m-%d %H:%M:%S")},
    }


def run_job(job: Job, settings: Settings, results: Path, *, device: str = "cpu", force: bool = False,
            rescore: bool = False, stop_after: int | None = None, log: Any = print) -> str:
    """Train and score one job (see the module docstring).

    Returns `"done"`, `"skipped"`, `"busy"`, `"waiting"` (a time-matched job before its references
    finished) or `"stopped"`. `stop_after`: leave after this many training steps in this call (the
    job stays resumable). `rescore`: score a finished job again from its `final.pth`.
    """
    import torch

    from spherekit.flow.training.loop import TrainConfig, train

    d = results / job.id
    old = json.loads((d / "config.json").read_text()) if (d / "config.json").exists() else None
    steps = old["steps"] if old is not None and not force and job.variant == "time-matched" else \
        job_steps(job, settings, results)
    if steps is None:
        return "waiting"
    config = _config(job, settings, steps)
    if not force and old is not None and old != config:
        raise ValueError(f"{d / 'config.json'} holds another configuration than this run's "
                         f"(use --force to start {job.id} again, or another --results folder)")
    if (d / RESULT).exists() and not force and not rescore:
        return "skipped"
    with claim(d / "lock") as free:
        if not free:
            return "busy"
        if force:
            for name in (RESULT, "state.pth", "final.pth", "train.csv", "config.json"):
                (d / name).unlink(missing_ok=True)
        if not (d / "config.json").exists():
            _write_json(d / "config.json", config)
        model = build_model(job).to(device)
        state = d / "state.pth"
        if (d / "final.pth").exists():
            model.load_state_dict(torch.load(d / "final.pth", map_location=device, weights_only=True))
        else:
            start = int(torch.load(state, map_location="cpu", weights_only=True)["step"]) if state.exists() else 0
            rows = _csv_rows(d / "train.csv", start)
            offset = float(rows[-1]["seconds"]) if rows else 0.0
            end = steps if stop_after is None else min(steps, start + stop_after)
            log(f"{job.id}: training steps {start + 1}..{end} of {steps}")
            loader = torch.utils.data.DataLoader(dataset(job.height, None, TRAIN_SEED + job.seed, settings),
                                                 batch_size=settings.batch_size,
                                                 sampler=list(range(start * settings.batch_size,
                                                                    end * settings.batch_size)), num_workers=0)
            cfg = TrainConfig(steps=steps, lr=settings.lr, weight_decay=settings.weight_decay,
                              iters=settings.train_iters, schedule_tail=0, freeze_bn=False, save_dir=str(d),
                              save_every=settings.save_every, snapshots=False, seed=job.seed)
            t0 = time.perf_counter()
            with open(d / "train.csv", "w", newline="") as f:
                writer: Any = None
                if rows:
                    writer = csv.DictWriter(f, fieldnames=list(rows[0]))
                    writer.writeheader()
                    writer.writerows(rows)

                def callback(step: int, m: dict[str, float]) -> None:
                    nonlocal writer
                    row = {"step": step, "seconds": round(offset + time.perf_counter() - t0, 3), **m}
                    if writer is None:
                        writer = csv.DictWriter(f, fieldnames=list(row))
                        writer.writeheader()
                    writer.writerow(row)
                    f.flush()
                    if step % 100 == 0 or step == end:
                        log(f"{job.id}: step {step} loss {m['loss']:.3f} ({row['seconds']:.0f} s)")

                try:
                    train(model, _Batches(loader, stop=end < steps), cfg, callback=callback,
                          resume=state if start else None)
                except _Stop:
                    log(f"{job.id}: stopped after step {end}; resumes from step "
                        f"{end - end % settings.save_every} (the last saved state)")
                    return "stopped"
            if not (d / "final.pth").exists():
                torch.save(model.state_dict(), d / "final.pth")
        result = _score_job(job, model, settings, config, _csv_rows(d / "train.csv", steps), device)
        _write_json(d / RESULT, result)
        state.unlink(missing_ok=True)
        first = str(settings.train_iters)
        log(f"{job.id}: done, EPE all {result['eval'][first]['all']['epe']:.3f} px")
        return "done"


def measure_steps(jobs: Sequence[Job], settings: Settings, steps: int, device: str) -> dict[str, float]:
    """Median seconds per training step of each distinct model configuration among `jobs`."""
    import statistics

    import numpy as np
    import torch

    from spherekit.flow.training.loop import TrainConfig, fetch_optimizer, train_step

    out: dict[str, float] = {}
    for job in jobs:
        key = _cost_key(job)
        if key in out:
            continue
        model = build_model(job).to(device).train()
        cfg = TrainConfig(steps=steps + 1, lr=settings.lr, iters=settings.train_iters, freeze_bn=False)
        opt, sched = fetch_optimizer(model, cfg)
        scaler = torch.amp.GradScaler("cuda", enabled=False)
        ds = dataset(job.height, None, TRAIN_SEED, settings)
        rng = np.random.default_rng(0)
        times = []
        for i in range(steps + 1):
            batch = torch.utils.data.default_collate([ds[i * settings.batch_size + b]
                                                      for b in range(settings.batch_size)])
            t0 = time.perf_counter()
            train_step(model, batch, opt, sched, scaler, cfg, rng)
            times.append(time.perf_counter() - t0)
        out[key] = statistics.median(times[1:])
    return out


def _cost_key(job: Job) -> str:
    return f"{job.model}|{job.variant if job.variant != 'time-matched' else ''}|{job.geometry}|{job.height}"


# ---------------------------------------------------------------------------------------- the report
METRICS = (("epe", 2), ("sepe", 1))
"""the table columns: metric and decimals, each for every region"""
LABELS = {("raft", ""): "RAFT", ("prior-raft", "ortho-dccl"): "Ortho + DCCL", ("prior-raft", ""): "PriOr-RAFT",
          ("prior-raft", "conf-none"): "ODDC, no confidence", ("prior-raft", "conf-distortion"): "ODDC, distortion map",
          ("raft", "time-matched"): "RAFT, time-matched"}
#: the published numbers (PriOr-Flow, ICCV 2025; MPFDataset EFT at 512x1024, fine-tuned from FlyingThings
#: weights, 12 iterations unless a row says otherwise): table -> row -> column -> value, the cells known
PAPER: dict[str, dict[str, dict[str, float]]] = {
    "1": {"RAFT": {"EPE Equator": 1.09, "EPE Poles": 7.90, "EPE All": 4.49, "SEPE Poles": 8.56, "SEPE All": 7.43},
          "Ortho + DCCL": {"EPE Equator": 1.08, "EPE Poles": 7.56, "EPE All": 4.32, "SEPE Poles": 8.16,
                           "SEPE All": 7.20},
          "PriOr-RAFT": {"EPE Equator": 1.03, "EPE Poles": 5.57, "EPE All": 3.30, "SEPE Poles": 6.47,
                         "SEPE All": 6.23}},
    "2": {"ODDC, distortion map": {"EPE All": 3.34}, "PriOr-RAFT (warp & group-wise)": {"EPE All": 3.30}},
    "3": {"raft, 12": {"EPE All": 4.49, "SEPE All": 7.43}, "prior-raft, 4": {"EPE All": 3.89, "SEPE All": 7.17},
          "prior-raft, 12": {"EPE All": 3.30, "SEPE All": 6.23}, "gma, 12": {"EPE All": 4.26, "SEPE All": 7.07},
          "prior-gma, 4": {"EPE All": 3.51}, "prior-gma, 12": {"EPE All": 3.25, "SEPE All": 6.17},
          "skflow, 12": {"EPE All": 3.79, "SEPE All": 6.55}, "prior-skflow, 4": {"EPE All": 3.33},
          "prior-skflow, 12": {"EPE All": 3.19, "SEPE All": 6.13}},
    "4": {"x90 (orthogonal)": {"EPE All": 3.30}, "x45": {"EPE All": 3.41}, "y90": {"EPE All": 3.55}},
    "5": {"RAFT, 12": {"EPE All": 4.49, "SEPE All": 7.43}, "PriOr-RAFT, 4": {"EPE All": 3.89, "SEPE All": 7.17},
          "PriOr-RAFT, 12": {"EPE All": 3.30, "SEPE All": 6.23}},
}
PAPER_SOURCE = ("Paper rows: MPFDataset EFT, 512x1024, fine-tuned from FlyingThings weights, 12 iterations unless "
                "named; the values as quoted from the paper (arXiv 2506.23897) by secondary summaries, not checked "
                "against its PDF here; a dash is a cell they do not give (the Table 5 rows at 4 and 12 iterations "
                "are the paper's Table 3 values).")


def _load_results(results: Path) -> dict[Job, dict[str, Any]]:
    out: dict[Job, dict[str, Any]] = {}
    for path in sorted(results.glob(f"*/{RESULT}")):
        r = json.loads(path.read_text())
        out[Job(**r["job"])] = r
    return out


def _stat(values: Sequence[float], digits: int) -> str:
    """`mean` or `mean ± half the range` (two or more seeds)."""
    if not values:
        return "—"
    mean = sum(values) / len(values)
    if len(values) == 1:
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {(max(values) - min(values)) / 2:.{digits}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


METRIC_HEADER = [f"{m} {r.capitalize()}" for m in ("EPE", "SEPE") for r in REGIONS]


class Report:
    """The tables of one results folder (Markdown), from the finished jobs' JSONs."""

    def __init__(self, results: Path, plan: Sequence[Job] = ()) -> None:
        self.results, self.plan = results, list(plan)
        self.runs = _load_results(results)
        self.zero: dict[int, dict[str, Any]] = {}

    @property
    def _train_iters(self) -> int:
        s = self.settings()
        return s.train_iters if s is not None else Settings.train_iters

    def settings(self) -> Settings | None:
        r = next(iter(self.runs.values()), None)
        if r is None:
            return None
        s = r["settings"]
        return Settings(**{k: tuple(v) if isinstance(v, list) else v for k, v in s.items()})

    def group(self, model: str, variant: str = "", geometry: str = "spherical", height: int | None = None
              ) -> list[dict[str, Any]]:
        return [r for j, r in sorted(self.runs.items(), key=lambda kv: kv[0].seed)
                if (j.model, j.variant, j.geometry) == (model, variant, geometry)
                and (height is None or j.height == height)]

    def zero_flow(self, height: int) -> dict[str, Any]:
        if height not in self.zero:
            settings = self.settings()
            assert settings is not None
            self.zero[height] = zero_flow_scores(height, settings)
        return self.zero[height]

    def cells(self, runs: Sequence[dict[str, Any]], iters: int) -> list[str]:
        return [_stat([r["eval"][str(iters)][region][metric] for r in runs if str(iters) in r["eval"]], digits)
                for metric, digits in METRICS for region in REGIONS]

    def zero_cells(self, height: int) -> list[str]:
        z = self.zero_flow(height)["regions"]
        return [f"{z[region][metric]:.{digits}f}" for metric, digits in METRICS for region in REGIONS]

    def paper_rows(self, table: str, width: int) -> list[list[str]]:
        rows = []
        for name, cols in PAPER.get(table, {}).items():
            cells = [f"{cols[c]:.2f}" if c in cols else "—" for c in METRIC_HEADER]
            rows.append([f"paper: {name}", *[""] * (width - len(cells) - 1), *cells])
        return rows

    # ------------------------------------------------------------------ tables
    def header(self) -> list[str]:
        s = self.settings()
        if s is None:
            return ["No job has finished yet."]
        return [(f"Regime: {s.steps} steps of batch {s.batch_size}, AdamW peak lr {s.lr}, weight decay "
                 f"{s.weight_decay}, one-cycle schedule (5 % warm-up, linear annealing to zero at the last step), "
                 f"{s.train_iters} iterations in training and scoring (unless a column says otherwise); rotations of "
                 f"{s.rotation[0]:g}-{s.rotation[1]:g}° about a random axis, translations of {s.translation[0]:g}-"
                 f"{s.translation[1]:g} m; {s.eval_pairs} held-out pairs (seed {EVAL_SEED}). PriOr-Flow protocol: "
                 "EPE in px (pooled over pixels), SEPE in mrad (mean of per-image means), Equator / Poles split at "
                 "45° latitude; ± is half the range over the seeds. The zero-flow row scores a prediction of no "
                 "motion on the same pairs."), ""]

    def table_regions(self, title: str, keys: Sequence[tuple[str, str]], height: int, iters: int,
                      paper: str | None) -> list[str]:
        rows = []
        for model, variant in keys:
            runs = self.group(model, variant, height=height)
            if runs:
                rows.append([LABELS.get((model, variant), f"{model} {variant}".strip()), str(len(runs)),
                             *self.cells(runs, iters)])
        if not rows:
            return []
        rows.append(["zero flow (reference)", "—", *self.zero_cells(height)])
        if paper:
            rows += self.paper_rows(paper, 2 + len(METRIC_HEADER))
        return [f"## {title} ({height}x{2 * height}, {iters} iterations)", "",
                _table(["model", "seeds", *METRIC_HEADER], rows), ""]

    def table_bands(self, keys: Sequence[tuple[str, str]], height: int, iters: int) -> list[str]:
        names = [f"{lo}-{hi}" for lo, hi in BANDS]
        ref = self.group("raft", height=height)
        rows = []

        def band_means(runs: Sequence[dict[str, Any]], metric: str, band: str) -> list[float]:
            out = []
            for r in runs:
                v = r["per_image"][str(iters)][metric][band]
                out.append(sum(v) / len(v))
            return out

        for model, variant in keys:
            runs = self.group(model, variant, height=height)
            if not runs:
                continue
            cells = [_stat(band_means(runs, "epe", b), 2) for b in names]
            change = []
            for b in names:
                mine, base = band_means(runs, "epe", b), band_means(ref, "epe", b)
                change.append(f"{100 * (sum(mine) / len(mine) / (sum(base) / len(base)) - 1):+.1f} %"
                              if base and (model, variant) != ("raft", "") else "—")
            rows.append([LABELS.get((model, variant), model), *cells, *change])
        if not rows:
            return []
        z = self.zero_flow(height)["per_image"]["epe"]
        rows.append(["zero flow (reference)", *[f"{sum(z[b]) / len(z[b]):.2f}" for b in names], *["—"] * len(names)])
        return [f"### EPE by latitude band ({height}x{2 * height}, {iters} iterations; change against RAFT)", "",
                _table(["model", *[f"EPE {b}°" for b in names], *[f"vs RAFT {b}°" for b in names]], rows), ""]

    def table_iterations(self, height: int) -> list[str]:
        rows = []
        for model in ("raft", "prior-raft"):
            runs = self.group(model, height=height)
            for it in TABLE5_ITERS:
                if runs and all(str(it) in r["eval"] for r in runs):
                    rows.append([LABELS[(model, "")], str(it), str(len(runs)), *self.cells(runs, it)])
        if not rows:
            return []
        rows.append(["zero flow (reference)", "—", "—", *self.zero_cells(height)])
        rows += self.paper_rows("5", 3 + len(METRIC_HEADER))
        return [f"## Table 5: iterations ({height}x{2 * height}; the Table 1 weights, trained at "
                f"{self._train_iters} iterations)", "",
                _table(["model", "iters", "seeds", *METRIC_HEADER], rows), ""]

    def table_views(self, height: int, iters: int) -> list[str]:
        rows = []
        for variant, label in (("", "x90 (orthogonal)"), ("x45", "x45"), ("y90", "y90")):
            runs = self.group("prior-raft", variant, height=height)
            if runs:
                rows.append([label, str(len(runs)), *self.cells(runs, iters)])
        if len(rows) < 2:
            return []
        rows.append(["zero flow (reference)", "—", *self.zero_cells(height)])
        rows += self.paper_rows("4", 2 + len(METRIC_HEADER))
        return [f"## Table 4: the second view of PriOr-RAFT ({height}x{2 * height}, {iters} iterations)", "",
                _table(["second view", "seeds", *METRIC_HEADER], rows), ""]

    def table_models(self, height: int) -> list[str]:
        rows = []
        for model in TABLE3_MODELS:
            runs = self.group(model, height=height)
            for it in TABLE3_ITERS:
                if not runs or not all(str(it) in r["eval"] for r in runs):
                    continue
                epe = [r["eval"][str(it)]["all"]["epe"] for r in runs]
                change = "—"
                base = self.group(model.removeprefix("prior-"), height=height)
                if model.startswith("prior-") and base:
                    b = [r["eval"][str(it)]["all"]["epe"] for r in base]
                    change = f"{100 * (sum(epe) / len(epe) / (sum(b) / len(b)) - 1):+.1f} %"
                rows.append([model, str(it), str(len(runs)), *self.cells(runs, it), change])
        if len({r[0] for r in rows}) < 3:
            return []
        rows.append(["zero flow (reference)", "—", "—", *self.zero_cells(height), "—"])
        rows += [[*r, ""] for r in self.paper_rows("3", 3 + len(METRIC_HEADER))]
        return [f"## Table 3: PriOr versions of RAFT, GMA and SKFlow ({height}x{2 * height})", "",
                _table(["model", "iters", "seeds", *METRIC_HEADER, "EPE All vs planar"], rows), ""]

    def table_geometry(self) -> list[str]:
        rows = []
        heights = sorted({j.height for j in self.runs if j.geometry == "official"})
        for h in heights:
            for g in ("official", "spherical"):
                runs = self.group("prior-raft", "", g, h)
                if runs:
                    rows.append([g, str(h), str(len(runs)), *self.cells(runs, self._train_iters)])
            rows.append(["zero flow (reference)", str(h), "—", *self.zero_cells(h)])
        if not heights:
            return []
        return ["## spherekit: PriOr-RAFT in the official and the spherical geometry", "",
                _table(["geometry", "H", "seeds", *METRIC_HEADER], rows), ""]

    def table_planar(self, height: int, iters: int) -> list[str]:
        from spherekit.flow import PlanarOnSphereModel

        keys = [(j.model, "") for j in self.runs if j.variant == "" and j.geometry == "spherical"
                and issubclass(_registered(j.model).cls, PlanarOnSphereModel)]
        if not keys:
            return []
        return self.table_regions("spherekit: planar models on the sphere", [("raft", ""), *dict.fromkeys(keys)],
                                  height, iters, None)

    # ------------------------------------------------------------------ verdict
    def verdict(self, height: int, iters: int) -> list[str]:
        from scipy.stats import binomtest

        raft, prior = self.group("raft", height=height), self.group("prior-raft", height=height)
        if not raft or not prior:
            return []
        zero = self.zero_flow(height)["regions"]["all"]["epe"]
        out = [f"## Verdict ({height}x{2 * height}, {iters} iterations)", ""]
        learned = []
        for key in (("raft", ""), ("prior-raft", "ortho-dccl"), ("prior-raft", "")):
            for r in self.group(*key, height=height):
                ratio = r["eval"][str(iters)]["all"]["epe"] / zero
                learned.append(ratio <= 0.75)
                out.append(f"- *learning*, {LABELS[key]} seed {r['job']['seed']}: EPE All {ratio:.3f}× the zero-flow "
                           f"row ({'≤' if ratio <= 0.75 else '>'} 0.75)")
        seeds = sorted({r["job"]["seed"] for r in raft} & {r["job"]["seed"] for r in prior})
        effect = bool(seeds)
        for s in seeds:
            a = next(r for r in raft if r["job"]["seed"] == s)
            b = next(r for r in prior if r["job"]["seed"] == s)
            ea, eb = a["eval"][str(iters)]["poles"], b["eval"][str(iters)]["poles"]
            pa, pb = a["per_image"][str(iters)]["epe"]["poles"], b["per_image"][str(iters)]["epe"]["poles"]
            wins = sum(y < x for x, y in zip(pa, pb, strict=True))
            n = sum(y != x for x, y in zip(pa, pb, strict=True))
            p = binomtest(wins, n, 0.5).pvalue if n else 1.0
            ok = eb["epe"] < ea["epe"] and eb["sepe"] < ea["sepe"] and p < 0.05 and wins > n - wins
            effect = effect and ok
            out.append(f"- *PriOr effect*, seed {s}: Poles EPE {ea['epe']:.3f} → {eb['epe']:.3f} px, SEPE "
                       f"{ea['sepe']:.2f} → {eb['sepe']:.2f} mrad; PriOr-RAFT better on {wins} of {n} images "
                       f"(sign test p = {p:.2g}) — {'met' if ok else 'not met'}")

        def pooled(runs: Sequence[dict[str, Any]], area: str) -> float:
            v = [sum(x) / len(x) for r in runs for x in [r["per_image"][str(iters)]["epe"][area]]]
            return sum(v) / len(v)

        g_pol = 1 - pooled(prior, "60-90") / pooled(raft, "60-90")
        g_eq = 1 - pooled(prior, "0-45") / pooled(raft, "0-45")
        concentrated = g_pol > 0 and g_pol > 2 * g_eq
        out.append(f"- *where*: EPE reduction {100 * g_pol:+.1f} % at 60-90° against {100 * g_eq:+.1f} % at 0-45° "
                   f"(concentrated at the poles if the first is positive and more than twice the second: "
                   f"{'yes' if concentrated else 'no'}; the paper: −29.5 % at the poles, −5.5 % at the equator)")
        verdict = ("the models learned" if all(learned) else "not every model learned: the comparison is uninformative")
        if all(learned):
            verdict += ("; PriOr-RAFT beats RAFT at the poles in every seed" + (" so far" if len(seeds) < 2 else "")
                        if effect else
                        "; no PriOr effect by the criteria")
            if effect:
                verdict += (", concentrated at 60-90° as the paper reports" if concentrated else
                            f", but the gain is not concentrated at the poles ({100 * g_pol:.0f} % at 60-90° against "
                            f"{100 * g_eq:.0f} % at 0-45°): that points to capacity (a second branch, twice the "
                            "compute), not to the orthogonal view")
        expected = sorted({j.seed for j in self.plan}) or [0, 1]
        if len(seeds) < len(expected):
            title = f"Provisional verdict ({len(seeds)} of {len(expected)} seeds)"
        else:
            title = "Verdict"
        out += ["", f"**{title}:** {verdict}.", ""]
        return out

    def mark(self, table: str, lines: list[str], height: int) -> list[str]:
        """`lines` (a table, title first) with a line saying whether every job of `table` in the plan finished."""
        if not lines:
            return lines
        seeds = sorted({j.seed for j in self.plan}) or sorted({j.seed for j in self.runs})
        jobs = build_plan([table], seeds, height)
        done = [j for j in jobs if j in self.runs]
        note = (f"*Complete: all {len(jobs)} jobs of the plan finished.*" if len(done) == len(jobs) else
                f"*Incomplete: {len(done)} of {len(jobs)} jobs finished; not yet: "
                + ", ".join(j.id for j in jobs if j not in self.runs) + ".*")
        return [*lines[:2], note, "", *lines[2:]]

    def render(self) -> str:
        s = self.settings()
        out = ["# PriOr-Flow ablations on synthetic panoramas", "", *self.header()]
        if s is None:
            return "\n".join(out)
        it = s.train_iters
        heights = sorted({j.height for j in self.runs if j.geometry == "spherical" and j.model == "raft"})
        t1 = [("raft", ""), ("prior-raft", "ortho-dccl"), ("prior-raft", "")]
        for h in heights:
            out += self.mark("1", self.table_regions("Table 1: components", t1, h, it, "1"), h)
            out += self.table_bands(t1, h, it)
            out += self.verdict(h, it)
            out += self.mark("5", self.table_iterations(h), h)
            out += self.mark("2", self.table_regions("Table 2: ODDC's confidence",
                                                     [("prior-raft", "conf-none"), ("prior-raft", "conf-distortion"),
                                                      ("prior-raft", "")], h, it, "2"), h)
            out += self.mark("matched", self.table_regions("spherekit: RAFT time-matched to PriOr-RAFT",
                                                           [("raft", ""), ("raft", "time-matched"),
                                                            ("prior-raft", "")], h, it, None), h)
            out += self.mark("4", self.table_views(h, it), h)
            out += self.mark("3", self.table_models(h), h)
            out += self.table_planar(h, it)
        out += self.mark("geometry", self.table_geometry(), 64)
        out += [PAPER_SOURCE, ""]
        pending = [j.id for j in self.plan if not (self.results / j.id / RESULT).exists()]
        if pending:
            out += [f"Not finished ({len(pending)}): " + ", ".join(pending), ""]
        return "\n".join(out)


def report(results: Path, plan: Sequence[Job] = ()) -> str:
    """The paper's table layouts (Markdown) from the finished jobs' JSONs under `results`."""
    return Report(results, plan).render()


# ---------------------------------------------------------------------------------------- command line
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    d = Settings()
    p.add_argument("--results", type=Path, required=True, help="results folder (one sub-folder per job)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--plan", action="store_true", help="list the jobs and their state")
    mode.add_argument("--report", action="store_true", help="print the tables from the finished jobs")
    mode.add_argument("--measure", type=int, metavar="N", help="time N training steps of each job's model and "
                                                                "print the whole plan's cost")
    mode.add_argument("--flow-stats", type=int, metavar="PAIRS", help="flow magnitude by latitude of the data")
    p.add_argument("--jobs", nargs="+", default=None, metavar="ID", help="run only these jobs of the plan")
    p.add_argument("--tables", nargs="+", choices=TABLES, default=["1", "5", "2", "matched", "4", "3"])
    p.add_argument("--size", type=int, default=64, help="ERP height H (width 2H), a multiple of 8, >= 64")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--steps", type=int, default=d.steps)
    p.add_argument("--lr", type=float, default=d.lr, help="peak learning rate of the one-cycle schedule")
    p.add_argument("--weight-decay", type=float, default=d.weight_decay)
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--train-iters", type=int, default=d.train_iters, help="iterations in training and scoring")
    p.add_argument("--eval-pairs", type=int, default=d.eval_pairs)
    p.add_argument("--texture-size", type=int, default=d.texture_size)
    p.add_argument("--supersample", type=int, default=d.supersample)
    p.add_argument("--rotation", type=float, nargs=2, default=list(d.rotation), metavar=("MIN", "MAX"),
                   help="camera rotation angle range (degrees, about a uniformly random axis)")
    p.add_argument("--translation", type=float, nargs=2, default=list(d.translation), metavar=("MIN", "MAX"),
                   help="camera translation length range (metres, uniformly random direction)")
    p.add_argument("--scene", default=d.scene, help="SyntheticPanoramaDataset scene kind")
    p.add_argument("--save-every", type=int, default=d.save_every, help="training-state period (steps)")
    p.add_argument("--stop-after", type=int, default=None, help="leave each job after N steps (resumable)")
    p.add_argument("--threads", type=int, default=1, help="torch and numba CPU threads")
    p.add_argument("--device", default="cpu")
    p.add_argument("--rescore", action="store_true", help="score finished jobs again from their final.pth")
    p.add_argument("--force", action="store_true", help="start the selected jobs again (overwrites their results)")
    return p


def flow_stats(height: int, pairs: int, settings: Settings) -> str:
    """The training data's flow magnitude by latitude band (px and mrad): does every band move enough?"""
    import numpy as np

    from spherekit.metrics import sepe

    ds = dataset(height, pairs, TRAIN_SEED, settings)
    flows = np.stack([ds[i]["flow"].numpy() for i in range(pairs)]).astype(np.float64)
    px = np.hypot(flows[:, 0], flows[:, 1])
    mrad = 1e3 * np.stack([np.asarray(sepe(np.zeros_like(f), f)) for f in flows])
    lat = 90.0 - (np.arange(height) + 0.5) * 180.0 / height
    rows = []
    for lo, hi in BANDS:
        m = (np.abs(lat) >= lo) & (np.abs(lat) < hi)
        a, p = mrad[:, m], px[:, m]
        rows.append([f"{lo}–{hi}°", f"{np.median(p):.2f}", f"{np.percentile(p, 90):.2f}", f"{np.median(a):.1f}",
                     f"{np.percentile(a, 90):.1f}"])
    return _table(["abs latitude", "px median", "px p90", "mrad median", "mrad p90"], rows)


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.size % 8 or args.size < 64:
        parser.error(f"--size must be a multiple of 8 and >= 64, got {args.size}")
    for name in ("steps", "batch_size", "train_iters", "eval_pairs", "save_every", "threads"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.stop_after is not None and args.stop_after < 1:
        parser.error(f"--stop-after must be >= 1, got {args.stop_after}")
    for name in ("rotation", "translation"):
        lo, hi = getattr(args, name)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
            parser.error(f"--{name} must be MIN MAX with 0 <= MIN <= MAX, got {lo} {hi}")
    set_threads(args.threads)
    try:
        plan = build_plan(args.tables, args.seeds, args.size)
    except ValueError as exc:
        parser.error(str(exc))
    settings = Settings(steps=args.steps, lr=args.lr, weight_decay=args.weight_decay, batch_size=args.batch_size,
                        train_iters=args.train_iters, eval_pairs=args.eval_pairs, texture_size=args.texture_size,
                        supersample=args.supersample, save_every=args.save_every,
                        rotation=tuple(args.rotation), translation=tuple(args.translation), scene=args.scene)
    if args.jobs:
        unknown = sorted(set(args.jobs) - {j.id for j in plan})
        if unknown:
            parser.error(f"--jobs {unknown} are not in the plan: {', '.join(j.id for j in plan)}")
        plan = [j for j in plan if j.id in args.jobs]
    results: Path = args.results
    if args.report:
        print(report(results, plan))
        return 0
    if args.plan:
        for j in plan:
            print(f"{j.id:50s} {job_state(results, j)}")
        return 0
    if args.flow_stats is not None:
        print(flow_stats(args.size, args.flow_stats, settings))
        return 0
    if args.measure is not None:
        per_step = measure_steps(plan, settings, args.measure, args.device)
        total = 0.0
        for j in plan:
            s = per_step[_cost_key(j)]
            n = settings.steps if j.variant != "time-matched" else round(
                settings.steps * per_step[_cost_key(Job("prior-raft", "", j.geometry, j.height))] / s)
            total += s * n
            print(f"{j.id:50s} {s:7.3f} s/step x {n} steps -> {s * n / 3600:5.2f} h")
        print(f"the whole plan, {len(plan)} jobs: {total / 3600:.2f} h of training on one worker "
              "(scoring adds a few minutes per job)")
        return 0
    results.mkdir(parents=True, exist_ok=True)
    for j in plan:  # a time-matched job comes after its references in the plan ("waiting" if they did not run)
        status = run_job(j, settings, results, device=args.device, force=args.force, rescore=args.rescore,
                         stop_after=args.stop_after)
        print(f"{j.id}: {status}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
