"""`spherekit eval`: metrics of predicted flows against ground truth, by region, in a protocol's units."""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ._common import (
    CLIError,
    HelpFormatter,
    check_outputs,
    common_parent,
    create_parents,
    file_kind,
    iter_files,
    progress,
    write_per_image_csv,
)

__all__ = ["add_parser", "run", "pair_files", "pair_inputs", "format_table", "metric_units"]

EPILOG = """examples:
  spherekit eval pred.flo gt.flo                                     # one flow, PriOr-Flow protocol
  spherekit eval predictions/ ground_truth/ --protocol spherekit     # area-weighted, exact endpoints
  spherekit eval predictions/ ground_truth/ --protocol mpf --csv per_image.csv
  spherekit eval predictions/ ground_truth/ --protocol tanimg --regions all,poles

PRED and GT are two flow files or two folders. Files of folders are paired by their path
relative to each folder without the extension (pred/a/0001.flo pairs with gt/a/0001.pfm);
both folders must hold the same names.
Flow files: .flo, .pfm, .npy, .npz, KITTI 16-bit .png (invalid pixels are excluded)."""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register `eval` on the `spherekit` subparsers."""
    from spherekit.metrics import PROTOCOLS

    p = sub.add_parser("eval", parents=[common_parent()], formatter_class=HelpFormatter, epilog=EPILOG,
                       help="EPE / SEPE of predicted flows by region (All / Equator / Poles)",
                       description="Evaluate predicted flows against ground truth with a published protocol "
                                   "and print the table by region; optionally write per-image rows to a CSV.")
    p.add_argument("pred", metavar="PRED", help="predicted flow file, or folder of predicted flows")
    p.add_argument("gt", metavar="GT", help="ground-truth flow file, or folder of ground-truth flows")
    p.add_argument("--protocol", choices=tuple(PROTOCOLS), default="prior",
                   help="metric definitions, units and aggregation (spherekit.metrics.PROTOCOLS): "
                        + "; ".join(f"{name}: {proto.reference.split(';')[0]}" for name, proto in PROTOCOLS.items())
                        + " (default: prior)")
    p.add_argument("--regions", metavar="LIST",
                   help="comma-separated regions among all, equator, poles, center (default: all, equator, poles "
                        "and the protocol's own)")
    p.add_argument("--csv", metavar="F", help="write one row per image (and region) to this CSV file")
    p.set_defaults(handler=run)
    return p


def pair_files(pred_dir: Path, gt_dir: Path) -> list[tuple[str, Path, Path]]:
    """Pair the flow files of two folders by relative path without extension.

    Returns:
        `(name, pred_path, gt_path)` sorted by name.

    Raises:
        CLIError: a folder holds no flows, a name appears twice in one folder
            (`a.flo` and `a.pfm`), or the two sets of names differ.
    """
    from spherekit.io import FLOW_EXTENSIONS

    def index(root: Path, what: str) -> dict[str, Path]:
        files, _ = iter_files(root, FLOW_EXTENSIONS)
        if not files:
            raise CLIError(f"no flow files ({', '.join(FLOW_EXTENSIONS)}) in {what} {root}")
        out: dict[str, Path] = {}
        for rel in files:
            key = rel.with_suffix("").as_posix()
            if key in out:
                raise CLIError(f"{what} {root} holds two flows named {key!r}: {out[key].name} and {rel.name}")
            out[key] = root / rel
        return out

    preds, gts = index(pred_dir, "PRED"), index(gt_dir, "GT")
    missing, extra = sorted(set(gts) - set(preds)), sorted(set(preds) - set(gts))
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"{len(missing)} ground truth(s) without a prediction (e.g. {missing[0]!r})")
        if extra:
            parts.append(f"{len(extra)} prediction(s) without a ground truth (e.g. {extra[0]!r})")
        raise CLIError(f"PRED and GT hold different flows: {'; '.join(parts)}")
    return [(k, preds[k], gts[k]) for k in sorted(gts)]


def pair_inputs(pred: Path, gt: Path) -> list[tuple[str, Path, Path]]:
    """The `(name, pred_path, gt_path)` pairs of two flow files (one pair) or of two folders (`pair_files`).

    Raises:
        CLIError: a path is missing, one is a file and the other a folder, or a file is not a flow file.
    """
    from spherekit.io import FLOW_EXTENSIONS

    for label, p in (("PRED", pred), ("GT", gt)):
        if not p.exists():
            raise CLIError(f"{label} not found: {p}")
    if pred.is_dir() and gt.is_dir():
        return pair_files(pred, gt)
    if pred.is_dir() or gt.is_dir():
        kinds = " and ".join(f"{label} {p} is a {'folder' if p.is_dir() else 'file'}"
                             for label, p in (("PRED", pred), ("GT", gt)))
        raise CLIError(f"PRED and GT must be two flow files or two folders; {kinds}")
    for label, p in (("PRED", pred), ("GT", gt)):
        if p.suffix.lower() not in FLOW_EXTENSIONS or file_kind(p, png="flow") != "flow":
            raise CLIError(f"{label} {p} is not a flow file ({', '.join(FLOW_EXTENSIONS)}; .png: KITTI)")
    return [(pred.stem, pred, gt)]


def _fmt(v: float) -> str:
    return "nan" if not math.isfinite(v) else f"{v:.4f}"


def metric_units(protocol: Any) -> dict[str, str]:
    """Unit of each metric under a [`spherekit.metrics.Protocol`][spherekit.metrics.protocols.Protocol] (for table
    headers and CSV columns)."""
    return {"epe": "px", "sepe": protocol.unit, "px1": "fraction", "px3": "fraction", "px5": "fraction",
            "fl_all": "fraction"}


def format_table(metrics: Any, units: Mapping[str, str] | None = None) -> str:
    """A plain-text table: one row per region, one column per metric.

    Args:
        metrics: a [`spherekit.metrics.FlowMetrics`][spherekit.metrics.accumulator.FlowMetrics] (its protocol gives the
            units) or a mapping region name → metric name → value.
        units: metric name → unit shown in the header (default: from the protocol).

    Examples:
        >>> print(format_table({"all": {"epe": 1.0, "sepe": 0.5}, "poles": {"epe": 2.0, "sepe": 0.25}},
        ...                    units={"epe": "px", "sepe": "rad"}))
        region  epe (px)  sepe (rad)
        all       1.0000      0.5000
        poles     2.0000      0.2500
    """
    if hasattr(metrics, "protocol") and hasattr(metrics, "values"):
        units = metric_units(metrics.protocol) if units is None else units
        metrics = metrics.values
    regions = list(metrics)
    names = list(dict.fromkeys(k for r in regions for k in metrics[r]))
    units = {k: v for k, v in (units or {}).items() if v != "fraction"}
    headers = ["region"] + [f"{n} ({units[n]})" if units.get(n) else n for n in names]
    rows = [[r] + [_fmt(float(metrics[r].get(n, float("nan")))) for n in names] for r in regions]
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(headers)]
    lines = ["  ".join(h.ljust(widths[0]) if i == 0 else h.rjust(widths[i]) for i, h in enumerate(headers))]
    for row in rows:
        lines.append("  ".join(c.ljust(widths[0]) if i == 0 else c.rjust(widths[i]) for i, c in enumerate(row)))
    return "\n".join(line.rstrip() for line in lines)


def _regions(args: argparse.Namespace) -> tuple[str, ...]:
    from spherekit.metrics import get_protocol

    if args.regions is None:
        return tuple(dict.fromkeys(("all", "equator", "poles") + tuple(get_protocol(args.protocol).regions)))
    from spherekit.regions import REGIONS as known

    regions = tuple(r.strip().lower() for r in args.regions.split(",") if r.strip())
    bad = [r for r in regions if r not in known]
    if bad or not regions or len(set(regions)) != len(regions):
        raise CLIError(f"--regions must be distinct names from {', '.join(known)}, got {args.regions!r}")
    return regions


def run(args: argparse.Namespace) -> int:
    """Handler of `spherekit eval`."""
    from spherekit.io import read_flow
    from spherekit.metrics import FlowMetricAccumulator

    regions = _regions(args)
    pairs = pair_inputs(Path(args.pred), Path(args.gt))
    inputs = [("PRED", pp) for _, pp, _ in pairs] + [("GT", gp) for _, _, gp in pairs]
    csv_path = check_outputs({"--csv": args.csv}, inputs=inputs, force=args.force)[0] if args.csv else None
    if csv_path is not None:
        create_parents([csv_path])
    acc = FlowMetricAccumulator(args.protocol, regions=regions)
    for name, pp, gp in progress(pairs, total=len(pairs), desc="eval"):
        pred, gt = read_flow(pp), read_flow(gp)
        if pred.shape != gt.shape:
            raise CLIError(f"{name}: the prediction is {pred.shape[1]}x{pred.shape[2]} but the ground truth is "
                           f"{gt.shape[1]}x{gt.shape[2]} (H x W)")
        bad = int((~np.isfinite(pred).all(0) & np.isfinite(gt).all(0)).sum())
        if bad:
            raise CLIError(f"{name}: the prediction has {bad} non-finite pixel(s) where the ground truth is valid")
        acc.update(pred[None], gt[None])
    result = acc.compute()
    p = result.protocol
    print(f"{len(pairs)} flow(s) of {result.size[0]}x{result.size[1]}, protocol {p.name!r} "
          f"(SEPE in {p.unit}, area weighted: {p.area_weighted}, endpoints: {p.endpoint}):")
    print(format_table(result))
    if csv_path is not None:
        write_per_image_csv(csv_path, [name for name, _, _ in pairs], acc.per_image())
        print(f"wrote {csv_path} ({len(pairs)} image(s) x {len(p.regions)} region(s))")
    return 0
