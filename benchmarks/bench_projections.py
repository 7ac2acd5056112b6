"""Everyday conversions against py360convert: ERP → cubemap, cubemap → ERP, ERP → perspective view.

Run: python benchmarks/bench_projections.py [--sizes 1024 2048] [--repeats 7] [--threads N]

Equal work on both sides: the same uint8 RGB image (spherekit reads it channel-first,
py360convert channel-last), the same output sizes (faces of H/2 pixels, a 512 × 512 view
with 90° fields of view both ways, an H × 2H panorama back from the faces), bilinear, and
the same layouts ("horizon" and "dice"). Each library's default call:
`spherekit.erp_to_cubemap(img, S, layout=...)` (with `antialias="auto"`, which picks
k = 1 here), `py360convert.e2c(img, S, cube_format=...)`, and so on.

Two interleaved loops (every repeat runs each method once; medians are compared):

* repeated calls: both libraries cache their grids (spherekit its plans, py360convert its
  samplers), so this is the cost of one more frame;
* cold calls: every spherekit call follows `spherekit.clear_caches()`, every py360convert call
  the clearing of its `lru_cache`s, so both build their grids.

Prints the medians, the ratios spherekit / py360convert and whether the targets hold
(repeated ≤ 1.0, cold ≤ 2.0; exit status 1 if one misses). Also printed, not checked: the cold
spherekit call against py360convert's repeated one, and default calls where spherekit's
`antialias="auto"` supersamples (py360convert never does; the same call with
`antialias=None` is the one compared).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import interleaved_ms, load_note, report_checks, table  # noqa: E402

import spherekit as sk  # noqa: E402
from spherekit.projections import (  # noqa: E402
    ERP,
    Perspective,
    antialias_factor,
    cubemap_to_erp,
    erp_to_cubemap,
    erp_to_perspective,
    view_rotation,
)


def clear_py360convert() -> None:
    """Empty py360convert's grid caches (`functools.lru_cache` on functions and class methods)."""
    from py360convert import utils

    for obj in vars(utils).values():
        targets = [obj]
        if isinstance(obj, type):
            targets = [v.__func__ if isinstance(v, classmethod) else v for v in vars(obj).values()]
        for t in targets:
            if callable(getattr(t, "cache_clear", None)):
                t.cache_clear()


def warm_and_cold(ours, theirs, repeats: int) -> tuple[dict[str, float], dict[str, float]]:
    """Interleaved medians (ms, keys `sk`, `p3`) of repeated calls, then of calls after clearing both caches."""
    ours(), theirs()  # compile, warm the caches
    warm = interleaved_ms({"sk": ours, "p3": theirs}, repeats)

    def ours_cold(f=ours):
        sk.clear_caches()
        return f()

    def theirs_cold(f=theirs):
        clear_py360convert()
        return f()

    return warm, interleaved_ms({"sk": ours_cold, "p3": theirs_cold}, repeats)


def _fmt(ms: float) -> str:
    return f"{ms:.2f}" if ms < 10 else f"{ms:.1f}"


def cases(H: int, p3: object) -> list[tuple[str, object, object, bool]]:
    """(name, spherekit call, py360convert call, checked) on the same uint8 RGB image of H × 2H.

    spherekit's calls use its defaults (`antialias="auto"`). Where that supersamples (k > 1),
    py360convert does less work: that row is printed but not checked, and the same call with
    `antialias=None` (one sample per pixel, like py360convert) is added and checked.
    """
    W, S = 2 * H, H // 2
    rng = np.random.default_rng(0)
    hwc = (rng.random((H, W, 3)) * 255).astype(np.uint8)
    chw = np.ascontiguousarray(hwc.transpose(2, 0, 1))
    horizon = erp_to_cubemap(chw, S, layout="horizon")
    dice = erp_to_cubemap(chw, S, layout="dice")
    horizon_hwc = np.ascontiguousarray(horizon.transpose(1, 2, 0))
    dice_hwc = np.ascontiguousarray(dice.transpose(1, 2, 0))
    R = view_rotation(30, 10)
    k_view = antialias_factor(ERP(H, W), Perspective(512, 90, R=R))
    out = [
        (f"ERP -> cubemap horizon, S={S}", lambda: erp_to_cubemap(chw, S, layout="horizon"),
         lambda: p3.e2c(hwc, S, cube_format="horizon"), True),
        (f"ERP -> cubemap dice, S={S}", lambda: erp_to_cubemap(chw, S, layout="dice"),
         lambda: p3.e2c(hwc, S, cube_format="dice"), True),
        (f"cubemap horizon -> ERP {H}x{W}", lambda: cubemap_to_erp(horizon, H, W, layout="horizon"),
         lambda: p3.c2e(horizon_hwc, H, W, cube_format="horizon"), True),
        (f"cubemap dice -> ERP {H}x{W}", lambda: cubemap_to_erp(dice, H, W, layout="dice"),
         lambda: p3.c2e(dice_hwc, H, W, cube_format="dice"), True),
        (f"ERP -> perspective 512x512, 90 deg (auto: k={k_view})", lambda: erp_to_perspective(chw, 90, (512, 512), R),
         lambda: p3.e2p(hwc, 90, 30, 10, (512, 512)), k_view == 1),
    ]
    if k_view > 1:
        out.append(("ERP -> perspective 512x512, 90 deg, antialias=None",
                    lambda: erp_to_perspective(chw, 90, (512, 512), R, antialias=None),
                    lambda: p3.e2p(hwc, 90, 30, 10, (512, 512)), True))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", type=int, nargs="+", default=[1024, 2048], help="ERP heights (W = 2H)")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--threads", type=int, default=None, help="threads for numba and OpenCV (default: theirs)")
    args = p.parse_args(argv)
    try:
        import py360convert as p3
    except ImportError:
        print("py360convert is not installed (pip install 'spherekit[bench]'): nothing to compare")
        return 0
    try:
        import cv2
    except ImportError:
        cv2 = None
        print("note: OpenCV missing, py360convert falls back to scipy's map_coordinates")
    if args.threads is not None:
        import numba

        numba.set_num_threads(args.threads)
        if cv2 is not None:
            cv2.setNumThreads(args.threads)
    print(f"spherekit {sk.__version__}, numba kernel: {sk.has_numba()}; {load_note()}")
    rows, checks = [], []
    for H in args.sizes:
        for name, ours, theirs, checked in cases(H, p3):
            warm, cold = warm_and_cold(ours, theirs, args.repeats)
            label = f"{H}x{2 * H} {name}"
            rows.append((label, _fmt(warm["sk"]), _fmt(warm["p3"]), f"{warm['sk'] / warm['p3']:.2f}",
                         _fmt(cold["sk"]), _fmt(cold["p3"]), f"{cold['sk'] / cold['p3']:.2f}",
                         f"{cold['sk'] / warm['p3']:.2f}"))
            if checked:
                checks.append((f"repeated <= 1.0x py360convert ({label})", warm["sk"] / warm["p3"], 1.0))
                checks.append((f"cold <= 2.0x py360convert cold ({label})", cold["sk"] / cold["p3"], 2.0))
    print(table(rows, ("uint8 RGB", "sk ms", "p3 ms", "ratio", "sk cold", "p3 cold", "cold ratio",
                       "sk cold / p3")))
    print()
    print(f"after: {load_note()}")
    print()
    return 0 if report_checks(checks) else 1


if __name__ == "__main__":
    raise SystemExit(main())
