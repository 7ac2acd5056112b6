"""The weight-free baselines on the ablations' held-out synthetic pairs: `tanimg-dis`, `erp-dis` and zero flow.

Run: python benchmarks/baselines_synthetic.py [--size 64] [--eval-pairs 64] [--preset medium ...]

The pairs are those every ablation job is scored on (`benchmarks/ablations.py`: `held_out`,
its `Settings` and evaluation seed; rotations of 10-25 degrees about a random axis, small
translations, exact flow), scored the same way (`score` / `score_predictions`: the PriOr-Flow
protocol, EPE in px and SEPE in mrad by the paper's two regions and five latitude bands). Prints
two Markdown tables (regions, bands), the seconds per pair, and the largest per-pair ratio of each
model's EPE to zero flow's (how far from zero flow the worst pair stays). Needs OpenCV.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from collections.abc import Sequence
from datetime import date
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import set_threads  # noqa: E402
from ablations import BANDS, EVAL_SEED, REGIONS, Settings, held_out, score, zero_flow_scores  # noqa: E402

MODELS = ("tanimg-dis", "erp-dis")


def _mean(values: Sequence[float]) -> float:
    return sum(values) / len(values)


def run(size: int, settings: Settings, presets: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Scores (`score_predictions`' dicts plus `seconds` per pair) of zero flow and each model and preset."""
    from spherekit.flow import get_model

    samples = held_out(size, settings)
    out: dict[str, dict[str, Any]] = {"zero flow": {**zero_flow_scores(size, settings), "seconds": 0.0}}
    for preset in presets:
        for name in MODELS:
            model = get_model(name, preset=preset)
            t0 = time.perf_counter()
            result = score(model, samples, iters=1)
            label = name if len(presets) == 1 else f"{name} ({preset})"
            out[label] = {**result, "seconds": (time.perf_counter() - t0) / len(samples)}
    return out


def tables(results: dict[str, dict[str, Any]]) -> str:
    """The regions table, the bands table and the worst-pair ratios, in Markdown."""
    regions = [f"{m} {r}" for m in ("EPE", "SEPE") for r in REGIONS]
    lines = ["| method | " + " | ".join(regions) + " | s / pair |", "|---" * (len(regions) + 2) + "|"]
    for name, r in results.items():
        cells = [f"{r['regions'][reg][m.lower()]:.3f}" for m in ("EPE", "SEPE") for reg in REGIONS]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {r['seconds']:.2f} |")
    bands = [f"{lo}-{hi}" for lo, hi in BANDS]
    lines += ["", "| method | " + " | ".join(f"EPE {b}°" for b in bands) + " | "
              + " | ".join(f"SEPE {b}°" for b in bands) + " |", "|---" * (2 * len(bands) + 1) + "|"]
    for name, r in results.items():
        cells = [f"{_mean(r['per_image'][m][b]):.3f}" for m in ("epe", "sepe") for b in bands]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    zero = results["zero flow"]["per_image"]["epe"]
    lines.append("")
    for name, r in results.items():
        if name == "zero flow":
            continue
        worst = {area: max(a / z for a, z in zip(r["per_image"]["epe"][area], zero[area], strict=True))
                 for area in REGIONS}
        lines.append(f"- {name}: largest per-pair EPE / zero-flow EPE: "
                     + ", ".join(f"{area} {v:.3f}" for area, v in worst.items()))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, default=64, help="ERP height H (width 2H), as the ablations' --size")
    p.add_argument("--eval-pairs", type=int, default=Settings.eval_pairs, help="held-out pairs (ablations' default)")
    p.add_argument("--preset", nargs="+", default=["medium"], choices=("ultrafast", "fast", "medium"),
                   help="OpenCV DIS presets to measure (default: medium)")
    p.add_argument("--rotation", type=float, nargs=2, default=list(Settings.rotation), metavar=("MIN", "MAX"),
                   help="camera rotation angle range (degrees; the ablations' default)")
    p.add_argument("--threads", type=int, default=1, help="torch, numba and OpenCV threads")
    args = p.parse_args(argv)
    if args.size % 8 or args.size < 64 or args.eval_pairs < 1:
        p.error("--size must be a multiple of 8 >= 64 and --eval-pairs >= 1")
    set_threads(args.threads)
    import cv2

    cv2.setNumThreads(args.threads)
    settings = Settings(eval_pairs=args.eval_pairs, rotation=tuple(args.rotation))
    results = run(args.size, settings, args.preset)
    print(f"{args.eval_pairs} held-out pairs of benchmarks/ablations.py (seed {EVAL_SEED}), {args.size} x "
          f"{2 * args.size}, rotations of {args.rotation[0]:g}-{args.rotation[1]:g}°; PriOr-Flow protocol, EPE in "
          f"px, SEPE in mrad; {date.today()}, {platform.machine()} {platform.processor() or platform.system()}, "
          f"{args.threads} thread(s), OpenCV {cv2.__version__}\n")
    print(tables(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
