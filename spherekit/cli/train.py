"""`spherekit train --dataset NAME --save-dir DIR`: train a registered flow model with the official recipe.

The command line of [`train`][spherekit.flow.training.loop.train]; every option and output is
checked (one line naming it, exit code 2) before any work.

Multi-GPU: this module runs under `torchrun` (`torchrun --nproc_per_node=N -m spherekit.cli.train
...`, or `python -m spherekit.cli.train ...` on one process): the model is wrapped in
`DistributedDataParallel` (NCCL on CUDA, gloo on CPU), the data is sharded with a
`DistributedSampler` (`--batch-size` is per process) and rank 0 alone prints, logs and writes
checkpoints.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from .. import data
from .._files import claim_folder
from ..data import list_datasets
from ..flow.models.registry import model_spec
from ..flow.training.checkpoint import CheckpointError, load_checkpoint, read_checkpoint
from ..flow.training.evaluation import build_dataset
from ..flow.training.loop import TrainConfig, resume_step, train
from ..flow.training.loss import WEIGHTINGS
from ._common import (
    CLIError,
    check_output_folder,
    check_outputs,
    float_option,
    int_option,
    progress_bar,
    require_file,
    run_command,
)
from ._flow_args import (
    build_model,
    check_device,
    check_model_memory,
    load_weights,
)
from ._flow_options import add_device_argument, add_model_arguments
from .evaluate import check_dataset_options

__all__ = ["build_parser", "main", "run"]


def _build_train_dataset(args: argparse.Namespace) -> Any:
    if args.dataset == "synthetic":
        return build_dataset("synthetic", None, args.split, None, size=args.size, length=args.synthetic_length,
                             seed=args.seed)
    return build_dataset(args.dataset, args.root, args.split, args.scene, orthogonal=True)


def _init_distributed(device: str) -> tuple[int, int, str]:
    """`(rank, world_size, device)`; joins the `torchrun` process group when `WORLD_SIZE > 1`."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return 0, 1, device
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    cuda = device.startswith("cuda")
    if cuda:
        device = f"cuda:{local_rank}"
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group("nccl" if cuda else "gloo")
    return dist.get_rank(), dist.get_world_size(), device


def build_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the options of `spherekit train` to `parser` (a `spherekit.cli` parser; see `run_command`)."""
    parser.description = ("Train a flow model (any registered model, see --model) on a panoramic flow dataset with "
                          "the official recipe.")
    parser.epilog = ("examples:\n  spherekit train --dataset mpf --root data/MPF --scene City "
                     "--restore-ckpt raft-things.pth --save-dir ckpt/city\n"
                     "  torchrun --nproc_per_node=4 -m spherekit.cli.train --dataset mpf --root data/MPF "
                     "--batch-size 2 --save-dir ckpt/city\n"
                     "  spherekit train --dataset synthetic --size 64 --steps 20 --iters 2 --save-dir /tmp/ckpt "
                     "--device cpu\n"
                     "  spherekit train ... --save-dir ckpt/city --resume ckpt/city/state.pth --steps 200000\n\n"
                     "SAVE_DIR receives <step>.pth every --save-every steps, final.pth and state.pth; a run that "
                     "would replace\nany of them is refused without --force, except the run's own final.pth and "
                     "state.pth when\n--resume continues SAVE_DIR/state.pth.")
    parser.add_argument("--dataset", choices=list_datasets(), required=True,
                        help="'synthetic': spherekit.data.SyntheticPanoramaDataset (no files needed)")
    parser.add_argument("--root", default=None, help="dataset root (mpf, flowscape)")
    parser.add_argument("--scene", default=None)
    parser.add_argument("--split", default="train")
    parser.add_argument("--size", type=int_option(64), default=256,
                        help="synthetic: ERP height (width 2H, a multiple of 8, >= 64)")
    parser.add_argument("--synthetic-length", type=int_option(1), default=10_000,
                        help="synthetic: number of distinct pairs")
    add_model_arguments(parser)
    parser.add_argument("--restore-ckpt", default=None, help="initial weights: a checkpoint of --model, or planar "
                                                             "(RAFT) weights for a dual-view model")
    parser.add_argument("--save-dir", required=True, help="checkpoint folder")
    parser.add_argument("--resume", default=None, help="continue from a training state (SAVE_DIR/state.pth)")
    parser.add_argument("--save-every", type=int_option(1), default=5000, help="checkpoint period in steps")
    parser.add_argument("--steps", type=int_option(1), default=100_000)
    parser.add_argument("--batch-size", type=int_option(1), default=6, help="per process")
    parser.add_argument("--lr", type=float_option(0.0, exclusive=True), default=1e-4,
                        help="peak learning rate (the official scripts' 1e-4)")
    parser.add_argument("--weight-decay", type=float_option(0.0), default=1e-4, help="AdamW weight decay")
    parser.add_argument("--iters", type=int_option(1), default=12)
    parser.add_argument("--weighting", choices=WEIGHTINGS, default="area")
    parser.add_argument("--mixed-precision", action="store_true")
    parser.add_argument("--add-noise", action="store_true")
    parser.add_argument("--augment", action="store_true", help="spherekit.data.SphericalAugment (yaw roll, flips)")
    parser.add_argument("--no-freeze-bn", action="store_true", help="train BatchNorm statistics too")
    parser.add_argument("--num-workers", type=int_option(0), default=4)
    parser.add_argument("--csv", default=None, help="log the metrics of every step to this CSV file (appended to "
                                                    "with --resume)")
    parser.add_argument("--seed", type=int_option(0), default=1234)
    parser.add_argument("--threads", type=int_option(1), default=None, help="torch CPU threads per process")
    add_device_argument(parser)
    return parser


def _checkpoint_files(args: argparse.Namespace, start: int) -> list[Path]:
    """The files a run from step `start` to `--steps` writes into `--save-dir`."""
    save = Path(args.save_dir)
    first = (start // args.save_every + 1) * args.save_every
    return [save / f"{k}.pth" for k in range(first, args.steps + 1, args.save_every)] + [
        save / "final.pth", save / "state.pth"]


def _load_resume_state(args: argparse.Namespace) -> dict[str, Any] | None:
    """The `--resume` training state, checked (`CLIError` naming `--resume`); None without `--resume`."""
    if args.resume is None:
        return None
    p = require_file(args.resume, "--resume")
    try:
        state = read_checkpoint(p)
    except CheckpointError as exc:
        raise CLIError(f"--resume {exc}; expected a training state (SAVE_DIR/state.pth)") from exc
    try:
        resume_step(state, args.steps)
    except ValueError as exc:
        raise CLIError(f"--resume {p}: {exc} (--steps {args.steps})") from exc
    return state


def _check_train_outputs(args: argparse.Namespace, state: dict[str, Any] | None) -> None:
    """Every file the run writes, against the inputs, each other and existing files (before any work)."""
    save = check_output_folder("--save-dir", args.save_dir)
    files = _checkpoint_files(args, 0 if state is None else int(state["step"]))
    in_place = state is not None and Path(args.resume).resolve() == (save / "state.pth").resolve()
    # resuming SAVE_DIR/state.pth continues that run: its final.pth and state.pth are meant to be replaced
    own = [save / "final.pth", save / "state.pth"] if in_place else []
    may_exist = [("--save-dir", f) for f in own] + ([("--csv", args.csv)] if args.csv and state is not None else [])
    outputs = [("--save-dir", f) for f in files if f not in own] + ([("--csv", args.csv)] if state is None else [])
    check_outputs(outputs, may_exist=may_exist, force=args.force,
                  inputs={"--restore-ckpt": args.restore_ckpt, "--resume": None if in_place else args.resume})


def run(args: argparse.Namespace) -> int:
    """Run `spherekit train` from parsed options: every option and output is checked before any work.

    The main process holds `--save-dir` while it runs (`spherekit._files.claim_folder`): a second
    run into the same folder stops with a one-line error.
    """
    if int(os.environ.get("RANK", "0")) != 0:
        return _run(args)
    check_output_folder("--save-dir", args.save_dir)
    with claim_folder(args.save_dir):
        return _run(args)


def _run(args: argparse.Namespace) -> int:

    spec = model_spec(args.model)
    if not spec.learned:
        raise CLIError(f"--model {args.model} is weight-free ({spec.description.split(' (')[0]}): there is nothing to "
                       "train; run it with spherekit flow or spherekit evaluate")
    check_dataset_options(args)
    if args.dataset == "synthetic" and args.size % 8:
        raise CLIError(f"--size must be a multiple of 8 (and >= 64), got {args.size}")
    if args.view is not None and not model_spec(args.model).dual_view:
        raise CLIError(f"--view needs a dual-view model; --model {args.model} has a single view")
    state = _load_resume_state(args)
    _check_train_outputs(args, state)
    device = check_device(args.device)
    if args.dataset == "synthetic":
        check_model_memory(f"--size {args.size}", f"training on {args.size} x {2 * args.size} panoramas "
                           f"(--batch-size {args.batch_size})", args.size, 2 * args.size, model=args.model,
                           device=device, batch=args.batch_size, training=True)
    if args.restore_ckpt is not None:
        require_file(args.restore_ckpt, "--restore-ckpt")
    if args.threads:
        torch.set_num_threads(args.threads)
    rank, world, device = _init_distributed(device)
    main_rank = rank == 0
    torch.manual_seed(args.seed)
    # the model and its initial weights first: a --restore-ckpt that does not fit fails before the data loads
    model = build_model(args, mixed_precision=args.mixed_precision)
    if args.restore_ckpt:
        report = load_weights(model, args.restore_ckpt, "--restore-ckpt", args.model)
        if main_rank:
            print(f"restored {len(report.loaded)} tensors, copied {len(report.copied)}, left "
                  f"{len(report.missing)} at initialisation (from a {report.source} checkpoint)")
    if state is not None:  # the state's weights must fit --model before any data loads
        try:
            load_checkpoint(model, state["model"])
        except (KeyError, ValueError, TypeError) as exc:
            text = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
            raise CLIError(f"--resume {args.resume} does not fit --model {args.model}: {text}") from exc
    ds = _build_train_dataset(args)
    if args.augment:
        aug = getattr(data, "SphericalAugment", None)
        if aug is None:
            raise ImportError("this spherekit installation has no spherekit.data.SphericalAugment")
        ds.transform = aug()
    sampler: torch.utils.data.distributed.DistributedSampler | None = None
    if world > 1:
        sampler = torch.utils.data.distributed.DistributedSampler(ds, num_replicas=world, rank=rank, shuffle=True,
                                                                  seed=args.seed, drop_last=True)
    loader = torch.utils.data.DataLoader(ds, batch_size=args.batch_size, shuffle=sampler is None, sampler=sampler,
                                         drop_last=True, num_workers=args.num_workers,
                                         persistent_workers=args.num_workers > 0)
    model.to(device)
    net: nn.Module = model
    if world > 1:
        if device.startswith("cuda") and args.no_freeze_bn:
            # BatchNorm that trains must see the whole global batch (SyncBatchNorm needs CUDA)
            model = nn.SyncBatchNorm.convert_sync_batchnorm(model)
        net = DistributedDataParallel(model, device_ids=[torch.device(device).index] if device.startswith("cuda")
                                      else None)
    cfg = TrainConfig(steps=args.steps, lr=args.lr, weight_decay=args.weight_decay, iters=args.iters,
                      weighting=args.weighting,
                      mixed_precision=args.mixed_precision, add_noise=args.add_noise,
                      freeze_bn=not args.no_freeze_bn, save_dir=args.save_dir, save_every=args.save_every,
                      seed=args.seed + rank)
    bar = progress_bar(args.steps, desc="train", unit="step", disable=not main_rank)
    csv_file = open(args.csv, "a" if state is not None else "w", newline="") if args.csv and main_rank else None
    writer: Any = None
    last: dict[str, float] = {}

    def log(step: int, m: dict[str, float]) -> None:
        nonlocal writer
        last.update(m, step=step)
        bar.update(1)
        bar.set_postfix(loss=f"{m['loss']:.3f}", refresh=False)
        if csv_file is not None:
            if writer is None:
                writer = csv.DictWriter(csv_file, fieldnames=["step", *m])
                if csv_file.tell() == 0:
                    writer.writeheader()
            writer.writerow({"step": step, **m})
            csv_file.flush()
        if main_rank and (step % 100 == 0 or step == 1):
            bar.write(f"step {step}: loss {m['loss']:.4f} lr {m['lr']:.2e} " + " ".join(
                f"{k} {v:.3f}" for k, v in m.items() if k.endswith("epe")))

    try:
        if state is not None:
            bar.update(int(state["step"]))
        train(net, loader, cfg, callback=log, resume=state)
    finally:
        bar.close()
        if csv_file is not None:
            csv_file.close()
        if world > 1 and dist.is_initialized():
            dist.destroy_process_group()
    if main_rank:
        save = Path(args.save_dir)
        print(f"wrote {save / 'final.pth'} and {save / 'state.pth'} (step {args.steps}, --model {args.model}, "
              f"last loss {last.get('loss', float('nan')):.4f})" + (f"; log in {args.csv}" if args.csv else ""))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """`spherekit train --dataset mpf --root DIR --save-dir checkpoints [--model NAME] [--restore-ckpt raft-things.pth]`.

    The same as `spherekit train ...` (user errors are one line on stderr and exit code 2).
    Under `torchrun --nproc_per_node=N -m spherekit.cli.train ...` every process trains
    a `DistributedDataParallel` replica on its shard of the data (`--batch-size` per
    process); rank 0 prints, writes `--csv` and the checkpoints.

    Returns:
        The exit code.
    """
    return run_command("spherekit train", build_parser, run, list(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    raise SystemExit(main())
