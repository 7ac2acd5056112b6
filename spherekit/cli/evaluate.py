"""`spherekit evaluate --checkpoint CKPT --dataset NAME`: a flow model's metrics on a panoramic flow dataset.

The command line of [`evaluate`][spherekit.flow.training.evaluation.evaluate]; every option is
checked (one line naming it, exit code 2) before the checkpoint is loaded.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .._files import atomic_write
from ..data import dataset_spec, list_datasets
from ..flow.inference import valid_size
from ..flow.models.registry import model_spec
from ..flow.training.evaluation import build_dataset, evaluate
from ..metrics import PROTOCOLS
from ._common import CLIError, check_outputs, create_parents, int_option, run_command, write_per_image_csv
from ._flow_args import (
    build_model,
    check_device,
    check_model_memory,
    check_weights_option,
    load_weights,
)
from ._flow_options import add_device_argument, add_model_arguments

__all__ = ["build_parser", "check_dataset_options", "main", "run"]


def build_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the options of `spherekit evaluate` to `parser` (a `spherekit.cli` parser; see `run_command`)."""
    parser.description = ("Evaluate a flow model's checkpoint (any registered model, see --model) on a panoramic "
                          "flow dataset.")
    parser.epilog = ("examples:\n  spherekit evaluate --checkpoint city.pth --dataset mpf --root data/MPF --scene City\n"
                     "  spherekit evaluate --checkpoint ckpt/final.pth --dataset synthetic --size 128 --limit 10 "
                     "--json metrics.json")
    parser.add_argument("--checkpoint", default=None, help="the weights to evaluate (.pth); required for a learned "
                                                           "--model, refused for a weight-free one (tanimg-dis, ...)")
    parser.add_argument("--dataset", choices=list_datasets(), required=True,
                        help="'synthetic': spherekit.data.SyntheticPanoramaDataset (no files needed)")
    parser.add_argument("--root", default=None, help="dataset root folder (mpf, flowscape)")
    parser.add_argument("--size", type=int_option(8), default=256, help="synthetic: ERP height (width 2H)")
    parser.add_argument("--synthetic-length", type=int_option(1), default=100, help="synthetic: number of pairs")
    parser.add_argument("--seed", type=int_option(0), default=54321, help="synthetic: dataset seed")
    parser.add_argument("--scene", default=None, help="MPF: City/EFT/all; FlowScape: cloud/fog/rain/sunny/all")
    parser.add_argument("--split", default="test")
    add_model_arguments(parser)
    parser.add_argument("--protocol", choices=tuple(PROTOCOLS), default="prior",
                        help="metrics protocol (spherekit.metrics.PROTOCOLS; default: prior)")
    parser.add_argument("--iters", type=int_option(1), default=12, help="refinement iterations (default: 12)")
    parser.add_argument("--limit", type=int_option(1), default=None, help="evaluate only the first N pairs")
    parser.add_argument("--orthogonal", action="store_true", help="also score the orthogonal branch")
    add_device_argument(parser)
    parser.add_argument("--json", metavar="OUT", help="write the metrics as JSON")
    parser.add_argument("--csv", metavar="OUT", help="write one row per image and region (primitive branch)")
    return parser


def check_dataset_options(args: argparse.Namespace) -> None:
    """`CLIError` for a file dataset without an existing `--root` folder (`spherekit train` and `evaluate`)."""
    if not dataset_spec(args.dataset).needs_root:
        if args.root:
            raise CLIError(f"--dataset {args.dataset} reads no files, so it takes no --root (got {args.root})")
        return
    if not args.root:
        raise CLIError(f"--root is required for --dataset {args.dataset}")
    root = Path(args.root)
    if not root.is_dir():
        raise CLIError(f"--root {root} {'is not a folder' if root.exists() else 'not found'}")


def run(args: argparse.Namespace) -> int:
    """Run `spherekit evaluate` from parsed options: every option is checked before the checkpoint is loaded."""
    check_weights_option(args.model, "--checkpoint", args.checkpoint, required=True)
    check_dataset_options(args)
    if args.orthogonal and not model_spec(args.model).dual_view:
        raise CLIError(f"--orthogonal needs a dual-view model; --model {args.model} has a single view")
    check_outputs({"--json": args.json, "--csv": args.csv}, inputs={"--checkpoint": args.checkpoint},
                  force=args.force)
    device = check_device(args.device)
    if args.dataset == "synthetic":
        H, W = valid_size(args.size, 2 * args.size, args.geometry)
        check_model_memory(f"--size {args.size}", f"evaluating on {args.size} x {2 * args.size} panoramas", H, W,
                           model=args.model, device=device)
    model = build_model(args)
    ds = build_dataset(args.dataset, args.root, args.split, args.scene, orthogonal=args.orthogonal,
                       size=args.size, length=args.synthetic_length, seed=args.seed)
    if args.checkpoint is not None:
        load_weights(model, args.checkpoint, "--checkpoint", args.model)
    model.to(device)
    per_image: list[Any] | None = [] if args.csv else None
    t0 = time.perf_counter()
    res = evaluate(model, ds, iters=args.iters, protocol=args.protocol, limit=args.limit,
                   orthogonal=args.orthogonal, per_image=per_image, progress=sys.stderr.isatty())
    seconds = time.perf_counter() - t0
    results = res if isinstance(res, tuple) else (res,)
    report: dict[str, Any] = {}
    for name, r in zip(("primitive", "orthogonal"), results, strict=False):
        print(f"[{name}]\n{r}")
        report[name] = {"values": r.values, "counts": r.counts}
    images = results[0].counts["all"]["images"]
    print(f"evaluated --model {args.model} on {images} pair(s) of {args.dataset} in {seconds:.1f} s")
    create_parents(p for p in (args.json, args.csv) if p)
    if args.json:
        with atomic_write(args.json, "w") as f:
            f.write(json.dumps(report, indent=2))
        print(f"wrote {args.json}")
    if args.csv:
        ids = getattr(ds, "sample_names", None)
        names = [ids[i] if ids is not None and i < len(ids) else str(i) for i in range(len(per_image or []))]
        write_per_image_csv(args.csv, names, per_image or [])
        print(f"wrote {args.csv} ({len(names)} image(s))")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """`spherekit evaluate --checkpoint CKPT --dataset mpf --root DIR`: print (and save) the metrics.

    The same as `spherekit evaluate ...`: user errors are one line on stderr and exit code 2.

    Returns:
        The exit code.
    """
    return run_command("spherekit evaluate", build_parser, run, list(sys.argv[1:] if argv is None else argv))
