"""The work of `spherekit flow` (`spherekit.cli.flow` declares its options): read, check, estimate, write."""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

import numpy as np
import torch

from ..errors import InputError
from ..flow.inference import estimate_flow, valid_size
from ..flow.models.registry import model_spec
from ..io import FLOW_EXTENSIONS, read_image, write_flow
from ._common import CLIError, check_outputs, create_parents, require_file
from ._flow_args import (
    build_model,
    check_device,
    check_model_memory,
    check_weights_option,
    iteration_progress,
    load_weights,
)
from ._flow_options import DEFAULT_MODEL, WEIGHT_FREE_MODEL
from .frames import check_frame_pair, erp_aspect_warning

__all__ = ["run_flow"]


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


def run_flow(args: argparse.Namespace) -> int:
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


