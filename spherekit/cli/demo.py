"""`spherekit demo`: the main job on built-in data, no arguments needed.

Renders a synthetic panoramic frame pair with exact ground-truth flow
([`spherekit.data.render_pair`][spherekit.data.render.render_pair]), writes the orthogonal view, colour
codings of the flow in both views, converts the flow between the views and
back (reporting the errors), evaluates a perturbed flow against the ground
truth with EPE and SEPE by region, plots the error against latitude and prints
a short report. Needs numpy, scipy, pillow and matplotlib only (no torch). Where torch
and OpenCV are installed it also estimates the flow with the weight-free `tanimg-dis`
(OpenCV's DIS on tangent images, the default of `spherekit flow`) and prints its errors
against the exact flow.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, cast

import numpy as np

from ._common import (
    CLIError,
    HelpFormatter,
    check_memory,
    check_output_folder,
    check_outputs,
    common_parent,
    int_option,
    write_image,
)

__all__ = ["add_parser", "run", "run_demo", "DEFAULT_OUT", "DEFAULT_SIZE", "OUTPUT_FILES"]

DEFAULT_OUT = "spherekit_demo"
DEFAULT_SIZE = 256
BYTES_PER_PIXEL = 400
"""Peak memory of the demo per panorama pixel (measured: about 360 bytes), for the size check."""

OUTPUT_FILES: dict[str, str] = {
    "image1.png": "frame 1 (primitive view)",
    "image2.png": "frame 2 (camera rotated and moved)",
    "image1_orthogonal.png": "frame 1 in the PriOr orthogonal view (rotate_erp by R_ORTHO)",
    "flow.flo": "exact ground-truth flow, primitive view",
    "flow_orthogonal.flo": "exact ground-truth flow, orthogonal view",
    "flow.png": "colour coding of the primitive-view flow, with its colour wheel and radius",
    "flow_orthogonal.png": "colour coding of the orthogonal-view flow (same scale)",
    "pred.flo": "a perturbed 'prediction' of the primitive-view flow",
    "pred_error.png": "EPE map of the prediction (KITTI palette), with its colour bar in px",
    "pred_error_sepe.png": "SEPE map of the prediction (same bins in equatorial px), colour bar in mrad",
    "error_vs_latitude.png": "mean EPE and angular error of the prediction per latitude band",
}
"""What the demo writes into the output folder, and what each file holds."""

EPILOG = """examples:
  spherekit demo                          # writes spherekit_demo/ (256 x 512)
  spherekit demo --out /tmp/demo --size 128
  spherekit demo --force                  # run again over an existing spherekit_demo/

Then try the other commands on its files, e.g.
  spherekit viz spherekit_demo/pred.flo pred.png --gt spherekit_demo/flow.flo"""

# The demo's camera motion: a pan and tilt plus a small step forward and sideways.
_ROTATION_DEG = (6.0, 3.0, 0.0)  # intrinsic z-y-x (yaw, pitch, roll)
_TRANSLATION_M = (0.12, 0.05, 0.0)
_NOISE_PX = 0.5


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register `demo` on the `spherekit` subparsers."""
    p = sub.add_parser("demo", parents=[common_parent()], formatter_class=HelpFormatter, epilog=EPILOG,
                       help="the main job on built-in data (renders, converts, evaluates, plots)",
                       description="Render a synthetic panoramic pair with exact flow, write the orthogonal "
                                   "view and both flows, convert the flow between the views and back, "
                                   "evaluate a perturbed flow by region, and plot error vs latitude.")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output folder (default: {DEFAULT_OUT}/)")
    p.add_argument("--size", type=int_option(8), default=DEFAULT_SIZE, metavar="H",
                   help=f"panorama height >= 8; the width is 2H (default: {DEFAULT_SIZE})")
    p.add_argument("--seed", type=int_option(0), default=0, help="scene and perturbation seed >= 0 (default: 0)")
    p.set_defaults(handler=run)
    return p


def _to_uint8(image: np.ndarray) -> np.ndarray:
    return np.round(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)


def _epe_stats(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    from spherekit.metrics import epe

    e = epe(np.asarray(a, np.float64), np.asarray(b, np.float64), wrap=True)
    return {"mean": float(e.mean()), "p99": float(np.percentile(e, 99)), "max": float(e.max())}


def run_demo(out: Path, size: int = DEFAULT_SIZE, *, seed: int = 0, force: bool = False,
             echo: Any = print) -> dict[str, Any]:
    """Run the demo into the folder `out` and return its numbers.

    Args:
        out: output folder (created).
        size: panorama height `H`; the width is `2H`.
        seed: scene and perturbation seed.
        force: overwrite files of an earlier run.
        echo: called with each report line (`print` by default).

    Returns:
        A dict with `files` (paths written), `size` `(H, W)`, `conversion`
        and `round_trip` EPE statistics (px), `metrics` (region → values),
        `dis` (the region metrics of `tanimg-dis`'s flow, or the reason it did not run)
        and `seconds` (wall time per step).
    """
    import spherekit as sk
    from spherekit.data import render_pair
    from spherekit.flowfields import flow_to_orthogonal, flow_to_primitive
    from spherekit.io import write_flow
    from spherekit.viz import add_title, error_map, flow_to_color, saturation_radius

    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 8:
        raise CLIError(f"--size must be an integer >= 8, got {size!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise CLIError(f"--seed must be an integer >= 0, got {seed!r}")
    H, W = int(size), 2 * int(size)
    check_memory(f"--size {H}", f"the demo on a {H} x {W} panorama", BYTES_PER_PIXEL * H * W)
    out = check_output_folder("--out", out)
    paths = {name: out / name for name in OUTPUT_FILES}
    check_outputs([("--out", p) for p in paths.values()], force=force)
    out.mkdir(parents=True, exist_ok=True)
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()

    Q = np.asarray(sk.euler_to_matrix(np.array(_ROTATION_DEG), "zyx", frame="intrinsic", degrees=True))
    pair = render_pair(H, W, rotation=Q, translation=np.array(_TRANSLATION_M), seed=seed)
    flow = pair["flow"].astype(np.float64)
    flow_o = pair["flow_orthogonal"].astype(np.float64)
    seconds["render"] = time.perf_counter() - t0

    t = time.perf_counter()
    image1 = _to_uint8(pair["image1"])
    write_image(paths["image1.png"], image1)
    write_image(paths["image2.png"], _to_uint8(pair["image2"]))
    write_image(paths["image1_orthogonal.png"], sk.orthogonal_view(image1))
    write_flow(paths["flow.flo"], flow)
    write_flow(paths["flow_orthogonal.flo"], flow_o)
    # one colour scale for both views, by the library's default rule over both flows
    radius = saturation_radius(np.stack([flow, flow_o]))
    write_image(paths["flow.png"], add_title(flow_to_color(flow, max_radius=radius, legend=True),
                                             "ground-truth flow, primitive view"))
    write_image(paths["flow_orthogonal.png"], add_title(flow_to_color(flow_o, max_radius=radius, legend=True),
                                                        "ground-truth flow, orthogonal view (same scale)"))
    seconds["views"] = time.perf_counter() - t

    t = time.perf_counter()
    converted = np.asarray(flow_to_orthogonal(flow))
    back = np.asarray(flow_to_primitive(converted))
    conversion = _epe_stats(converted, flow_o)
    round_trip = _epe_stats(back, flow)
    seconds["convert"] = time.perf_counter() - t

    t = time.perf_counter()
    rng = np.random.default_rng(seed)
    # rounded to float32 as pred.flo stores it: the pictures and numbers are those of the file
    pred = (flow + rng.normal(0.0, _NOISE_PX, size=flow.shape)).astype(np.float32).astype(np.float64)
    write_flow(paths["pred.flo"], pred)
    write_image(paths["pred_error.png"], add_title(error_map(pred, flow, valid=pair["valid"], legend=True),
                                                   f"EPE of pred.flo ({_NOISE_PX} px noise per component)"))
    write_image(paths["pred_error_sepe.png"],
                add_title(error_map(pred, flow, valid=pair["valid"], metric="sepe", legend=True),
                          "SEPE of pred.flo: smaller angles near the poles"))
    metrics = _region_metrics(pred, flow, pair["valid"])
    seconds["evaluate"] = time.perf_counter() - t

    t = time.perf_counter()
    dis = _dis_metrics(pair, flow)
    seconds["tanimg-dis"] = time.perf_counter() - t

    t = time.perf_counter()
    plotted = _plot(pred, flow, pair["valid"], paths["error_vs_latitude.png"])
    seconds["plot"] = time.perf_counter() - t
    seconds["total"] = time.perf_counter() - t0

    files = [p for name, p in paths.items() if name != "error_vs_latitude.png" or plotted]
    result = {"files": files, "size": (H, W), "conversion": conversion, "round_trip": round_trip,
              "metrics": metrics, "dis": dis, "seconds": seconds, "max_flow_px": radius}
    _report(result, out, plotted, echo)
    return result


def _dis_metrics(pair: dict[str, Any], flow: np.ndarray) -> Any:
    """The region metrics of the weight-free `tanimg-dis` on the rendered pair, or why it could not run (a str)."""
    try:
        import cv2  # noqa: F401
        import torch
    except ImportError:
        return 'skipped: it needs torch and OpenCV (pip install "spherekit[torch,dis]")'
    from spherekit.flow import estimate_flow, get_model

    im1, im2 = (torch.from_numpy(np.ascontiguousarray(pair[k], dtype=np.float32)) * 255.0 for k in ("image1", "image2"))
    pred = cast(torch.Tensor, estimate_flow(get_model("tanimg-dis"), im1, im2))  # one flow: orthogonal=False
    return _region_metrics(pred.numpy().astype(np.float64), flow, pair["valid"])


def _region_metrics(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> Any:
    """EPE (px), SEPE (mrad), px1/3/5 and Fl by region (PriOr-Flow protocol) of one prediction."""
    from spherekit.metrics import flow_metrics

    return flow_metrics(pred, gt, valid=valid, protocol="prior")


def _plot(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray, path: Path) -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    from spherekit.viz import plot_error_vs_latitude

    ax = plot_error_vs_latitude(pred, gt, path=None, valid=valid, label="perturbed flow")
    ax.set_title(f"{_NOISE_PX} px noise in every pixel: equal EPE, smaller angle near the poles", fontsize=9)
    for a in ax.figure.axes:  # EPE axis and the twin angular axis
        a.set_ylim(bottom=0.0)
    # both curves lie in the upper half once the axes start at 0: the legend goes below them
    handles = [h for a in ax.figure.axes for h in a.get_legend_handles_labels()[0]]
    ax.legend(handles=handles, loc="lower center", fontsize="small")
    from spherekit.viz import save_figure

    save_figure(ax.figure, path)
    return True


def _report(result: dict[str, Any], out: Path, plotted: bool, echo: Any) -> None:
    from spherekit.viz import SATURATION_PERCENTILE

    H, W = result["size"]
    echo(f"spherekit demo: synthetic room, {H} x {W} ERP, camera turned {_ROTATION_DEG[0]:g} deg / "
         f"{_ROTATION_DEG[1]:g} deg (yaw/pitch) and moved {np.linalg.norm(_TRANSLATION_M):.2f} m "
         f"(flow colours saturate at {result['max_flow_px']:.3g} px, the {SATURATION_PERCENTILE:g}th percentile "
         "by solid angle of both views)")
    echo(f"wrote {len(result['files'])} files to {out}/:")
    for p in result["files"]:
        echo(f"  {p.name:<24} {OUTPUT_FILES[p.name]}")
    if not plotted:
        echo("  (error_vs_latitude.png skipped: matplotlib is not installed)")
    c, r = result["conversion"], result["round_trip"]
    echo(f"flow conversion primitive -> orthogonal vs the rendered orthogonal ground truth: "
         f"mean EPE {c['mean']:.4f} px, 99% {c['p99']:.4f} px, max {c['max']:.3f} px")
    echo(f"round trip primitive -> orthogonal -> primitive: mean EPE {r['mean']:.4f} px, "
         f"99% {r['p99']:.4f} px, max {r['max']:.3f} px")
    echo(_metrics_table(result["metrics"]))
    if isinstance(result["dis"], str):
        echo(f"tanimg-dis (weight-free flow estimate, the default of spherekit flow): {result['dis']}")
    else:
        from .eval import format_table

        echo("tanimg-dis (OpenCV DIS on 80 tangent images, weight-free; the default of spherekit flow) vs ground "
             "truth, PriOr-Flow protocol:\n" + format_table(result["dis"]))
    s = result["seconds"]
    echo(f"time: {s['total']:.2f} s (render {s['render']:.2f}, views {s['views']:.2f}, convert {s['convert']:.2f}, "
         f"evaluate {s['evaluate']:.2f}, tanimg-dis {s['tanimg-dis']:.2f}, plot {s['plot']:.2f})")


def _metrics_table(metrics: Any) -> str:
    from .eval import format_table

    return f"perturbed flow ({_NOISE_PX} px Gaussian noise per component) vs ground truth, PriOr-Flow protocol:\n" \
           + format_table(metrics)


def run(args: argparse.Namespace) -> int:
    """Handler of `spherekit demo`: holds `--out` while it runs, so a second demo into it stops (`claim_folder`)."""
    from spherekit._files import claim_folder

    out = check_output_folder("--out", args.out)
    with claim_folder(out):
        run_demo(out, args.size, seed=args.seed, force=args.force)
    return 0
