"""Every ratio of the speed table in one run: rotations against OpenCV, conversions against py360convert.

Run: python benchmarks/bench_all.py [--size 1024] [--repeats 9]

For one thread and for the default thread count (numba's and OpenCV's), interleaved medians
(`_timing.interleaved_ms`: each repeat runs every method once) of

* the cached rotation of a 3 × H × 2H image, bilinear, float32 and uint8: spherekit's grid
  (channels first, into an `out=` buffer) against `cv2.remap` with float maps and
  `BORDER_WRAP` (channels last, OpenCV's layout);
* `erp_to_cubemap`, `cubemap_to_erp` (uint8 RGB, faces of H/2) and `erp_to_perspective`
  (512², 90°) against py360convert (which samples with `cv2.remap` when OpenCV is installed),
  repeated calls (both libraries cache their grids) and cold calls (caches cleared first);
* the memory floor: `np.copyto` of the float32 image (what any sampler must at least move).

Prints the processor, the thread counts and the library versions first, and the load average
before and after. The flow-inference rows (`spherekit flow`) are measured by their own script.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import interleaved_ms, load_note, table  # noqa: E402
from bench_projections import cases, warm_and_cold  # noqa: E402
from bench_rotate import cv2_maps  # noqa: E402

import spherekit as sk  # noqa: E402


def processor() -> str:
    """The CPU model name (from /proc/cpuinfo on Linux), else `platform.processor()`."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:  # pragma: no cover - not Linux
        pass
    return platform.processor() or platform.machine()


def versions(mods: dict) -> str:
    import numba

    parts = [f"spherekit {sk.__version__}", f"python {platform.python_version()}", f"numpy {np.__version__}",
             f"numba {numba.__version__}"]
    parts += [f"{name} {getattr(m, '__version__', '?')}" for name, m in mods.items() if m is not None]
    return ", ".join(parts)


def set_threads(n: int, cv2) -> str:
    import numba

    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    cv2.setNumThreads(n)
    return f"numba {numba.get_num_threads()}, OpenCV {cv2.getNumThreads()}"


def rotation_rows(H: int, repeats: int, cv2) -> list[tuple[str, float, float]]:
    W = 2 * H
    R = sk.random_rotation(seed=0)
    grid = sk.SamplingGrid.from_rotation(R, H, W).prepare()
    mx, my = cv2_maps(np.asarray(R), H, W)
    rng = np.random.default_rng(0)
    rows = []
    for dtype in (np.float32, np.uint8):
        chw = (rng.random((3, H, W)) * (255 if dtype == np.uint8 else 1)).astype(dtype)
        hwc = np.ascontiguousarray(chw.transpose(1, 2, 0))
        out = np.empty_like(chw)
        hout = np.empty_like(hwc)
        fns = {"sk": lambda c=chw, o=out: grid(c, out=o),
               "cv2": lambda h=hwc, o=hout: cv2.remap(h, mx, my, cv2.INTER_LINEAR, dst=o,
                                                     borderMode=cv2.BORDER_WRAP)}
        if dtype == np.float32:
            floor = np.empty_like(chw)
            fns["copy"] = lambda c=chw, f=floor: np.copyto(f, c)
        ms = interleaved_ms(fns, repeats)
        name = np.dtype(dtype).name
        rows.append((f"cached rotation {name} 3x{H}x{W} vs cv2.remap", ms["sk"], ms["cv2"]))
        if "copy" in ms:
            rows.append((f"memory floor: np.copyto of the {chw.nbytes / 1e6:.0f} MB float32 image", ms["copy"],
                         float("nan")))
    return rows


def projection_rows(H: int, repeats: int, p3) -> list[tuple[str, float, float]]:
    rows = []
    for name, ours, theirs, _checked in cases(H, p3):
        warm, cold = warm_and_cold(ours, theirs, repeats)
        rows.append((f"{name} vs py360convert", warm["sk"], warm["p3"]))
        rows.append((f"{name}, cold vs py360convert cold", cold["sk"], cold["p3"]))
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, default=1024, help="ERP height H (W = 2H)")
    p.add_argument("--repeats", type=int, default=9)
    args = p.parse_args(argv)
    try:
        import cv2
        import py360convert as p3
    except ImportError as e:
        print(f"{e.name} is not installed (pip install 'spherekit[bench]'): nothing to compare")
        return 0
    import numba

    default = numba.config.NUMBA_NUM_THREADS
    print(f"processor: {processor()}, {os.cpu_count()} CPUs")
    print(versions({"opencv": cv2, "py360convert": p3}))
    print(f"before: {load_note()}")
    for threads in (1, default):
        used = set_threads(threads, cv2)
        rows = rotation_rows(args.size, args.repeats, cv2) + projection_rows(args.size, args.repeats, p3)
        print(f"\n{threads} thread(s) ({used}):")
        print(table([(name, f"{a:.2f}", "" if b != b else f"{b:.2f}", "" if b != b else f"{a / b:.2f}")
                     for name, a, b in rows], ("what", "spherekit ms", "peer ms", "ratio")))
    print(f"\nafter: {load_note()}")
    print("flow inference (spherekit flow): measured by its own script, not here")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
