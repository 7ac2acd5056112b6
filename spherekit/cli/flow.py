"""`spherekit flow IMAGE1 IMAGE2 OUT`: the flow between two ERP panoramas, with a registered flow model.

The command line of [`estimate_flow`][spherekit.flow.inference.estimate_flow]; every option is
checked (one line naming it, exit code 2) before the model is built.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from ..errors import InputError
from ..flow.inference import FITS, estimate_flow, valid_size
from ..flow.models.registry import model_spec
from ..io import FLOW_EXTENSIONS, read_image, write_flow
from ._common import CLIError, check_outputs, create_parents, int_option, require_file, run_command
from ._flow_args import (
    DEFAULT_MODEL,
    WEIGHT_FREE_MODEL,
    add_device_argument,
    add_model_arguments,
    build_model,
    check_device,
    check_model_memory,
    check_weights_option,
    iteration_progress,
    load_weights,
)
from .frames import check_frame_pair, erp_aspect_warning

__all__ = ["build_parser", "main", "run"]


def _read_rgb(path: str | Path, label: str = "IMAGE") -> tuple[torch.Tensor, tuple[int, int, int]]:
    """An image file, read by `spherekit.io.read_image`, as the `(3, H, W)` float32 RGB tensor in `[0, 255]`.

    Grey images are repeated into the three channels and alpha is dropped; 16-bit PNGs keep
    their precision (scaled to `[0, 255]`). A missing or unreadable file is a `CLIError` naming `label`.
    Also returns the frame's `(C, H, W)` for `check_frame_pair`: `C` is 1 for grey (with or without
    alpha), 3 for colour.
    """
    p = require_file(path, label)
    try:
        img = read_image(p)
    except InputError as exc:  # an ImageFileError, or a file extension that is not an image's
        raise CLIError(f"{label} {p} is not a readable image ({exc})") from exc
    rgb = (np.repeat(img[:1], 3, axis=0) if img.shape[0] < 3 else img[:3]).astype(np.float32)
    if img.dtype == np.uint16:
        rgb *= np.float32(255.0 / 65535.0)
    return torch.from_numpy(rgb), (1 if img.shape[0] < 3 else 3, img.shape[1], img.shape[2])


def build_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the options of `spherekit flow` to `parser` (a `spherekit.cli` parser; see `run_command`)."""
    parser.description = ("Estimate optical flow between two ERP panoramas with a registered flow model "
                          "(see --model).")
    parser.epilog = ("examples:\n  spherekit flow frame1.png frame2.png flow.flo                  # tanimg-dis, no weights\n"
                     "  spherekit flow frame1.png frame2.png flow.flo --checkpoint prior_raft_city.pth\n"
                     "  spherekit flow frame1.png frame2.png flow.flo --model gma --geometry official "
                     "--checkpoint gma-things.pth --png flow.png")
    parser.add_argument("image1", metavar="IMAGE1", help="first frame (ERP image: .png, .jpg, ...)")
    parser.add_argument("image2", metavar="IMAGE2", help="second frame, same size")
    parser.add_argument("output", metavar="OUT", help=f"flow file ({', '.join(FLOW_EXTENSIONS)})")
    parser.add_argument("--checkpoint", help="official or spherekit checkpoint (.pth) of a learned --model (default "
                                             "then: prior-raft); a learned model without one has random weights (a "
                                             "warning says so) - useful only to test a set-up")
    parser.add_argument("--fit", choices=FITS, default=None,
                        help="bring the images to a valid size by resizing (default, spherical geometry) or by "
                             "padding to multiples of 8 (default for --geometry official)")
    add_model_arguments(parser, default=None,
                        default_help=f"{WEIGHT_FREE_MODEL} without --checkpoint, {DEFAULT_MODEL} with one")
    parser.add_argument("--iters", type=int_option(1), default=12, help="refinement iterations (default: 12)")
    add_device_argument(parser)
    parser.add_argument("--orthogonal", metavar="OUT_B",
                        help="also write the second-branch flow of a dual-view model (view-B pixels)")
    parser.add_argument("--png", metavar="OUT_PNG",
                        help="also write the colour coding of the flow with its colour wheel and saturation radius "
                             "(as spherekit viz --legend)")
    return parser


def run(args: argparse.Namespace) -> int:
    """Run `spherekit flow` from parsed options: every option is checked before the model is built.

    Without `--model`: `tanimg-dis` (weight-free) without `--checkpoint`, `prior-raft` with one.
    """
    chosen = args.model is None and not args.checkpoint
    if args.model is None:
        args.model = DEFAULT_MODEL if args.checkpoint else WEIGHT_FREE_MODEL
    check_weights_option(args.model, "--checkpoint", args.checkpoint, required=False)
    learned = model_spec(args.model).learned
    for label, value in (("OUT", args.output), ("--orthogonal", args.orthogonal)):
        if value is not None and Path(value).suffix.lower() not in FLOW_EXTENSIONS:
            raise CLIError(f"{label} must be a flow file ({', '.join(FLOW_EXTENSIONS)}), got {value}")
    if args.png is not None and Path(args.png).suffix.lower() != ".png":
        raise CLIError(f"--png must be a .png file, got {args.png}")
    if args.orthogonal and not model_spec(args.model).dual_view:
        raise CLIError(f"--orthogonal needs a dual-view model; --model {args.model} has a single view")
    p1, p2 = Path(args.image1), Path(args.image2)
    (im1, shape1), (im2, shape2) = _read_rgb(p1, "IMAGE1"), _read_rgb(p2, "IMAGE2")
    check_frame_pair(shape1, shape2)
    outputs = {"OUT": args.output, "--orthogonal": args.orthogonal, "--png": args.png}
    check_outputs(outputs, inputs={"IMAGE1": p1, "IMAGE2": p2, "--checkpoint": args.checkpoint}, force=args.force)
    device = check_device(args.device)
    H, W = shape1[1:]
    Hm, Wm = valid_size(H, W, args.geometry)
    check_model_memory("IMAGE1", f"estimating the flow of {H} x {W} panoramas (run at {Hm} x {Wm})", Hm, Wm,
                       model=args.model, device=device, corr=args.corr)
    aspect = erp_aspect_warning(H, W)
    if aspect is not None:
        print(f"spherekit flow: warning: {aspect}", file=sys.stderr)
    model = build_model(args)
    if chosen:
        print(f"spherekit flow: no --model or --checkpoint given: using {args.model} "
              f"({model_spec(args.model).description.split(' (')[0]})", file=sys.stderr)
    if args.checkpoint:
        load_weights(model, args.checkpoint, "--checkpoint", args.model)
    elif learned:
        print("spherekit flow: warning: no --checkpoint given, the network has random weights and its flow is "
              "meaningless", file=sys.stderr)
    model.to(device)
    t0 = time.perf_counter()
    with iteration_progress(model, args.iters, "flow") if learned else contextlib.nullcontext():
        result = estimate_flow(model, im1, im2, iters=args.iters, orthogonal=bool(args.orthogonal), fit=args.fit)
    seconds = time.perf_counter() - t0
    flows = result if isinstance(result, tuple) else (result,)
    create_parents(p for p in outputs.values() if p is not None)
    written = [Path(args.output)] + ([Path(args.orthogonal)] if args.orthogonal else [])
    for p, f in zip(written, flows, strict=True):
        write_flow(p, f.cpu())
    its = f"{args.iters} iteration{'s' if args.iters != 1 else ''}" if learned else "weight-free"
    print(f"wrote {written[0]} (flow {H}x{W}, --model {args.model}, {its}, {seconds:.1f} s)")
    if args.orthogonal:
        print(f"wrote {written[1]} (second-branch flow, view-B pixels)")
    if args.png:
        from .viz import write_flow_picture

        saturation = write_flow_picture(args.png, flows[0].cpu().numpy())
        print(f"wrote {args.png} (colour coding of {written[0].name} with its colour wheel, {saturation})")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """`spherekit flow IMAGE1 IMAGE2 OUT --checkpoint CKPT`: write the estimated flow (any spherekit flow format).

    The same as `spherekit flow ...`: user errors are one line on stderr and exit code 2.

    Returns:
        The exit code.
    """
    return run_command("spherekit flow", build_parser, run, list(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    raise SystemExit(main())
