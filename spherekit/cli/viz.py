"""`spherekit viz`: colour-code a flow file, optionally with an error map against a ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from spherekit.viz import ERROR_SCALE_PX, SATURATION_PERCENTILE

from ._common import (
    IMAGE_EXTENSIONS,
    CLIError,
    HelpFormatter,
    check_outputs,
    common_parent,
    create_parents,
    file_kind,
    float_option,
    is_kitti_flow,
    png_header,
    require_file,
    write_image,
)

__all__ = ["add_parser", "run", "write_flow_picture"]

EPILOG = """examples:
  spherekit viz flow.flo flow.png                       # Middlebury colour wheel, seam-continuous
  spherekit viz flow.flo flow.png --legend              # with the colour wheel and its radius in the picture
  spherekit viz flow.flo flow.png --max-radius 20       # fixed saturation radius (px) to compare images
  spherekit viz pred.flo pred.png --gt gt.flo           # also pred_error.png: EPE map on the KITTI scale
  spherekit viz pred.flo pred.png --gt gt.flo --error-metric sepe --legend   # angular error map, colour bar in mrad

Flow files: .flo, .pfm, .npy, .npz, KITTI 16-bit .png. Output: .png or .jpg."""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register `viz` on the `spherekit` subparsers."""
    p = sub.add_parser("viz", parents=[common_parent()], formatter_class=HelpFormatter, epilog=EPILOG,
                       help="colour-code a flow (and its error against a ground truth)",
                       description="Write the colour coding of a flow file and, with --gt, an endpoint-error "
                                   "map against a ground-truth flow.")
    p.add_argument("flow", metavar="FLOW", help="flow file (.flo, .pfm, .npy, .npz, KITTI .png)")
    p.add_argument("output", metavar="OUT", help="output image (.png or .jpg)")
    p.add_argument("--gt", metavar="GT", help="ground-truth flow: also write an error map")
    p.add_argument("--error-out", metavar="PATH",
                   help="where the error map goes (default: OUT with '_error' before the extension)")
    p.add_argument("--max-radius", type=float_option(0.0, exclusive=True), metavar="R",
                   help=f"flow magnitude (px) shown fully saturated (default: the {SATURATION_PERCENTILE:g}th "
                        "percentile of the magnitudes, pixels weighted by solid angle: "
                        "spherekit.viz.saturation_radius)")
    p.add_argument("--legend", action="store_true",
                   help="add the colour wheel with its saturation radius (flow) and a colour bar with the bin "
                        "edges and unit (error map) to the right of the pictures")
    p.add_argument("--error-metric", choices=("epe", "sepe"), default="epe",
                   help="error shown by the error map: endpoint error (px) or spherical endpoint error "
                        "(geodesic angle; colour bar in mrad) (default: epe)")
    p.add_argument("--error-scale", type=float_option(0.0, exclusive=True), default=ERROR_SCALE_PX, metavar="S",
                   help="error of one unit of the error-map bins: px for epe, equatorial pixels (2 pi / W rad) "
                        "for sepe (default: 1, as in spherekit demo)")
    p.set_defaults(handler=run)
    return p


FLOW_FORMATS = ".flo, .pfm, .npy, .npz or a KITTI flow .png (16-bit RGB, blue = the 0/1 validity flag)"
"""The flow files `spherekit viz` reads, as its messages name them."""


def _read(p: Path, what: str) -> np.ndarray:
    from spherekit.io import read_flow

    kind = file_kind(p, png="flow")
    if kind == "flow" and p.suffix.lower() == ".png" and png_header(p) is not None and not is_kitti_flow(p):
        kind = "image"  # a PNG picture (8-bit, grey, RGBA, or 16-bit without the validity flag)
    if kind != "flow":
        raise CLIError(f"{what} {p} is an image, not a flow; spherekit viz reads flow files: {FLOW_FORMATS}")
    return read_flow(p)


def write_flow_picture(path: str | Path, flow: np.ndarray, max_radius: float | None = None, *,
                       legend: bool = True) -> str:
    """Write the colour coding of a `(2, H, W)` flow (px) to the image `path`, as `spherekit viz` does.

    Args:
        path: output image (.png or .jpg).
        flow: `(2, H, W)` numpy flow, pixels.
        max_radius: magnitude (px) shown fully saturated; default `spherekit.viz.saturation_radius(flow)`.
        legend: add the colour wheel with its saturation radius (`flow_to_color(..., legend=True)`).

    Returns:
        The saturation radius as a reader needs it, e.g. `saturated at 5.04 px, the 95th percentile by solid angle`.
    """
    from spherekit.viz import flow_to_color, saturation_radius

    radius = saturation_radius(flow) if max_radius is None else max_radius
    write_image(path, np.asarray(flow_to_color(flow, max_radius=radius, legend=legend)))
    rule = "" if max_radius is not None else f", the {SATURATION_PERCENTILE:g}th percentile by solid angle"
    return f"saturated at {radius:.4g} px{rule}"


def run(args: argparse.Namespace) -> int:
    """Handler of `spherekit viz`."""
    from spherekit.metrics import epe, sepe
    from spherekit.viz import error_map

    out = Path(args.output)
    if out.suffix.lower() not in IMAGE_EXTENSIONS:
        raise CLIError(f"OUT must be a .png or .jpg image, got {out.name}")
    outputs = {"OUT": out}
    if args.gt is not None:
        err_out = Path(args.error_out) if args.error_out else out.with_name(f"{out.stem}_error{out.suffix}")
        if err_out.suffix.lower() not in IMAGE_EXTENSIONS:
            raise CLIError(f"--error-out must be a .png or .jpg image, got {err_out.name}")
        outputs["--error-out" if args.error_out else "the error map (--error-out)"] = err_out
    elif args.error_out:
        raise CLIError("--error-out needs --gt")
    flow_path = require_file(args.flow, "FLOW")
    gt_path = None if args.gt is None else require_file(args.gt, "--gt")
    check_outputs(outputs, inputs={"FLOW": flow_path, "--gt": gt_path}, force=args.force)
    flow = _read(flow_path, "FLOW")
    gt = None
    if gt_path is not None:
        gt = _read(gt_path, "--gt")
        if gt.shape != flow.shape:
            raise CLIError(f"FLOW and GT differ in size: {flow.shape[1]}x{flow.shape[2]} vs "
                           f"{gt.shape[1]}x{gt.shape[2]} (H x W)")
    finite = np.isfinite(flow).all(0)
    create_parents(outputs.values())
    saturation = write_flow_picture(out, flow, args.max_radius, legend=args.legend)
    H, W = flow.shape[1:]
    print(f"wrote {out} (flow {H}x{W}, {saturation})")
    if gt is not None:
        valid = finite & np.isfinite(gt).all(0)
        write_image(err_out, np.asarray(error_map(flow, gt, valid=valid, scale_px=args.error_scale,
                                                     metric=args.error_metric, legend=args.legend)))
        if args.error_metric == "epe":
            err, name, unit = epe(flow, gt), "EPE", "px"
        else:
            err, name, unit = 1000.0 * sepe(flow, gt), "SEPE", "mrad"
        mean = float(err[valid].mean()) if valid.any() else float("nan")
        print(f"wrote {err_out} ({name} map; mean {name} {mean:.4g} {unit} over {int(valid.sum())} "
              f"valid pixels, unweighted)")
    return 0
