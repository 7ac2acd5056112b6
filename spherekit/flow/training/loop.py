"""Train any registered flow model with the official recipe (`spherekit train --model NAME`).

The recipe of the official training scripts (`scripts/train_*.sh` of the PriOr-Flow
code, the paper's §4.2): AdamW (lr 1e-4, weight decay 1e-4, eps 1e-8), one-cycle
linear schedule over `steps + 100` with 5 % warm-up (`schedule_tail=0` anneals
to zero at the last step instead),
gradient clipping at 1.0, 12 iterations, `gamma = 0.8`, both branches' losses
summed (dual-view models), BatchNorm frozen when fine-tuning, optional image noise
and CUDA mixed precision. Batches are `spherekit.data` sample dicts; the loss
is the model's (`FlowModel.loss`): for dual-view models the orthogonal ground
truth is taken from the batch (`flow_orthogonal`) or converted with the model's
geometry and view ([`orthogonal_ground_truth`][spherekit.flow.training.loss.orthogonal_ground_truth]).

Multi-GPU: `train` accepts a model wrapped in `DistributedDataParallel` (each process trains its
replica on its shard of the data); the command `spherekit.cli.train` sets that up under `torchrun`
(`torchrun --nproc_per_node=N -m spherekit.cli.train ...`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from ..._files import atomic_path
from ...errors import InputError, InputTypeError
from ..models.base import FlowModel
from .checkpoint import read_checkpoint
from .loss import WEIGHTINGS
from .slof import SLOFRecipe

__all__ = ["TrainConfig", "fetch_optimizer", "resume_step", "train", "train_step"]


def _core(model: nn.Module) -> FlowModel:
    """The `FlowModel` inside a `DistributedDataParallel` wrapper (or `model` itself)."""
    core = model.module if isinstance(model, DistributedDataParallel) else model
    if not isinstance(core, FlowModel):
        raise InputTypeError(f"model must be a FlowModel (or a DistributedDataParallel wrapping one), got "
                             f"{type(core).__name__}")
    return core


def _is_main_process() -> bool:
    return not (dist.is_available() and dist.is_initialized()) or dist.get_rank() == 0


@dataclass
class TrainConfig:
    """Training hyper-parameters (defaults: the official training scripts; `weighting` is spherekit's).

    Attributes:
        steps: optimiser steps.
        lr, weight_decay, epsilon: AdamW settings (peak learning rate of the one-cycle schedule;
            lr 1e-4 and weight decay 1e-4 as in every official `scripts/train_*.sh`, whose
            `train_flow.py` argparse defaults 2e-5 / 5e-5 they override).
        warmup: fraction of the schedule spent warming up (linear, from `lr / 25`).
        schedule_tail: the one-cycle schedule runs over `steps + schedule_tail` steps: 100 in
            the official code (so the rate ends slightly above zero); 0 anneals to zero at the
            last step (short runs, where 100 steps would be a large part of the schedule).
        clip: gradient-norm clip.
        gamma: iteration decay of [`sequence_loss`][spherekit.flow.training.loss.sequence_loss].
        iters: refinement iterations per forward.
        weighting: `"area"`, `"official"` or `"uniform"` pixel weights.
        mixed_precision: CUDA autocast + gradient scaling.
        add_noise: add Gaussian noise of a random std in [0, 5) to the images (0..255).
        freeze_bn: keep BatchNorm in eval mode (the official fine-tuning on panoramas).
        image_scale: factor bringing the batch images to 0..255.
        save_dir: where checkpoints go (`<step>.pth` every `save_every` steps, `final.pth`:
            bare state dicts; `state.pth`: the latest full training state, see
            [`train`][spherekit.flow.training.loop.train]).
        save_every: checkpoint period in steps.
        snapshots: write `<step>.pth` every `save_every` steps (`False`: only `state.pth` is
            refreshed then, and `final.pth` written at the end).
        seed: seed of the noise generator (and of the rotations of `slof`).
        slof: SLOF's rotational augmentation and siamese rotation-consistency loss
            ([`SLOFRecipe`][spherekit.flow.training.slof.SLOFRecipe]); `None`: the model's
            `training_recipe` if it declares one (`slof-raft`), `False`: never.
    """

    steps: int = 100_000
    lr: float = 1e-4
    weight_decay: float = 1e-4
    epsilon: float = 1e-8
    warmup: float = 0.05
    schedule_tail: int = 100
    clip: float = 1.0
    gamma: float = 0.8
    iters: int = 12
    weighting: str = "area"
    mixed_precision: bool = False
    add_noise: bool = False
    freeze_bn: bool = True
    image_scale: float = 1.0
    save_dir: str | None = None
    save_every: int = 5000
    snapshots: bool = True
    seed: int = 1234
    slof: SLOFRecipe | bool | None = None

    def __post_init__(self) -> None:
        if self.weighting not in WEIGHTINGS:
            raise InputError(f"weighting must be one of {WEIGHTINGS}, got {self.weighting!r}")
        for name in ("steps", "iters", "save_every"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"{name} must be >= 1, got {getattr(self, name)}")
        if int(self.schedule_tail) < 0:
            raise InputError(f"schedule_tail must be >= 0, got {self.schedule_tail}")
        if not 0.0 < float(self.warmup) < 1.0:
            raise InputError(f"warmup must be a fraction in (0, 1), got {self.warmup}")
        if not (self.slof is None or isinstance(self.slof, (bool, SLOFRecipe))):
            raise InputTypeError(f"slof must be a SLOFRecipe, True, False or None, got {self.slof!r}")


def fetch_optimizer(model: nn.Module, cfg: TrainConfig) -> tuple[torch.optim.Optimizer, Any]:
    """AdamW and the one-cycle schedule (`steps + schedule_tail` total, `warmup` fraction warm-up, linear)."""
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, eps=cfg.epsilon)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, cfg.lr, cfg.steps + cfg.schedule_tail, pct_start=cfg.warmup,
                                                cycle_momentum=False, anneal_strategy="linear")
    return opt, sched


def _batch(t: Any, dims: int, device: torch.device) -> torch.Tensor:
    t = torch.as_tensor(t)
    return (t[None] if t.dim() == dims else t).to(device)


def train_step(
    model: nn.Module,
    batch: Mapping[str, Any],
    optimizer: torch.optim.Optimizer,
    scheduler: Any,
    scaler: Any,
    cfg: TrainConfig,
    rng: np.random.Generator,
) -> dict[str, float]:
    """One optimiser step on a batch of samples; returns the loss and the metrics of both branches.

    `model` may be wrapped in `DistributedDataParallel` (gradients are averaged over the processes).
    """
    core = _core(model)
    device = next(model.parameters()).device
    im1 = _batch(batch["image1"], 3, device).float() * cfg.image_scale
    im2 = _batch(batch["image2"], 3, device).float() * cfg.image_scale
    gt = _batch(batch["flow"], 3, device).float()
    valid = _batch(batch["valid"], 2, device).float() if "valid" in batch else None
    if cfg.add_noise:
        std = float(rng.uniform(0.0, 5.0))
        im1 = (im1 + std * torch.randn_like(im1)).clamp(0.0, 255.0)
        im2 = (im2 + std * torch.randn_like(im2)).clamp(0.0, 255.0)
    gt_b = _batch(batch["flow_orthogonal"], 3, device).float() if "flow_orthogonal" in batch else None
    vb = _batch(batch["valid_orthogonal"], 2, device).float() if "valid_orthogonal" in batch else None
    slof = SLOFRecipe() if cfg.slof is True else cfg.slof if cfg.slof is not None else getattr(core, "training_recipe", None)
    if slof:
        im1, im2, gt, valid, siamese = slof.prepare(im1, im2, gt, valid, rng)
        if slof.augment:  # the batch's second-view truth is that of the unrotated pair
            gt_b = vb = None
    optimizer.zero_grad(set_to_none=True)
    outputs = model(im1, im2, iters=cfg.iters)  # through the DDP wrapper, if any
    loss, metrics = core.loss(outputs, gt, valid, gamma=cfg.gamma, weighting=cfg.weighting,
                              flow_gt_orthogonal=gt_b, valid_orthogonal=vb)
    if slof:
        extra, more = slof.consistency(model, outputs, siamese, cfg.iters, core.dual_view)
        loss, metrics = loss + extra, {**metrics, **more}
    if not torch.isfinite(loss):
        raise FloatingPointError(f"non-finite training loss {loss.item()}")
    scaler.scale(loss).backward()
    scaler.unscale_(optimizer)
    torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.clip)
    lr = float(optimizer.param_groups[0]["lr"])  # the rate of this step (the scheduler then moves to the next)
    scaler.step(optimizer)
    scheduler.step()
    scaler.update()
    return {"loss": float(loss.item()), "lr": lr, **metrics}


def train(
    model: nn.Module,
    loader: Iterable[Mapping[str, Any]],
    cfg: TrainConfig,
    callback: Callable[[int, dict[str, float]], None] | None = None,
    resume: str | Path | Mapping[str, Any] | None = None,
) -> nn.Module:
    """Train `model` in place for `cfg.steps` steps, cycling over `loader`.

    With `cfg.save_dir` set, `state.pth` there holds the latest training state
    (`model`, `optimizer`, `scheduler`, `scaler`, `step`), written with every
    checkpoint; `resume` (that file or its loaded dict) restores it and continues at
    the next step with the same schedule (the loader starts a new pass).

    Args:
        model: a `FlowModel` (e.g. `get_model("prior-raft")`) on its target device, or one wrapped in
            `DistributedDataParallel` (then only rank 0 writes checkpoints, which hold the
            bare network's state dict).
        loader: batches of sample dicts (re-iterated until `cfg.steps` steps ran; a
            `DistributedSampler` gets `set_epoch` at every pass).
        cfg: [`TrainConfig`][spherekit.flow.training.loop.TrainConfig].
        callback: called as `callback(step, metrics)` after every step.
        resume: a training state saved by a previous call (`state.pth`), or `None`.

    Returns:
        The trained model (checkpoints written under `cfg.save_dir` if set).

    Raises:
        ValueError: a weight-free model (`learned = False`, e.g. `"tanimg-dis"`): nothing to train.
    """
    if not _core(model).learned:
        raise InputError(f"{type(_core(model)).__name__} is a weight-free method (no parameters): there is nothing "
                         "to train; run it with estimate_flow or evaluate")
    device = next(model.parameters()).device
    optimizer, scheduler = fetch_optimizer(model, cfg)
    scaler = torch.amp.GradScaler("cuda", enabled=cfg.mixed_precision and device.type == "cuda")
    core = _core(model)
    core.mixed_precision = cfg.mixed_precision
    rng = np.random.default_rng(cfg.seed)
    save = Path(cfg.save_dir) if cfg.save_dir and _is_main_process() else None
    if save is not None:
        save.mkdir(parents=True, exist_ok=True)
    model.train()
    if cfg.freeze_bn:
        core.freeze_bn()
    sampler: Any = getattr(loader, "sampler", None)
    step = epoch = 0
    if resume is not None:
        state = read_checkpoint(resume, map_location=device) if isinstance(resume, (str, Path)) else resume
        step = resume_step(state, cfg.steps)
        core.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        scaler.load_state_dict(state["scaler"])

    def save_state(directory: Path) -> None:  # rewritten at every save: replaced whole, never cut short
        with atomic_path(directory / "state.pth", replace=True) as tmp:
            torch.save({"model": core.state_dict(), "optimizer": optimizer.state_dict(),
                        "scheduler": scheduler.state_dict(), "scaler": scaler.state_dict(), "step": step}, tmp)

    def save_weights(path: Path, replace: bool | None = None) -> None:
        with atomic_path(path, replace=replace) as tmp:
            torch.save(core.state_dict(), tmp)

    while step < cfg.steps:
        if hasattr(sampler, "set_epoch"):
            sampler.set_epoch(epoch)
        epoch += 1
        n_batches = 0
        for batch in loader:
            n_batches += 1
            metrics = train_step(model, batch, optimizer, scheduler, scaler, cfg, rng)
            step += 1
            if callback is not None:
                callback(step, metrics)
            if save is not None and step % cfg.save_every == 0:
                if cfg.snapshots:
                    save_weights(save / f"{step}.pth")
                save_state(save)
            if step >= cfg.steps:
                break
        if n_batches == 0:
            raise InputError("the training loader yielded no batch")
    if save is not None:
        save_weights(save / "final.pth", replace=True)  # the run's own result, like state.pth
        save_state(save)
    return model


_STATE_KEYS = ("model", "optimizer", "scheduler", "scaler", "step")


def resume_step(state: Any, steps: int) -> int:
    """The step of a training state saved by `train` (`state.pth`), checked against `steps`.

    Raises:
        ValueError: not a mapping with the keys of a training state, or a step that is not an
            integer in `[0, steps)`.
    """
    if not isinstance(state, Mapping):
        raise InputError(f"a training state saved by train() (state.pth) is a dict, got {type(state).__name__}")
    missing = set(_STATE_KEYS) - set(state)
    if missing:
        raise InputError(f"not a training state saved by train() (state.pth); missing {sorted(missing)}")
    step = state["step"]
    if isinstance(step, torch.Tensor) and step.numel() == 1 and not step.is_floating_point():
        step = step.item()
    if isinstance(step, bool) or not isinstance(step, (int, np.integer)):
        raise InputError(f"the state's step must be an integer >= 0, got {step!r} ({type(step).__name__})")
    if not 0 <= int(step) < steps:
        raise InputError(f"the state is at step {int(step)}; a resumed step must be in [0, {steps}) to leave steps "
                         "to train")
    return int(step)
